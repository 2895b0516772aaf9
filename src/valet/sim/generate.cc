#include "valet/sim/generate.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "valet/common/error.h"

namespace valet::sim {

Scenario generate_scenario(uint64_t seed, const std::string& kind, const camera::Rig& rig,
                           const std::string& rig_path) {
  if (kind != "indoor" && kind != "outdoor") {
    throw InputError("--kind: '" + kind + "' is not one of indoor, outdoor");
  }
  std::mt19937_64 rng(seed * 0x9e3779b97f4a7c15ull + (kind == "indoor" ? 1 : 2));
  std::uniform_real_distribution<double> U(0, 1);
  auto uni = [&](double a, double b) { return a + (b - a) * U(rng); };
  auto pick = [&](int n) { return std::min(n - 1, static_cast<int>(U(rng) * n)); };
  const bool indoor = kind == "indoor";
  const auto& g = rig.vehicle;
  const double k = std::clamp(g.width / 1.85, 0.2, 2.0);  // markings scale with the vehicle
  const double r_min = g.wheelbase / std::tan(g.max_steer > 0 ? g.max_steer : 0.5);

  Scenario s;
  s.name = "generated-" + kind + "-" + std::to_string(seed);
  s.description =
      "randomized " + kind + " lot for rig " + rig.name + " (seed " + std::to_string(seed) + ")";
  s.rig = rig_path;
  s.seed = static_cast<int>(seed % 2000000000);
  s.car_size = Eigen::Vector3d(4.5, 1.8, 1.5) * k;
  s.default_paint.width = uni(0.1, 0.15) * k;
  s.default_paint.wear = U(rng) < 0.5 ? uni(0.0, 0.2) : uni(0.2, 0.6);
  s.default_paint.gap = U(rng) < 0.25 ? uni(0.1, 0.35) : 0.0;
  s.default_paint.color = U(rng) < 0.85 ? Color(0.92, 0.92, 0.88) : Color(0.95, 0.8, 0.2);

  const double bw = uni(2.4, 2.8) * k, bd = uni(4.8, 5.4) * k;
  const double aisle = std::max(uni(6.0, 7.0) * k, 2.0 * r_min + g.width);
  const int n = 4 + pick(5);
  const double row_len = n * bw;
  const double X = row_len + 2 * aisle;
  const double Y = 4 * bd + 2 * aisle;
  s.extent = Eigen::Vector4d(0, 0, X, Y);

  const char* outdoor_floors[] = {"asphalt", "asphalt", "concrete", "pavers"};
  const char* indoor_floors[] = {"epoxy", "epoxy", "concrete"};
  s.floor.material = indoor ? indoor_floors[pick(3)] : outdoor_floors[pick(4)];
  s.floor.stains = uni(0.1, 0.7);
  s.floor.patches = indoor ? uni(0.0, 0.2) : uni(0.0, 0.6);
  s.floor.texture = uni(0.7, 1.3);
  if (indoor) {
    s.lighting.kind = "indoor";
    s.lighting.ambient = uni(0.3, 0.5);
    s.lighting.sun = 0;
    // The building is full size even when the markings are scaled to a small vehicle, as in
    // the paper's experiments.
    s.lighting.ceiling_height = uni(2.6, 3.4);
    s.lighting.light_spacing = Eigen::Vector2d(uni(3.5, 7), uni(3.5, 7));
    s.lighting.light_size = Eigen::Vector2d(1.2, 0.25);
    s.lighting.light = uni(0.6, 1.2);
    s.lighting.glare = uni(0.3, 1.5);
    s.lighting.glare_width = uni(0.03, 0.1);
  } else if (U(rng) < 0.65) {
    s.lighting.kind = "sun";
    s.lighting.sun_azimuth = uni(-M_PI, M_PI);
    s.lighting.sun_elevation = uni(0.35, 1.2);
    s.lighting.sun = uni(0.8, 1.2);
    s.lighting.ambient = uni(0.35, 0.55);
  } else {
    s.lighting.kind = "overcast";
    s.lighting.sun = 0;
    s.lighting.ambient = uni(0.8, 1.1);
  }
  s.effects.noise = uni(1.0, 3.5);
  s.effects.exposure_jitter = uni(0.03, 0.12);
  s.effects.white_balance_jitter = uni(0.01, 0.06);
  s.effects.vignetting = uni(0.2, 0.5);

  // Rows: outer rows along the south and north edges, a back-to-back island in the middle.
  struct RowPlace {
    double y;
    std::string side;
  };
  const RowPlace places[] = {
      {bd, "right"}, {bd + aisle, "left"}, {3 * bd + aisle, "right"}, {Y - bd, "left"}};
  int ri = 0;
  for (const RowPlace& p : places) {
    BayRow r;
    const double t = U(rng);
    r.type = t < 0.6 ? "perpendicular" : (t < 0.8 ? "angled" : "parallel");
    if (ri == 1 || ri == 2) r.type = t < 0.75 ? "perpendicular" : "angled";  // island rows
    r.side = p.side;
    r.origin = Eigen::Vector2d(aisle, p.y);
    r.direction = 0;
    r.bay_width = bw;
    r.depth = bd;
    r.count = n;
    if (r.type == "angled") {
      r.angle = uni(45, 70) * M_PI / 180;
      r.count = std::max(
          1, static_cast<int>((row_len - bd / std::tan(r.angle)) / (bw / std::sin(r.angle))));
    } else if (r.type == "parallel") {
      r.bay_width = uni(5.5, 6.5) * k;
      r.depth = uni(2.2, 2.6) * k;
      r.count = std::max(1, static_cast<int>(row_len / r.bay_width));
      r.origin.y() += (p.side == "right" ? -1 : 1) * 0.0;
    }
    r.base_line = U(rng) < 0.7;
    const double occ = uni(0.1, 0.7);
    for (int i = 0; i < r.count; ++i) {
      if (U(rng) < occ) r.occupied.push_back(i);
    }
    r.paint = s.default_paint;
    s.bay_rows.push_back(r);
    ++ri;
  }

  // The loop runs along the aisle centres, counter- or clockwise.
  const double a2 = aisle / 2;
  std::vector<Eigen::Vector2d> loop{
      {a2, bd + a2}, {X - a2, bd + a2}, {X - a2, Y - bd - a2}, {a2, Y - bd - a2}};
  const bool ccw = U(rng) < 0.5;
  if (!ccw) std::reverse(loop.begin(), loop.end());
  s.route.waypoints = loop;
  s.route.speed = std::max(0.5, 1.5 * k);
  // Arrows before each corner, naming the turn; a straight one on each long side.
  const double alen = std::min(4.0 * k, 0.7 * aisle);
  for (size_t i = 0; i < loop.size(); ++i) {
    const Eigen::Vector2d a = loop[i], b = loop[(i + 1) % loop.size()];
    const Eigen::Vector2d d = (b - a).normalized();
    const double heading = std::atan2(d.y(), d.x());
    ArrowSpec arrow;
    arrow.heading = heading;
    arrow.direction = ccw ? "left" : "right";
    arrow.length = alen;
    arrow.position = b - d * (a2 + 0.9 * alen);
    arrow.paint = s.default_paint;
    arrow.paint.gap = 0;
    s.arrows.push_back(arrow);
    const double leg = (b - a).norm();
    if (leg > 2 * (a2 + 2 * alen) + alen && U(rng) < 0.6) {
      ArrowSpec st = arrow;
      st.direction = "straight";
      st.position = a + d * (a2 + 1.5 * alen);
      s.arrows.push_back(st);
    }
  }
  // Start on the first leg, the scale line on the vehicle's left a little ahead.
  const Eigen::Vector2d d0 = (loop[1] - loop[0]).normalized(), left(-d0.y(), d0.x());
  const Eigen::Vector2d start = loop[0] + d0 * (a2 + 0.5 * g.length);
  s.start = Eigen::Vector3d(start.x(), start.y(), std::atan2(d0.y(), d0.x()));
  s.dropoff = s.start;
  const Eigen::Vector2d sm = (loop[2] + loop[3]) / 2;
  s.summon = Eigen::Vector3d(sm.x(), sm.y(),
                             std::atan2(loop[3].y() - loop[2].y(), loop[3].x() - loop[2].x()));
  s.has_scale_line = true;
  const Eigen::Vector2d sl = start + d0 * (g.length + 1.0 * k);
  s.scale_line.start = sl + left * (g.width / 2 + 0.25 * aisle * 0.5);
  s.scale_line.end = sl + left * (0.45 * aisle);
  s.scale_line.paint = s.default_paint;
  s.scale_line.paint.gap = 0;
  s.scale_line.paint.wear = 0;
  // Stop line across the aisle before the last corner.
  {
    const Eigen::Vector2d a = loop[3], b = loop[0];
    const Eigen::Vector2d d = (b - a).normalized(), nn(-d.y(), d.x());
    const Eigen::Vector2d c = b - d * (a2 + 0.3 * alen);
    LineSpec st;
    st.start = c - nn * (0.45 * aisle);
    st.end = c + nn * (0.45 * aisle);
    st.paint = s.default_paint;
    st.paint.width = 0.3 * k;
    s.stop_lines.push_back(st);
  }

  // Structure: walls and pillars indoors, curbs and lamp posts outdoors; posters and signs.
  const double wall_h = indoor ? s.lighting.ceiling_height : 2.0;
  // The edge rows' bays end at the lot's edge, their base lines centred on it: walls and curbs
  // stand just outside the paint (their boxes are centred on from-to), so the inner face is
  // where it stops.
  const double wall_t = 0.25, curb_w = 0.2;
  const double out = 0.5 * (indoor ? wall_t : curb_w) + 0.5 * s.default_paint.width;
  const Eigen::Vector2d c0(-out, -out), c1(X + out, -out), c2(X + out, Y + out), c3(-out, Y + out);
  const Eigen::Vector2d corners[] = {c0, c1, c2, c3};
  const Color wall_color =
      indoor ? Color(uni(0.55, 0.75), uni(0.55, 0.72), uni(0.5, 0.7)) : Color(0.6, 0.58, 0.55);
  for (int i = 0; i < 4; ++i) {
    if (indoor) {
      WallSpec w;
      w.from = corners[i];
      w.to = corners[(i + 1) % 4];
      w.height = wall_h;
      w.thickness = wall_t;
      w.color = wall_color;
      s.walls.push_back(w);
    } else {
      CurbSpec c;
      c.from = corners[i];
      c.to = corners[(i + 1) % 4];
      c.height = 0.15;
      c.width = curb_w;
      s.curbs.push_back(c);
    }
  }
  if (!indoor && U(rng) < 0.7) {
    // A building wall along the north edge behind the lot.
    WallSpec w;
    w.from = Eigen::Vector2d(X + 2, Y + 1.5);
    w.to = Eigen::Vector2d(-2, Y + 1.5);
    w.height = uni(3, 8);
    w.thickness = 0.4;
    w.color = Color(uni(0.5, 0.8), uni(0.45, 0.7), uni(0.4, 0.6));
    s.walls.push_back(w);
  }
  // Pillars (indoors) or lamp posts (outdoors) on the island's back line every few bays.
  const double py = 2 * bd + aisle;
  const double psize = indoor ? uni(0.4, 0.6) : 0.2;
  for (double x = aisle + 2 * bw; x < X - aisle - bw; x += 3 * bw) {
    PillarSpec p;
    p.center = Eigen::Vector2d(x, py);
    p.size = Eigen::Vector2d(psize, psize);
    p.height = indoor ? s.lighting.ceiling_height : 4.0;
    p.color = indoor ? Color(0.72, 0.7, 0.66) : Color(0.45, 0.46, 0.48);
    s.pillars.push_back(p);
  }
  int pseed = 0;
  for (size_t w = 0; w < s.walls.size(); ++w) {
    // Along the lot's edge (the edge walls run `out` past it at each end).
    const bool edge = indoor && w < 4;
    const double len = (s.walls[w].to - s.walls[w].from).norm() - (edge ? 2 * out : 0.0);
    const int face = 0;  // walls run counter-clockwise or face the lot: the left side
    for (double at = uni(1, 3); at < len - 1.0; at += uni(2.5, 5.0)) {
      PosterSpec p;
      p.on = "wall";
      p.index = static_cast<int>(w);
      p.at = at + (edge ? out : 0.0);
      p.face = face;
      p.size = Eigen::Vector2d(uni(0.6, 1.4), uni(0.7, 1.2));
      p.z = std::min(wall_h - p.size.y() / 2 - 0.05, uni(1.0, 1.8));
      p.kind = U(rng) < 0.3 ? "sign" : "poster";
      p.seed = pseed++;
      s.posters.push_back(p);
    }
  }
  for (size_t i = 0; i < s.pillars.size(); ++i) {
    PosterSpec p;
    p.on = "pillar";
    p.index = static_cast<int>(i);
    p.face = pick(4);
    p.size = Eigen::Vector2d(psize * 0.9, psize * (indoor ? 1.2 : 1.5));
    p.z = indoor ? 1.5 : 2.5;
    p.kind = "sign";
    p.seed = pseed++;
    s.posters.push_back(p);
  }
  return s;
}

}  // namespace valet::sim
