#include "valet/sim/world.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

#include "valet/common/error.h"

namespace valet::sim {
namespace {

constexpr float kInf = 1e9f;

Eigen::Vector2d perp(const Eigen::Vector2d& v) { return {-v.y(), v.x()}; }
Eigen::Vector2d dir(double a) { return {std::cos(a), std::sin(a)}; }

class Builder {
 public:
  explicit Builder(const Scenario& s) : rng_(static_cast<uint32_t>(s.seed) * 2654435761u + 17) {
    w_.scenario = s;
  }

  // A rectangle along a-b with the paint's width; ends extended by ext_a / ext_b.
  void stripe(Eigen::Vector2d a, Eigen::Vector2d b, const Paint& p, int marking, double ext_a = 0,
              double ext_b = 0, bool allow_gaps = true) {
    const Eigen::Vector2d u = (b - a).normalized();
    a -= u * ext_a;
    b += u * ext_b;
    const double len = (b - a).norm();
    if (allow_gaps && p.gap > 0 && len > 4 * p.width) {
      // Broken paint: pieces with random gaps, about 3 gaps per stripe or one per 6 widths.
      const int n = std::max(2, std::min(12, static_cast<int>(len / (8 * p.width))));
      std::uniform_real_distribution<double> U(0.3, 1.7);
      std::vector<double> seg(n);
      double sum = 0;
      for (double& x : seg) sum += x = U(rng_);
      double pos = 0;
      for (int i = 0; i < n; ++i) {
        const double l = seg[i] / sum * len;
        const double gap = (i + 1 < n) ? l * p.gap * U(rng_) : 0.0;
        rect(a + u * pos, a + u * (pos + l - gap), p, marking);
        pos += l;
      }
      return;
    }
    rect(a, b, p, marking);
  }

  void rect(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Paint& p, int marking) {
    const Eigen::Vector2d u = (b - a).normalized(), n = perp(u);
    const double h = p.width / 2;
    PaintPiece q;
    q.slabs[0] = {float(u.x()), float(u.y()), float(u.dot(a)), float(u.dot(b))};
    q.slabs[1] = {float(n.x()), float(n.y()), float(n.dot(a) - h), float(n.dot(a) + h)};
    q.slab_count = 2;
    std::array<Eigen::Vector2d, 4> c{a + n * h, a - n * h, b - n * h, b + n * h};
    add_piece(q, c.data(), 4, p, marking);
  }

  // Counter-clockwise triangle.
  void triangle(const Eigen::Vector2d& p0, const Eigen::Vector2d& p1, const Eigen::Vector2d& p2,
                const Paint& p, int marking) {
    const Eigen::Vector2d pts[3] = {p0, p1, p2};
    PaintPiece q;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector2d e = pts[(i + 1) % 3] - pts[i];
      const Eigen::Vector2d n = Eigen::Vector2d(e.y(), -e.x()).normalized();  // outward
      q.slabs[i] = {float(n.x()), float(n.y()), -kInf, float(n.dot(pts[i]))};
    }
    q.slab_count = 3;
    add_piece(q, pts, 3, p, marking);
  }

  void add_piece(PaintPiece q, const Eigen::Vector2d* pts, int n, const Paint& p, int marking) {
    q.color = to_linear(p.color);
    q.wear = static_cast<float>(p.wear);
    q.marking = marking;
    q.bbox = Eigen::Vector4d(1e18, 1e18, -1e18, -1e18);
    for (int i = 0; i < 4; ++i) q.outline[i] = pts[std::min(i, n - 1)];
    for (int i = 0; i < n; ++i) {
      q.bbox[0] = std::min(q.bbox[0], pts[i].x());
      q.bbox[1] = std::min(q.bbox[1], pts[i].y());
      q.bbox[2] = std::max(q.bbox[2], pts[i].x());
      q.bbox[3] = std::max(q.bbox[3], pts[i].y());
    }
    w_.pieces.push_back(q);
  }

  int new_marking() { return w_.marking_count++; }

  void bay_row(const BayRow& r) {
    const Eigen::Vector2d u = dir(r.direction);
    const Eigen::Vector2d v = r.side == "left" ? perp(u) : Eigen::Vector2d(-perp(u));
    // Split lines run along s; consecutive lines are `step` apart along the row.
    Eigen::Vector2d s = v;
    double step = r.bay_width, len = r.depth;
    if (r.type == "angled") {
      s = u * std::cos(r.angle) + v * std::sin(r.angle);
      step = r.bay_width / std::sin(r.angle);
      len = r.depth / std::sin(r.angle);
    }
    const double hw = r.base_line ? r.paint.width / 2 : 0.0;
    std::vector<Eigen::Vector2d> entry(r.count + 1), back(r.count + 1);
    for (int i = 0; i <= r.count; ++i) {
      entry[i] = r.origin + u * (step * i);
      back[i] = entry[i] + s * len;
      // Split lines reach the base line's far edge so the corner is filled.
      stripe(entry[i], back[i], r.paint, new_marking(), 0.0, hw / std::max(0.2, s.dot(v)));
    }
    if (r.base_line) {
      stripe(back[0], back[r.count], r.paint, new_marking(), hw, hw);
    }
    for (int i = 0; i < r.count; ++i) {
      io::GtBay bay;
      bay.id = static_cast<int>(w_.gt.bays.size());
      bay.type = r.type;
      bay.base_line = r.base_line;
      bay.occupied = std::find(r.occupied.begin(), r.occupied.end(), i) != r.occupied.end();
      bay.corners = {entry[i], entry[i + 1], back[i + 1], back[i]};
      w_.gt.bays.push_back(bay);
      if (bay.occupied) {
        const Eigen::Vector2d c = (entry[i] + entry[i + 1] + back[i] + back[i + 1]) / 4;
        const double heading = r.type == "parallel" ? r.direction : std::atan2(s.y(), s.x());
        std::normal_distribution<double> N(0, 1);
        const double scale = w_.scenario.car_size.y();
        CarSpec car;
        car.pose = Eigen::Vector3d(c.x() + 0.03 * scale * N(rng_), c.y() + 0.03 * scale * N(rng_),
                                   heading + 0.02 * N(rng_) + (U01() < 0.5 ? M_PI : 0.0));
        car.size = w_.scenario.car_size;
        car.color = car_color();
        add_car(car);
      }
    }
  }

  double U01() { return std::uniform_real_distribution<double>(0, 1)(rng_); }

  Color car_color() {
    static const double palette[][3] = {{0.92, 0.92, 0.92}, {0.1, 0.1, 0.11},   {0.55, 0.56, 0.58},
                                        {0.72, 0.73, 0.75}, {0.55, 0.08, 0.07}, {0.1, 0.2, 0.45},
                                        {0.2, 0.3, 0.25},   {0.8, 0.75, 0.6},   {0.3, 0.3, 0.32}};
    const int n = sizeof(palette) / sizeof(palette[0]);
    const int i = std::min(n - 1, static_cast<int>(U01() * n));
    return Color(palette[i][0], palette[i][1], palette[i][2]);
  }

  void arrow(const ArrowSpec& a) {
    const double L = a.length, sw = a.width > 0 ? a.width : L / 12;
    const double head = 0.3 * L, hw = 1.6 * sw;
    const Eigen::Vector2d u = dir(a.heading), n = perp(u);
    auto P = [&](double x, double y) -> Eigen::Vector2d { return a.position + u * x + n * y; };
    Paint p = a.paint;
    p.width = sw;
    const int m = new_marking();
    if (a.direction == "straight") {
      stripe(P(-L / 2, 0), P(L / 2 - head, 0), p, m, 0, sw / 2, false);
      triangle(P(L / 2 - head, -hw), P(L / 2, 0), P(L / 2 - head, hw), p, m);
    } else {
      // A shaft forward, then a bend to the side ending in the head: like a road turn arrow.
      const double sg = a.direction == "left" ? 1.0 : -1.0;
      const double xb = L / 2 - sw / 2;  // x of the bend's centre line
      const double reach = 0.45 * L;     // lateral reach of the tip
      stripe(P(-L / 2, 0), P(xb, 0), p, m, 0, sw / 2, false);
      stripe(P(xb, 0), P(xb, sg * (reach - head)), p, m, sw / 2, sw / 2, false);
      const Eigen::Vector2d b0 = P(xb - hw, sg * (reach - head)),
                            b1 = P(xb + hw, sg * (reach - head));
      const Eigen::Vector2d tip = P(xb, sg * reach);
      if (sg > 0) {
        triangle(b1, tip, b0, p, m);
      } else {
        triangle(b0, tip, b1, p, m);
      }
    }
    io::GtArrow g;
    g.position = a.position;
    g.heading = a.heading;
    g.direction = a.direction;
    g.length = a.length;
    w_.gt.arrows.push_back(g);
  }

  int begin_group() { return static_cast<int>(w_.groups.size()); }
  void add_box(Box b, int group) {
    b.c = std::cos(b.heading);
    b.s = std::sin(b.heading);
    b.group = group;
    if (group >= static_cast<int>(w_.groups.size())) {
      BoxGroup g;
      g.first = static_cast<int>(w_.boxes.size());
      w_.groups.push_back(g);
    }
    w_.groups[group].count++;
    w_.boxes.push_back(b);
  }
  void finish_groups() {
    for (BoxGroup& g : w_.groups) {
      Eigen::Vector3d lo(1e18, 1e18, 1e18), hi(-1e18, -1e18, -1e18);
      for (int i = g.first; i < g.first + g.count; ++i) {
        const Box& b = w_.boxes[i];
        const double ex = std::abs(b.c) * b.half.x() + std::abs(b.s) * b.half.y();
        const double ey = std::abs(b.s) * b.half.x() + std::abs(b.c) * b.half.y();
        lo = lo.cwiseMin(Eigen::Vector3d(b.center.x() - ex, b.center.y() - ey, b.z0));
        hi = hi.cwiseMax(Eigen::Vector3d(b.center.x() + ex, b.center.y() + ey, b.z1));
      }
      g.center = (lo + hi) / 2;
      g.radius = (hi - lo).norm() / 2;
    }
  }

  void add_car(const CarSpec& c) {
    const int g = begin_group();
    const double L = c.size.x(), W = c.size.y(), H = c.size.z();
    const Eigen::Vector2d u = dir(c.pose.z()), n = perp(u);
    const Eigen::Vector2d ctr(c.pose.x(), c.pose.y());
    const Eigen::Vector3f body = to_linear(c.color);
    Box b;
    b.heading = c.pose.z();
    b.kind = BoxKind::kCarBody;
    b.color = body;
    b.center = ctr;
    b.half = {L / 2, W / 2};
    b.z0 = 0.17 * H;
    b.z1 = 0.55 * H;
    add_box(b, g);
    // Cabin: glass band with a roof in the body colour, set back from the bonnet.
    b.center = ctr - u * (0.06 * L);
    b.half = {0.27 * L, 0.45 * W};
    b.kind = BoxKind::kCarGlass;
    b.color = Eigen::Vector3f(0.02f, 0.025f, 0.03f);
    b.z0 = 0.55 * H;
    b.z1 = 0.93 * H;
    add_box(b, g);
    b.kind = BoxKind::kCarBody;
    b.color = body;
    b.half = {0.25 * L, 0.43 * W};
    b.z0 = 0.93 * H;
    b.z1 = H;
    add_box(b, g);
    const double wr = 0.21 * H;  // wheel radius
    for (int i = 0; i < 4; ++i) {
      const double x = (i < 2 ? 1 : -1) * (0.5 * L - 0.2 * L);
      const double y = (i % 2 ? 1 : -1) * (0.5 * W - 0.09 * W);
      Box wh;
      wh.heading = c.pose.z();
      wh.kind = BoxKind::kWheel;
      wh.color = Eigen::Vector3f(0.015f, 0.015f, 0.016f);
      wh.center = ctr + u * x + n * y;
      wh.half = {wr, 0.1 * W};
      wh.z0 = 0;
      wh.z1 = 2 * wr;
      add_box(wh, g);
    }
  }

  // Long walls are cut into pieces so each piece's bounding sphere stays small for culling.
  void long_box(const Eigen::Vector2d& a, const Eigen::Vector2d& b, double thickness, double z1,
                const Color& color, BoxKind kind, double piece) {
    const double len = (b - a).norm();
    const Eigen::Vector2d u = (b - a) / len;
    const int n = std::max(1, static_cast<int>(std::ceil(len / piece)));
    for (int i = 0; i < n; ++i) {
      Box box;
      box.kind = kind;
      box.color = to_linear(color);
      box.heading = std::atan2(u.y(), u.x());
      box.center = a + u * (len * (i + 0.5) / n);
      box.half = {len / n / 2, thickness / 2};
      box.z0 = 0;
      box.z1 = z1;
      add_box(box, begin_group());
    }
  }

  cv::Mat poster_texture(const PosterSpec& p) {
    std::mt19937 r(static_cast<uint32_t>(p.seed) * 7919u + 3);
    std::uniform_real_distribution<float> U(0, 1);
    const int tw = 96, th = std::max(16, static_cast<int>(96 * p.size.y() / p.size.x()));
    cv::Mat tex(th, tw, CV_32FC3);
    auto rand_color = [&]() {
      return cv::Vec3f(std::pow(U(r), 1.6f), std::pow(U(r), 1.6f), std::pow(U(r), 1.6f));
    };
    if (p.kind == "sign") {
      // A traffic-style sign: coloured field, white border, a bold glyph.
      const cv::Vec3f field =
          U(r) < 0.5 ? cv::Vec3f(0.02f, 0.12f, 0.55f) : cv::Vec3f(0.02f, 0.3f, 0.06f);
      tex.setTo(cv::Scalar(0.85, 0.85, 0.85));
      const int m = tw / 12;
      tex(cv::Rect(m, m, tw - 2 * m, th - 2 * m)).setTo(cv::Scalar(field[0], field[1], field[2]));
      const int glyph = static_cast<int>(U(r) * 3);
      for (int y = 0; y < th; ++y) {
        for (int x = 0; x < tw; ++x) {
          const float fx = (x - tw / 2.0f) / tw, fy = (y - th / 2.0f) / th;
          bool on = false;
          if (glyph == 0)
            on = (std::abs(fx + 0.12f) < 0.08f && std::abs(fy) < 0.3f) ||
                 (std::hypot(fx - 0.02f, fy + 0.12f) < 0.17f &&
                  std::hypot(fx - 0.02f, fy + 0.12f) > 0.07f && fx > -0.04f);
          if (glyph == 1) on = std::abs(fx - fy * 0.6f) < 0.07f && std::abs(fy) < 0.32f;
          if (glyph == 2) on = std::abs(fy) < 0.07f && std::abs(fx) < 0.3f;
          if (on) tex.at<cv::Vec3f>(y, x) = cv::Vec3f(0.9f, 0.9f, 0.9f);
        }
      }
    } else {
      // A poster: background, a few blocks of colour and rows of "text".
      tex.setTo(cv::Scalar::all(0));
      const cv::Vec3f bg = rand_color() * 0.8f + cv::Vec3f(0.15f, 0.15f, 0.15f);
      tex.setTo(cv::Scalar(bg[0], bg[1], bg[2]));
      for (int k = 0; k < 5; ++k) {
        const int x0 = static_cast<int>(U(r) * tw), y0 = static_cast<int>(U(r) * th);
        const int x1 = std::min(tw, x0 + 8 + static_cast<int>(U(r) * tw / 2));
        const int y1 = std::min(th, y0 + 8 + static_cast<int>(U(r) * th / 3));
        const cv::Vec3f c = rand_color();
        if (U(r) < 0.5) {
          tex(cv::Rect(x0, y0, x1 - x0, y1 - y0)).setTo(cv::Scalar(c[0], c[1], c[2]));
        } else {
          cv::circle(tex, {x0, y0}, (x1 - x0) / 2, cv::Scalar(c[0], c[1], c[2]), -1);
        }
      }
      const cv::Vec3f ink =
          U(r) < 0.5 ? cv::Vec3f(0.01f, 0.01f, 0.01f) : cv::Vec3f(0.9f, 0.9f, 0.9f);
      for (int row = th * 2 / 3; row + 3 < th - 4; row += 6) {
        for (int x = 6; x < tw - 6;) {
          const int wlen = 3 + static_cast<int>(U(r) * 10);
          tex(cv::Rect(x, row, std::min(wlen, tw - 6 - x), 3))
              .setTo(cv::Scalar(ink[0], ink[1], ink[2]));
          x += wlen + 3;
        }
      }
    }
    return tex;
  }

  void poster(const PosterSpec& p) {
    // A thin box 5 mm in front of the face; its outward (+x) face carries the texture.
    Eigen::Vector2d c, outward;
    if (p.on == "wall") {
      const WallSpec& w = w_.scenario.walls[p.index];
      const Eigen::Vector2d u = (w.to - w.from).normalized();
      outward = p.face == 0 ? perp(u) : Eigen::Vector2d(-perp(u));
      c = w.from + u * p.at + outward * (w.thickness / 2 + 0.005);
    } else {
      const PillarSpec& pl = w_.scenario.pillars[p.index];
      static const double ox[4] = {1, 0, -1, 0}, oy[4] = {0, 1, 0, -1};
      outward = Eigen::Vector2d(ox[p.face], oy[p.face]);
      const double half = p.face % 2 == 0 ? pl.size.x() / 2 : pl.size.y() / 2;
      c = pl.center + outward * (half + 0.005);
    }
    Box b;
    b.kind = BoxKind::kPoster;
    b.heading = std::atan2(outward.y(), outward.x());
    b.center = c;
    b.half = {0.004, p.size.x() / 2};
    b.z0 = std::max(0.0, p.z - p.size.y() / 2);
    b.z1 = p.z + p.size.y() / 2;
    b.color = Eigen::Vector3f(0.5f, 0.5f, 0.5f);
    b.texture = static_cast<int>(w_.textures.size());
    w_.textures.push_back(poster_texture(p));
    add_box(b, begin_group());
  }

  World build() {
    const Scenario& s = w_.scenario;
    w_.gt.scenario = s.name;
    for (const BayRow& r : s.bay_rows) bay_row(r);
    for (const ArrowSpec& a : s.arrows) arrow(a);
    if (s.has_scale_line) {
      stripe(s.scale_line.start, s.scale_line.end, s.scale_line.paint, new_marking(), 0, 0, false);
      w_.gt.scale_line = io::GtLine{s.scale_line.start, s.scale_line.end, s.scale_line.paint.width};
    }
    for (const LineSpec& l : s.stop_lines) {
      stripe(l.start, l.end, l.paint, new_marking());
      w_.gt.stop_lines.push_back({l.start, l.end, l.paint.width});
    }
    for (const LineSpec& l : s.lines) stripe(l.start, l.end, l.paint, new_marking());
    const double scale = std::max(0.3, s.car_size.y() / 1.8);
    for (const WallSpec& wl : s.walls) {
      long_box(wl.from, wl.to, wl.thickness, wl.height, wl.color, BoxKind::kWall, 3.0 * scale);
    }
    for (const PillarSpec& p : s.pillars) {
      Box b;
      b.kind = BoxKind::kPillar;
      b.color = to_linear(p.color);
      b.center = p.center;
      b.half = p.size / 2;
      b.z1 = p.height;
      add_box(b, begin_group());
    }
    for (const CurbSpec& c : s.curbs) {
      long_box(c.from, c.to, c.width, c.height, c.color, BoxKind::kCurb, 3.0 * scale);
    }
    for (const CarSpec& c : s.cars) add_car(c);
    for (const PosterSpec& p : s.posters) {
      const size_t n = p.on == "wall" ? s.walls.size() : s.pillars.size();
      if (p.index >= static_cast<int>(n)) {
        throw InputError(s.name + ": posters: no " + p.on + " " + std::to_string(p.index));
      }
      poster(p);
    }
    finish_groups();
    if (s.lighting.kind == "indoor") {
      const Eigen::Vector2d sp = s.lighting.light_spacing;
      for (double x = s.extent[0] + sp.x() / 2; x < s.extent[2]; x += sp.x()) {
        for (double y = s.extent[1] + sp.y() / 2; y < s.extent[3]; y += sp.y()) {
          w_.lamps.push_back(
              {Eigen::Vector3d(x, y, s.lighting.ceiling_height - 0.02), s.lighting.light_size / 2});
        }
      }
    }
    w_.gt.route = s.route.waypoints;
    w_.gt.start = s.start;
    w_.gt.dropoff = s.dropoff;
    w_.gt.summon = s.summon;
    return std::move(w_);
  }

 private:
  World w_;
  std::mt19937 rng_;
};

}  // namespace

Eigen::Vector3f to_linear(const Color& c) {
  auto f = [](double v) { return static_cast<float>(std::pow(std::clamp(v, 0.0, 1.0), 2.2)); };
  return {f(c.x()), f(c.y()), f(c.z())};
}

std::vector<std::array<Eigen::Vector2d, 4>> World::obstacles() const {
  std::vector<std::array<Eigen::Vector2d, 4>> out;
  for (const Box& b : boxes) {
    if (b.z0 > 0.3 * scenario.car_size.z() || b.kind == BoxKind::kPoster) continue;
    const Eigen::Vector2d u(b.c, b.s), n(-b.s, b.c);
    const Eigen::Vector2d ex = u * b.half.x(), ey = n * b.half.y();
    out.push_back({b.center + ex + ey, b.center - ex + ey, b.center - ex - ey, b.center + ex - ey});
  }
  return out;
}

World build_world(const Scenario& scenario) { return Builder(scenario).build(); }

}  // namespace valet::sim
