#include "valet/sim/renderer.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>

#include "valet/sim/floor.h"

namespace valet::sim {
namespace {

using V3 = Eigen::Vector3f;
constexpr int kTile = 16;
constexpr float kFar = 1e6f;

inline uint64_t mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

inline float hash01(int64_t x, int64_t y, uint64_t seed) {
  const uint64_t h = mix64(static_cast<uint64_t>(x) * 0x632be59bd9b4e019ull ^
                           static_cast<uint64_t>(y) * 0x85157af5ull ^ seed);
  return static_cast<float>(h >> 40) * (1.0f / 16777216.0f);
}

// Value noise in [0, 1], lattice spacing 1.
inline float value_noise(float x, float y, uint64_t seed) {
  const float fx = std::floor(x), fy = std::floor(y);
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  float ax = x - fx, ay = y - fy;
  ax = ax * ax * (3 - 2 * ax);
  ay = ay * ay * (3 - 2 * ay);
  const float a = hash01(ix, iy, seed), b = hash01(ix + 1, iy, seed);
  const float c = hash01(ix, iy + 1, seed), d = hash01(ix + 1, iy + 1, seed);
  return (a + (b - a) * ax) + ((c + (d - c) * ax) - (a + (b - a) * ax)) * ay;
}

// Fraction of the interval [x - r, x + r] inside [lo, hi]: a box filter of one slab.
inline float slab_cover(float x, float r, float lo, float hi) {
  const float a = std::max(x - r, lo), b = std::min(x + r, hi);
  return std::clamp((b - a) / (2 * r), 0.0f, 1.0f);
}

struct PixelRay {
  float az, el;  // azimuth (vehicle frame) and elevation of the bearing, for the sky panorama
  float d[3];    // bearing, vehicle frame
  float du[3];   // bearing difference to the next column
  float dv[3];   // bearing difference to the next row
};

struct CameraTable {
  int w = 0, h = 0;
  Eigen::Vector3d origin;  // camera centre, vehicle frame
  std::vector<PixelRay> rays;
  std::vector<uint8_t> valid;  // 1: ray, 0: outside the image circle, 2: own body
  std::vector<float> body_shade;
  std::vector<float> vignette;
  int tiles_x = 0, tiles_y = 0;
  std::vector<V3> tile_dir;     // unit centre bearing per tile, vehicle frame
  std::vector<float> tile_cos;  // cos of the tile's cone half-angle
  std::vector<float> tile_sin;
  std::vector<float> tile_ang;
  std::vector<float> tile_tmax;  // longest ray to the ground in the tile (inf if any misses it)
  V3 gain = V3::Ones();          // exposure times white balance
};

// Per frame and camera: where it is and what each tile may see.
struct CameraFrame {
  float cx = 0, cy = 0, cz = 0;  // centre, world
  float c = 1, s = 0;            // vehicle heading
  float yaw = 0;
  std::vector<int> box_offset, boxes;            // CSR lists of candidate box groups per tile
  std::vector<float> box_near;                   // distance from the camera to each group's sphere
  std::vector<std::array<float, 4>> box_origin;  // camera centre in each box's frame (x, y, z)
};

struct Hit {
  float t = kFar;
  int box = -1;
  int axis = 0;  // 0 x, 1 y, 2 z face
  float sign = 0;
};

}  // namespace

struct Renderer::Impl {
  const World& world;
  camera::Rig rig;
  RenderOptions opt;
  FloorTexture floor;
  std::vector<CameraTable> cams;
  // Paint lookup grid.
  double gx0 = 0, gy0 = 0, gcell = 1;
  int gw = 0, gh = 0;
  std::vector<int> grid_offset, grid_pieces;
  std::array<uint8_t, 4097> tone{};
  bool indoor = false, outdoor_sun = false;
  V3 sun_dir = V3(0, 0, 1);
  float scale = 1;
  float glare_gain = 0;
  float exposure = 1;
  uint64_t world_seed = 1;
  struct GroupSphere {
    float x, y, z, r, r2;
  };
  std::vector<GroupSphere> spheres_;
  float detail_reach_ = 0, detail_freq_ = 1, detail_amp_ = 0;  // near-floor grain
  static constexpr int kDetail = 128;
  std::vector<float> detail_;
  static constexpr int kPanoW = 2048, kPanoH = 512;
  std::vector<V3> pano_;  // sky and skyline by world azimuth and elevation

  Impl(const World& w, const camera::Rig& r, const RenderOptions& o)
      : world(w), rig(r), opt(o), floor(w) {
    const Scenario& s = w.scenario;
    const LightingSpec& L = s.lighting;
    indoor = L.kind == "indoor";
    outdoor_sun = L.kind == "sun" && L.sun > 0;
    sun_dir = V3(std::cos(L.sun_azimuth) * std::cos(L.sun_elevation),
                 std::sin(L.sun_azimuth) * std::cos(L.sun_elevation), std::sin(L.sun_elevation));
    scale = static_cast<float>(std::clamp(s.car_size.y() / 1.8, 0.3, 2.0));
    world_seed = mix64(static_cast<uint64_t>(s.seed) + 12345);
    const float gloss = s.floor.material == "epoxy"      ? 1.0f
                        : s.floor.material == "concrete" ? 0.5f
                                                         : 0.2f;
    glare_gain = static_cast<float>(L.glare) * gloss;
    // Exposure so that the lit floor lands mid-grey whatever the lighting.
    double lit = L.ambient + (indoor ? 0.55 * L.light : L.sun * std::sin(L.sun_elevation));
    exposure = static_cast<float>(1.0 / std::max(0.2, lit));
    for (int i = 0; i <= 4096; ++i) {
      double x = i / 4096.0 * 2.0;                                     // linear 0..2
      x = x < 0.7 ? x : 0.7 + 0.3 * (1 - std::exp(-(x - 0.7) / 0.3));  // soft shoulder
      tone[i] = static_cast<uint8_t>(std::lround(255.0 * std::pow(std::min(1.0, x), 1 / 2.2)));
    }
    build_grid();
    detail_reach_ = static_cast<float>(2.0 * floor.texel());
    detail_freq_ = static_cast<float>(1.0 / (0.4 * floor.texel()));
    {
      std::mt19937_64 drng(world_seed + 17);
      std::normal_distribution<float> dn(0.0f, 0.5f);
      detail_.resize(kDetail * kDetail);
      for (float& x : detail_) x = std::clamp(dn(drng), -1.0f, 1.0f);
    }
    const std::string& mat = s.floor.material;
    detail_amp_ = static_cast<float>(s.floor.texture) * (mat == "asphalt"    ? 0.25f
                                                         : mat == "epoxy"    ? 0.03f
                                                         : mat == "concrete" ? 0.1f
                                                                             : 0.08f);
    for (const BoxGroup& g : world.groups) {
      const float rad = static_cast<float>(g.radius);
      spheres_.push_back({static_cast<float>(g.center.x()), static_cast<float>(g.center.y()),
                          static_cast<float>(g.center.z()), rad, rad * rad});
    }
    if (!indoor) {
      pano_.resize(kPanoW * kPanoH);
      for (int y = 0; y < kPanoH; ++y) {
        for (int x = 0; x < kPanoW; ++x) {
          const float az = static_cast<float>((x + 0.5) / kPanoW * 2 * M_PI - M_PI);
          const float el = static_cast<float>((y + 0.5) / kPanoH * M_PI / 2);
          pano_[y * kPanoW + x] =
              sky(V3(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)));
        }
      }
    }
    std::mt19937_64 rng(mix64(opt.seed));
    std::normal_distribution<double> N(0, 1);
    for (const auto& rc : rig.cameras) {
      cams.push_back(build_table(rc));
      if (opt.sensor_effects) {
        const double e = std::exp(s.effects.exposure_jitter * N(rng));
        const double wb = s.effects.white_balance_jitter;
        cams.back().gain =
            V3(float(e * std::exp(wb * N(rng))), float(e), float(e * std::exp(wb * N(rng))));
      }
    }
  }

  void build_grid() {
    const Scenario& s = world.scenario;
    const double m = 2.0 * scale;
    gx0 = s.extent[0] - m;
    gy0 = s.extent[1] - m;
    const double wx = s.extent[2] - s.extent[0] + 2 * m, wy = s.extent[3] - s.extent[1] + 2 * m;
    gcell = std::max(0.25 * scale, std::sqrt(wx * wy / 40000.0));
    gw = static_cast<int>(std::ceil(wx / gcell));
    gh = static_cast<int>(std::ceil(wy / gcell));
    std::vector<std::vector<int>> cells(gw * gh);
    const double pad = 0.5 * gcell;  // footprints wider than this are clipped
    for (size_t i = 0; i < world.pieces.size(); ++i) {
      const auto& b = world.pieces[i].bbox;
      const int x0 = std::max(0, static_cast<int>((b[0] - pad - gx0) / gcell));
      const int y0 = std::max(0, static_cast<int>((b[1] - pad - gy0) / gcell));
      const int x1 = std::min(gw - 1, static_cast<int>((b[2] + pad - gx0) / gcell));
      const int y1 = std::min(gh - 1, static_cast<int>((b[3] + pad - gy0) / gcell));
      for (int y = y0; y <= y1; ++y) {
        for (int x = x0; x <= x1; ++x) cells[y * gw + x].push_back(static_cast<int>(i));
      }
    }
    grid_offset.assign(gw * gh + 1, 0);
    for (int i = 0; i < gw * gh; ++i) {
      grid_offset[i + 1] = grid_offset[i] + static_cast<int>(cells[i].size());
      grid_pieces.insert(grid_pieces.end(), cells[i].begin(), cells[i].end());
    }
  }

  CameraTable build_table(const camera::RigCamera& rc) {
    const camera::CameraModel& cam = *rc.model;
    CameraTable t;
    t.w = cam.width();
    t.h = cam.height();
    t.origin = rc.T_vehicle_camera.translation();
    const Eigen::Matrix3d R = rc.T_vehicle_camera.rotation();
    const int W = t.w, H = t.h;
    // Bearings on a grid one larger than the image, for the neighbour differences.
    std::vector<Eigen::Vector3d> b((W + 1) * (H + 1));
    std::vector<uint8_t> ok((W + 1) * (H + 1));
    for (int v = 0; v <= H; ++v) {
      for (int u = 0; u <= W; ++u) {
        Eigen::Vector3d d;
        const bool good = cam.unproject(Eigen::Vector2d(u, v), &d);
        ok[v * (W + 1) + u] = good && angle_from_axis_ok(d, cam.max_angle());
        b[v * (W + 1) + u] = good ? Eigen::Vector3d(R * d.normalized()) : Eigen::Vector3d::Zero();
      }
    }
    t.rays.resize(W * H);
    t.valid.assign(W * H, 0);
    t.vignette.assign(W * H, 1.0f);
    t.body_shade.assign(W * H, 0.0f);
    const double vig = opt.sensor_effects ? world.scenario.effects.vignetting : 0.0;
    const Eigen::Vector3d axis = R.col(2);
    // The vehicle's own body: a box under the cameras, pulled in so that no camera is inside.
    const auto& g = rig.vehicle;
    Eigen::Vector3d lo(-g.rear_overhang, -g.width / 2, 0.12 * scale);
    Eigen::Vector3d hi(g.wheelbase + g.front_overhang, g.width / 2, 0.0);
    double zmin = 1e9;
    for (const auto& c : rig.cameras) zmin = std::min(zmin, c.T_vehicle_camera.translation().z());
    hi.z() = std::max(lo.z() + 0.05, 0.88 * zmin);
    // Each camera sits on the outside of the face nearest to it, as if mounted on the body.
    for (const auto& c : rig.cameras) {
      const Eigen::Vector3d p = c.T_vehicle_camera.translation();
      const double m = 0.02 * scale;
      const double d[4] = {std::abs(p.x() - lo.x()), std::abs(hi.x() - p.x()),
                           std::abs(p.y() - lo.y()), std::abs(hi.y() - p.y())};
      const int k = static_cast<int>(std::min_element(d, d + 4) - d);
      if (k == 0) lo.x() = std::max(lo.x(), p.x() + m);
      if (k == 1) hi.x() = std::min(hi.x(), p.x() - m);
      if (k == 2) lo.y() = std::max(lo.y(), p.y() + m);
      if (k == 3) hi.y() = std::min(hi.y(), p.y() - m);
    }
    for (int v = 0; v < H; ++v) {
      for (int u = 0; u < W; ++u) {
        const int i = v * W + u, j = v * (W + 1) + u;
        if (!ok[j]) continue;
        const Eigen::Vector3d& d = b[j];
        const Eigen::Vector3d du =
            ok[j + 1] ? Eigen::Vector3d(b[j + 1] - d) : Eigen::Vector3d(d - b[std::max(0, j - 1)]);
        const Eigen::Vector3d dv = ok[j + W + 1] ? Eigen::Vector3d(b[j + W + 1] - d)
                                                 : Eigen::Vector3d(d - b[std::max(0, j - W - 1)]);
        PixelRay& r = t.rays[i];
        for (int k = 0; k < 3; ++k) {
          r.d[k] = static_cast<float>(d[k]);
          r.du[k] = static_cast<float>(du[k]);
          r.dv[k] = static_cast<float>(dv[k]);
        }
        r.az = static_cast<float>(std::atan2(d.y(), d.x()));
        r.el = static_cast<float>(std::asin(std::clamp(d.z(), -1.0, 1.0)));
        t.valid[i] = 1;
        const double th = std::acos(std::clamp(d.dot(axis), -1.0, 1.0)) / cam.max_angle();
        t.vignette[i] = static_cast<float>(1.0 - vig * std::pow(std::min(1.0, th), 3.0));
        if (opt.own_body) {
          double tn = 0, tf = 1e9;
          int axis_hit = -1;
          for (int k = 0; k < 3; ++k) {
            if (std::abs(d[k]) < 1e-12) {
              if (t.origin[k] < lo[k] || t.origin[k] > hi[k]) tf = -1;
              continue;
            }
            double a = (lo[k] - t.origin[k]) / d[k], bb = (hi[k] - t.origin[k]) / d[k];
            if (a > bb) std::swap(a, bb);
            if (a > tn) {
              tn = a;
              axis_hit = k;
            }
            tf = std::min(tf, bb);
          }
          if (tn <= tf && tf > 0 && axis_hit >= 0) {
            t.valid[i] = 2;
            t.body_shade[i] = axis_hit == 2 ? 1.0f : 0.55f + 0.1f * static_cast<float>(axis_hit);
          }
        }
      }
    }
    // Tiles: the cone of bearings each covers.
    t.tiles_x = (W + kTile - 1) / kTile;
    t.tiles_y = (H + kTile - 1) / kTile;
    const int nt = t.tiles_x * t.tiles_y;
    t.tile_dir.assign(nt, V3::Zero());
    t.tile_cos.assign(nt, 1.0f);
    t.tile_sin.assign(nt, 0.0f);
    t.tile_ang.assign(nt, 0.0f);
    t.tile_tmax.assign(nt, 0.0f);
    for (int ty = 0; ty < t.tiles_y; ++ty) {
      for (int tx = 0; tx < t.tiles_x; ++tx) {
        const int k = ty * t.tiles_x + tx;
        V3 sum = V3::Zero();
        for (int v = ty * kTile; v < std::min(H, (ty + 1) * kTile); ++v) {
          for (int u = tx * kTile; u < std::min(W, (tx + 1) * kTile); ++u) {
            if (t.valid[v * W + u] == 1) sum += V3(t.rays[v * W + u].d);
          }
        }
        if (sum.norm() < 1e-9) {
          t.tile_cos[k] = 2.0f;  // nothing to render in this tile
          continue;
        }
        const V3 c = sum.normalized();
        float mc = 1.0f, tmax = 0.0f;
        for (int v = ty * kTile; v < std::min(H, (ty + 1) * kTile); ++v) {
          for (int u = tx * kTile; u < std::min(W, (tx + 1) * kTile); ++u) {
            if (t.valid[v * W + u] != 1) continue;
            const PixelRay& r = t.rays[v * W + u];
            mc = std::min(mc, c.dot(V3(r.d)));
            tmax = std::max(tmax, r.d[2] < -1e-4f ? static_cast<float>(-t.origin.z() / r.d[2])
                                                  : std::numeric_limits<float>::infinity());
          }
        }
        t.tile_tmax[k] = tmax;
        t.tile_dir[k] = c;
        t.tile_ang[k] = std::acos(std::clamp(mc, -1.0f, 1.0f)) + 0.002f;
        t.tile_cos[k] = std::cos(t.tile_ang[k]);
        t.tile_sin[k] = std::sin(t.tile_ang[k]);
      }
    }
    return t;
  }

  static bool angle_from_axis_ok(const Eigen::Vector3d& d, double max_angle) {
    return camera::angle_from_axis(d) <= max_angle + 1e-9;
  }

  CameraFrame prepare(const CameraTable& t, const geometry::SE2& pose) const {
    CameraFrame f;
    f.yaw = static_cast<float>(pose.theta());
    f.c = static_cast<float>(std::cos(pose.theta()));
    f.s = static_cast<float>(std::sin(pose.theta()));
    const Eigen::Vector2d cw = pose * Eigen::Vector2d(t.origin.x(), t.origin.y());
    f.cx = static_cast<float>(cw.x());
    f.cy = static_cast<float>(cw.y());
    f.cz = static_cast<float>(t.origin.z());
    const int nt = t.tiles_x * t.tiles_y;
    // Which box groups each tile's cone can see, nearest first so tracing can stop early.
    std::vector<std::vector<std::pair<float, int>>> lists(nt);
    for (size_t gi = 0; gi < world.groups.size(); ++gi) {
      const BoxGroup& g = world.groups[gi];
      const double dx = g.center.x() - cw.x(), dy = g.center.y() - cw.y();
      // Into the vehicle frame.
      const V3 p(static_cast<float>(f.c * dx + f.s * dy), static_cast<float>(-f.s * dx + f.c * dy),
                 static_cast<float>(g.center.z() - t.origin.z()));
      const float dist = p.norm();
      const float rad = static_cast<float>(g.radius);
      const bool inside = dist <= rad * 1.001f;
      const float sb = inside ? 1.0f : rad / dist, cb = std::sqrt(std::max(0.0f, 1 - sb * sb));
      const V3 ph = inside ? V3::Zero() : V3(p / dist);
      const float near = std::max(0.0f, dist - rad);
      for (int k = 0; k < nt; ++k) {
        if (t.tile_cos[k] > 1.5f) continue;
        if (!inside && near > t.tile_tmax[k]) continue;
        // cos(tile angle + beta), or "always" once the sum passes pi.
        const float ca = t.tile_cos[k], sa = t.tile_sin[k];
        const bool wide = inside || (ca * cb - sa * sb < -0.999f);
        if (wide || t.tile_dir[k].dot(ph) >= ca * cb - sa * sb) {
          lists[k].emplace_back(near, static_cast<int>(gi));
        }
      }
    }
    f.box_offset.assign(nt + 1, 0);
    for (int k = 0; k < nt; ++k) {
      std::sort(lists[k].begin(), lists[k].end());
      f.box_offset[k + 1] = f.box_offset[k] + static_cast<int>(lists[k].size());
      for (const auto& e : lists[k]) {
        f.boxes.push_back(e.second);
        f.box_near.push_back(e.first);
      }
    }
    f.box_origin.resize(world.boxes.size());
    for (size_t i = 0; i < world.boxes.size(); ++i) {
      const Box& b = world.boxes[i];
      const double dx = cw.x() - b.center.x(), dy = cw.y() - b.center.y();
      f.box_origin[i] = {static_cast<float>(b.c * dx + b.s * dy),
                         static_cast<float>(-b.s * dx + b.c * dy), f.cz, 0.0f};
    }
    return f;
  }

  inline Hit trace_boxes(const CameraFrame& f, int tile, const V3& d, float tmax) const {
    Hit h;
    h.t = tmax;
    for (int q = f.box_offset[tile]; q < f.box_offset[tile + 1]; ++q) {
      // Bounding sphere first: most groups are missed or lie beyond the ground hit.
      if (f.box_near[q] > h.t) break;  // the rest are farther than the hit so far
      const GroupSphere& gs = spheres_[f.boxes[q]];
      const float ox = gs.x - f.cx, oy = gs.y - f.cy, oz = gs.z - f.cz;
      const float bd = ox * d.x() + oy * d.y() + oz * d.z();
      const float c2 = ox * ox + oy * oy + oz * oz;
      if (bd + gs.r < 0 || bd - gs.r > h.t || c2 - bd * bd > gs.r2) continue;
      const BoxGroup& grp = world.groups[f.boxes[q]];
      for (int bi = grp.first; bi < grp.first + grp.count; ++bi) {
        const Box& b = world.boxes[bi];
        const auto& o = f.box_origin[bi];
        const float bc = static_cast<float>(b.c), bs = static_cast<float>(b.s);
        const float lx = bc * d.x() + bs * d.y(), ly = -bs * d.x() + bc * d.y();
        const float dl[3] = {lx, ly, d.z()};
        const float lo[3] = {-static_cast<float>(b.half.x()), -static_cast<float>(b.half.y()),
                             static_cast<float>(b.z0)};
        const float hi[3] = {static_cast<float>(b.half.x()), static_cast<float>(b.half.y()),
                             static_cast<float>(b.z1)};
        float tn = 0, tf = h.t;
        int ax = -1;
        float sg = 0;
        bool miss = false;
        for (int k = 0; k < 3; ++k) {
          if (std::abs(dl[k]) < 1e-9f) {
            if (o[k] < lo[k] || o[k] > hi[k]) {
              miss = true;
              break;
            }
            continue;
          }
          const float inv = 1.0f / dl[k];
          float a = (lo[k] - o[k]) * inv, c = (hi[k] - o[k]) * inv;
          float s = -1;
          if (a > c) {
            std::swap(a, c);
            s = 1;
          }
          if (a > tn) {
            tn = a;
            ax = k;
            sg = s;
          }
          tf = std::min(tf, c);
          if (tn > tf) {
            miss = true;
            break;
          }
        }
        if (!miss && ax >= 0 && tn < h.t) {
          h.t = tn;
          h.box = bi;
          h.axis = ax;
          h.sign = sg;
        }
      }
    }
    return h;
  }

  V3 sky(const V3& d) const {
    const Scenario& s = world.scenario;
    const float el = std::asin(std::clamp(d.z(), -1.0f, 1.0f));
    const float az = std::atan2(d.y(), d.x());
    // A skyline of buildings and trees around the lot.
    const int bin = static_cast<int>(std::floor((az + M_PI) / (2 * M_PI) * 90));
    const float hb = hash01(bin, 7, world_seed);
    const bool tree = hb < 0.45f;
    float top = tree ? 0.05f + 0.05f * value_noise(az * 40, 0.5f, world_seed) + 0.03f * hb
                     : 0.06f + 0.16f * hash01(bin, 9, world_seed);
    if (el < top) {
      const float v = hash01(bin, 11, world_seed);
      V3 c = tree ? V3(0.03f, 0.05f, 0.025f) * (0.8f + 0.6f * value_noise(az * 120, el * 120, 3))
                  : V3(0.12f, 0.12f, 0.13f) * (0.6f + 1.4f * v);
      if (!tree) {
        // Rows of windows.
        const float wy = el * 250, wx = az * 250;
        if (std::fmod(std::abs(wy), 3.0f) < 1.2f && std::fmod(std::abs(wx), 2.5f) < 1.3f) c *= 0.5f;
      }
      const float light = static_cast<float>(s.lighting.ambient + 0.5 * s.lighting.sun);
      return c * light;
    }
    const bool overcast = s.lighting.kind == "overcast";
    const V3 horizon = overcast ? V3(0.75f, 0.76f, 0.78f) : V3(0.62f, 0.72f, 0.85f);
    const V3 zenith = overcast ? V3(0.55f, 0.56f, 0.6f) : V3(0.16f, 0.3f, 0.62f);
    const float k = std::sqrt(std::max(0.0f, el) / 1.5708f);
    V3 c = horizon + (zenith - horizon) * k;
    if (!overcast && s.lighting.sun > 0 && d.dot(sun_dir) > 0.9995f) c = V3(8, 8, 7);
    return c * 1.6f;
  }

  V3 shade_box(const Hit& h, const V3& o, const V3& d) const {
    const Box& b = world.boxes[h.box];
    const Scenario& s = world.scenario;
    const V3 p = o + d * h.t;
    // Normal in world.
    V3 n(0, 0, 1);
    if (h.axis == 0) n = V3(static_cast<float>(b.c), static_cast<float>(b.s), 0) * h.sign;
    if (h.axis == 1) n = V3(static_cast<float>(-b.s), static_cast<float>(b.c), 0) * h.sign;
    if (h.axis == 2) n = V3(0, 0, h.sign);
    V3 albedo = b.color;
    const float dx = p.x() - static_cast<float>(b.center.x());
    const float dy = p.y() - static_cast<float>(b.center.y());
    const float lx = static_cast<float>(b.c) * dx + static_cast<float>(b.s) * dy;
    const float ly = -static_cast<float>(b.s) * dx + static_cast<float>(b.c) * dy;
    if (b.kind == BoxKind::kPoster && h.axis == 0 && h.sign > 0 && b.texture >= 0) {
      const cv::Mat& tex = world.textures[b.texture];
      const float u = 0.5f - ly / static_cast<float>(2 * b.half.y());
      const float v = static_cast<float>((b.z1 - p.z()) / (b.z1 - b.z0));
      const int tx = std::clamp(static_cast<int>(u * tex.cols), 0, tex.cols - 1);
      const int ty = std::clamp(static_cast<int>(v * tex.rows), 0, tex.rows - 1);
      const cv::Vec3f c = tex.at<cv::Vec3f>(ty, tx);
      albedo = V3(c[0], c[1], c[2]);
    } else if (b.kind == BoxKind::kWall || b.kind == BoxKind::kPillar || b.kind == BoxKind::kCurb) {
      // Concrete: blotches and fine grain so SLAM has something to hold on to.
      const float sc = 1.0f / (0.4f * scale);
      const float u = h.axis == 0 ? ly : lx;
      const float q = 0.75f + 0.35f * value_noise(u * sc + 31 * h.box, p.z() * sc, world_seed) +
                      0.12f * value_noise(u * sc * 9, p.z() * sc * 9, world_seed + 1);
      albedo *= q;
      if (b.kind == BoxKind::kPillar && p.z() < 0.5f * scale) {
        // Hazard band at the foot of pillars.
        const float st = std::fmod(std::abs(u + p.z()) / (0.15f * scale), 2.0f);
        albedo = st < 1.0f ? V3(0.6f, 0.45f, 0.02f) : V3(0.02f, 0.02f, 0.02f);
      }
      if (b.kind == BoxKind::kWall && p.z() < 0.3f * scale) albedo *= 0.7f;  // skirting
    } else if (b.kind == BoxKind::kCarBody && h.axis != 2) {
      // Lights front and back, a darker bumper line.
      const float zr = static_cast<float>((p.z() - b.z0) / (b.z1 - b.z0));
      if (h.axis == 0 && zr > 0.55f && zr < 0.8f && std::abs(ly) > 0.6f * b.half.y()) {
        albedo = h.sign > 0 ? V3(0.8f, 0.8f, 0.75f) : V3(0.6f, 0.02f, 0.02f);
      } else if (zr < 0.25f) {
        albedo *= 0.4f;
      }
    }
    const LightingSpec& L = s.lighting;
    float light = static_cast<float>(L.ambient) * (0.75f + 0.25f * n.z());
    if (outdoor_sun) light += static_cast<float>(L.sun) * std::max(0.0f, n.dot(sun_dir));
    if (indoor) light += static_cast<float>(L.light) * (0.25f + 0.35f * n.z());
    const float foot = std::clamp(p.z() / (0.4f * scale), 0.0f, 1.0f);
    light *= 0.65f + 0.35f * foot;
    V3 c = albedo * light;
    if (b.kind == BoxKind::kCarGlass || b.kind == BoxKind::kCarBody) {
      // A little sky in the glass and the paint.
      const V3 r = d - 2 * d.dot(n) * n;
      const float k = b.kind == BoxKind::kCarGlass ? 0.18f : 0.05f;
      c += (r.z() > 0 ? (indoor ? V3(0.1f, 0.1f, 0.1f) : sky(r) * 0.4f) : V3(0.02f, 0.02f, 0.02f)) *
           k;
    }
    return c;
  }

  V3 shade_ceiling(const V3& p) const {
    const LightingSpec& L = world.scenario.lighting;
    const double sx = L.light_spacing.x(), sy = L.light_spacing.y();
    const double ex = world.scenario.extent[0], ey = world.scenario.extent[1];
    const double fx = (p.x() - ex) / sx - 0.5, fy = (p.y() - ey) / sy - 0.5;
    const double lx = (fx - std::round(fx)) * sx, ly = (fy - std::round(fy)) * sy;
    if (std::abs(lx) < L.light_size.x() / 2 && std::abs(ly) < L.light_size.y() / 2) {
      return V3(3.0f, 3.0f, 2.8f);
    }
    // Beams across the ceiling every light spacing.
    const bool beam = std::abs(ly) > sy / 2 - 0.15 * scale;
    const float q = 0.8f + 0.3f * value_noise(p.x() * 2, p.y() * 2, world_seed + 3);
    return V3(0.35f, 0.35f, 0.34f) * q * static_cast<float>(L.ambient * 0.6 + 0.1) *
           (beam ? 0.6f : 1.0f);
  }

  V3 shade_ground(const CameraFrame& f, const CameraTable& t, const PixelRay& r, const V3& d,
                  float tg) const {
    const float gx = f.cx + tg * d.x(), gy = f.cy + tg * d.y();
    // Ground footprint of the pixel: derivatives of the hit point along columns and rows.
    const float c = f.c, s = f.s;
    const V3 du(c * r.du[0] - s * r.du[1], s * r.du[0] + c * r.du[1], r.du[2]);
    const V3 dv(c * r.dv[0] - s * r.dv[1], s * r.dv[0] + c * r.dv[1], r.dv[2]);
    const float iz = 1.0f / d.z();
    const float gux = tg * (du.x() - d.x() * du.z() * iz),
                guy = tg * (du.y() - d.y() * du.z() * iz);
    const float gvx = tg * (dv.x() - d.x() * dv.z() * iz),
                gvy = tg * (dv.y() - d.y() * dv.z() * iz);
    const float fp =
        std::min(5.0f, std::sqrt(std::max(gux * gux + guy * guy, gvx * gvx + gvy * gvy)));
    V3 albedo;
    float irr;
    floor.sample(gx, gy, fp, &albedo, &irr);
    if (fp < detail_reach_) {
      // Closer than the baked texture resolves: add procedural grain so near floor stays sharp.
      const float k = 1.0f - fp / detail_reach_;
      // A tiled noise patch, bilinear: far cheaper than evaluating noise per pixel.
      const float ux = gx * detail_freq_, uy = gy * detail_freq_;
      const float fx = std::floor(ux), fy = std::floor(uy);
      const int ix = static_cast<int>(fx) & (kDetail - 1),
                iy = static_cast<int>(fy) & (kDetail - 1);
      const int jx = (ix + 1) & (kDetail - 1), jy = (iy + 1) & (kDetail - 1);
      const float ax = ux - fx, ay = uy - fy;
      const float* D = detail_.data();
      const float n = (1 - ay) * ((1 - ax) * D[iy * kDetail + ix] + ax * D[iy * kDetail + jx]) +
                      ay * ((1 - ax) * D[jy * kDetail + ix] + ax * D[jy * kDetail + jx]);
      albedo *= 1.0f + detail_amp_ * k * n;
    }
    if (opt.markings) {
      const int cx = static_cast<int>((gx - gx0) / gcell),
                cy = static_cast<int>((gy - gy0) / gcell);
      if (cx >= 0 && cy >= 0 && cx < gw && cy < gh) {
        const int cell = cy * gw + cx;
        for (int q = grid_offset[cell]; q < grid_offset[cell + 1]; ++q) {
          const PaintPiece& pc = world.pieces[grid_pieces[q]];
          float cov = 1.0f;
          for (int k = 0; k < pc.slab_count && cov > 0; ++k) {
            const Slab& sl = pc.slabs[k];
            const float x = sl.nx * gx + sl.ny * gy;
            const float rr =
                0.5f * (std::abs(sl.nx * gux + sl.ny * guy) + std::abs(sl.nx * gvx + sl.ny * gvy)) +
                1e-5f;
            cov *= slab_cover(x, rr, sl.lo, sl.hi);
          }
          if (cov <= 0) continue;
          if (pc.wear > 0) {
            const float ws = 1.0f / (0.12f * scale);
            const float n = 0.7f * value_noise(gx * ws, gy * ws, world_seed + pc.marking) +
                            0.3f * value_noise(gx * ws * 6, gy * ws * 6, world_seed + 7);
            cov *= std::clamp((n - pc.wear * 1.1f) * 4 + 1, 0.0f, 1.0f) * (1 - 0.35f * pc.wear);
          }
          albedo += (pc.color - albedo) * cov;
        }
      }
    }
    V3 col = albedo * irr;
    if (indoor && glare_gain > 0) {
      // Glossy floor: follow the mirrored ray up to the lamp plane and see how much of a lamp
      // panel it covers, blurred by the floor's roughness over the reflected path. The spot
      // moves with the viewpoint, as in the paper's indoor failure case.
      const LightingSpec& L = world.scenario.lighting;
      const float up = static_cast<float>(L.ceiling_height) / -d.z();
      const float qx = gx + d.x() * up, qy = gy + d.y() * up;
      const float sx = static_cast<float>(L.light_spacing.x()),
                  sy = static_cast<float>(L.light_spacing.y());
      const float fx = (qx - static_cast<float>(world.scenario.extent[0])) / sx - 0.5f;
      const float fy = (qy - static_cast<float>(world.scenario.extent[1])) / sy - 0.5f;
      const float rx = fx - std::round(fx), ry = fy - std::round(fy);
      const float lx = rx * sx, ly = ry * sy;
      const float hx = static_cast<float>(L.light_size.x() / 2),
                  hy = static_cast<float>(L.light_size.y() / 2);
      const int ix = static_cast<int>(std::round(fx)), iy = static_cast<int>(std::round(fy));
      const Eigen::Vector4d& e = world.scenario.extent;
      const float inside =
          ix >= 0 && iy >= 0 && e[0] + (ix + 0.5) * sx < e[2] && e[1] + (iy + 0.5) * sy < e[3]
              ? 1.0f
              : 0.0f;
      const float blur = static_cast<float>(L.glare_width) * up + fp;
      float g = slab_cover(lx, blur, -hx, hx) * slab_cover(ly, blur, -hy, hy);
      // A wider, fainter sheen around each reflection.
      const float wide = 4 * blur;
      g += 0.25f * slab_cover(lx, wide, -hx, hx) * slab_cover(ly, wide, -hy, hy);
      // Reflections strengthen towards grazing angles.
      const float gz = 1.0f + d.z();
      const float fres = 0.35f + 0.65f * gz * gz * gz;
      col += V3(1.0f, 0.97f, 0.9f) * (g * glare_gain * fres * inside * 2.5f);
    }
    (void)t;
    return col;
  }

  V3 shade_pixel(const CameraTable& t, const CameraFrame& f, int i, int tile) const {
    const PixelRay& r = t.rays[i];
    const V3 d(f.c * r.d[0] - f.s * r.d[1], f.s * r.d[0] + f.c * r.d[1], r.d[2]);
    float tg = kFar;
    if (d.z() < -1e-5f) tg = -f.cz / d.z();
    float tc = kFar;
    if (indoor && d.z() > 1e-5f) {
      tc = (static_cast<float>(world.scenario.lighting.ceiling_height) - f.cz) / d.z();
    }
    const float tmax = std::min(tg, tc);
    const Hit h = trace_boxes(f, tile, d, tmax);
    const V3 o(f.cx, f.cy, f.cz);
    if (h.box >= 0) return shade_box(h, o, d);
    if (tg < kFar) {
      V3 c = shade_ground(f, t, r, d, tg);
      if (!indoor && tg > 40.0f * scale) {
        const float k = std::min(1.0f, (tg - 40.0f * scale) / (200.0f * scale));
        c += (sky(V3(d.x(), d.y(), 0.001f)) * 0.6f - c) * k;
      }
      return c;
    }
    if (tc < kFar) return shade_ceiling(o + d * tc);
    if (indoor) return V3(0.05f, 0.05f, 0.05f);
    float az = r.az + f.yaw;
    if (az >= static_cast<float>(M_PI)) az -= static_cast<float>(2 * M_PI);
    if (az < -static_cast<float>(M_PI)) az += static_cast<float>(2 * M_PI);
    const int px = std::clamp(
        static_cast<int>((az + static_cast<float>(M_PI)) * static_cast<float>(kPanoW / (2 * M_PI))),
        0, kPanoW - 1);
    const int py =
        std::clamp(static_cast<int>(r.el * static_cast<float>(kPanoH / (M_PI / 2))), 0, kPanoH - 1);
    return pano_[py * kPanoW + px];
  }

  void render(const std::vector<geometry::SE2>& poses, int frame, std::vector<cv::Mat>* images) {
    const int nc = static_cast<int>(cams.size());
    std::vector<std::vector<CameraFrame>> frames(nc);
    tbb::parallel_for(0, nc, [&](int c) {
      for (const auto& p : poses) frames[c].push_back(prepare(cams[c], p));
    });
    images->resize(nc);
    std::vector<int> row_start(nc + 1, 0);
    for (int c = 0; c < nc; ++c) {
      (*images)[c].create(cams[c].h, cams[c].w, CV_8UC3);
      row_start[c + 1] = row_start[c] + cams[c].h;
    }
    const float sigma = opt.sensor_effects ? static_cast<float>(world.scenario.effects.noise) : 0;
    const uint64_t fseed = mix64(opt.seed * 1315423911ull + static_cast<uint64_t>(frame));
    const float inv_n = 1.0f / static_cast<float>(poses.size());
    tbb::parallel_for(
        tbb::blocked_range<int>(0, row_start[nc], 4), [&](const tbb::blocked_range<int>& range) {
          for (int row = range.begin(); row < range.end(); ++row) {
            int c = 0;
            while (row >= row_start[c + 1]) ++c;
            const int v = row - row_start[c];
            const CameraTable& t = cams[c];
            cv::Vec3b* out = (*images)[c].ptr<cv::Vec3b>(v);
            const V3 gain = t.gain * exposure;
            for (int u = 0; u < t.w; ++u) {
              const int i = v * t.w + u;
              if (t.valid[i] == 0) {
                out[u] = cv::Vec3b(0, 0, 0);
                continue;
              }
              V3 col;
              if (t.valid[i] == 2) {
                col = V3(0.05f, 0.05f, 0.055f) * t.body_shade[i] / exposure;
              } else {
                const int tile = (v / kTile) * t.tiles_x + u / kTile;
                col = V3::Zero();
                for (const CameraFrame& f : frames[c]) col += shade_pixel(t, f, i, tile);
                col *= inv_n;
              }
              col = col.cwiseProduct(gain) * t.vignette[i];
              uint8_t bgr[3];
              const uint64_t h =
                  sigma > 0
                      ? mix64(fseed ^ (static_cast<uint64_t>(c) << 40) ^ static_cast<uint64_t>(i))
                      : 0;
              for (int k = 0; k < 3; ++k) {
                const float x = std::clamp(col[k], 0.0f, 2.0f);
                float y = tone[static_cast<int>(x * 2048.0f)];
                if (sigma > 0) {
                  // Approximately Gaussian: the sum of four bytes of the hash, per channel.
                  const uint64_t hk = k == 0 ? h : mix64(h + k);
                  const float sum = static_cast<float>((hk & 255) + ((hk >> 8) & 255) +
                                                       ((hk >> 16) & 255) + ((hk >> 24) & 255));
                  y += sigma * (sum - 510.0f) * (1.0f / 147.8f);
                }
                bgr[2 - k] = static_cast<uint8_t>(std::clamp(y + 0.5f, 0.0f, 255.0f));
              }
              out[u] = cv::Vec3b(bgr[0], bgr[1], bgr[2]);
            }
          }
        });
  }
};

Renderer::Renderer(const World& world, const camera::Rig& rig, const RenderOptions& options)
    : impl_(std::make_unique<Impl>(world, rig, options)) {}
Renderer::~Renderer() = default;

void Renderer::render(const geometry::SE2& pose, int frame, std::vector<cv::Mat>* images) {
  impl_->render({pose}, frame, images);
}
void Renderer::render(const std::vector<geometry::SE2>& poses, int frame,
                      std::vector<cv::Mat>* images) {
  impl_->render(poses.empty() ? std::vector<geometry::SE2>{geometry::SE2()} : poses, frame, images);
}
const camera::Rig& Renderer::rig() const { return impl_->rig; }

}  // namespace valet::sim
