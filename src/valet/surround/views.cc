#include "valet/surround/views.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>

#include <Eigen/Dense>
#include <oneapi/tbb/parallel_for.h>

#include "valet/common/error.h"
#include "valet/geometry/box.h"

namespace valet::surround {

// ---------------------------------------------------------------------------------------------
// AVM geometry

int AvmGeometry::width() const { return int(std::lround(extent_width * ppm)); }
int AvmGeometry::height() const { return int(std::lround(extent_height * ppm)); }

Eigen::Vector2d AvmGeometry::to_pixel(const Eigen::Vector2d& g) const {
  return {0.5 * width() - (g.y() - center.y()) * ppm, 0.5 * height() - (g.x() - center.x()) * ppm};
}

Eigen::Vector2d AvmGeometry::to_ground(const Eigen::Vector2d& px) const {
  return {center.x() + (0.5 * height() - px.y()) / ppm,
          center.y() + (0.5 * width() - px.x()) / ppm};
}

std::string AvmGeometry::describe() const {
  char buf[160];
  std::snprintf(buf, sizeof buf, "%gx%g m at %g px/m (%dx%d), centre (%g, %g)", extent_width,
                extent_height, ppm, width(), height(), center.x(), center.y());
  return buf;
}

namespace {

// A 600 x 600 image around the footprint centre reaching across half an aisle sized by the
// vehicle's turning circle (2 r_min + width, the simulator's) and half a bay depth beyond the
// entrance, and never less than PS2.0's 10 m scaled to the lot: bays scale with the vehicle's
// width against a PS2.0-class car's 1.85 m (a 2.5 m x 5 m bay becomes 1.0 m x 2.0 m for the
// 0.75 m ride-on), as the simulator's generator scales them.
AvmGeometry turning_circle_geometry(const camera::VehicleGeometry& v, AvmGeometry g) {
  constexpr double kPs2CarWidth = 1.85, kBayDepth = 5.0;
  const double s = v.width > 0.0 ? v.width / kPs2CarWidth : v.length / 4.8;
  const double r_min =
      v.max_steer > 0.0 && v.wheelbase > 0.0 ? v.wheelbase / std::tan(v.max_steer) : 0.0;
  const double half = std::max(5.0 * s, r_min + 0.5 * v.width + 0.5 * kBayDepth * s);
  const double extent = std::ceil(2.0 * half / 0.5 - 1e-9) * 0.5;  // whole half metres
  g.extent_width = g.extent_height = extent;
  g.ppm = 600.0 / extent;
  return g;
}

}  // namespace

AvmGeometry default_avm_geometry(const camera::Rig& rig) {
  const camera::VehicleGeometry& v = rig.vehicle;
  AvmGeometry g;
  g.center = {v.footprint_center_x(), 0.0};
  // Passenger cars: PS2.0's 600 x 600 px = 10 m x 10 m at 60 px/m, exactly. A small vehicle
  // (the ride-on car) parks in a lot scaled to it, whose aisle, set by its turning circle, is
  // wide against those bays.
  if (v.length > 0.0 && v.length < 3.0) g = turning_circle_geometry(v, g);
  return g;
}

AvmGeometry lot_avm_geometry(const camera::Rig& rig) {
  return turning_circle_geometry(rig.vehicle, default_avm_geometry(rig));
}

// ---------------------------------------------------------------------------------------------
// Sampling the ground

namespace {

double smoothstep01(double t) {
  t = std::clamp(t, 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

bool in_sample_area(const camera::CameraModel& m, const Eigen::Vector2d& px) {
  return px.x() >= 0.0 && px.y() >= 0.0 && px.x() <= m.width() - 1.0 &&
         px.y() <= m.height() - 1.0;
}

}  // namespace

std::optional<Eigen::Vector3d> ground_bearing(const camera::RigCamera& cam, GroundMapping mapping,
                                              const Eigen::Vector2d& g) {
  const Eigen::Vector3d p = cam.T_vehicle_camera.inverse() * Eigen::Vector3d(g.x(), g.y(), 0.0);
  if (mapping == GroundMapping::kHomography && cam.ground_homography) {
    Eigen::Vector3d h = *cam.ground_homography * Eigen::Vector3d(g.x(), g.y(), 1.0);
    // A homography has no sign; take the one that points where the rigid pose looks.
    if (h.dot(p) < 0.0) h = -h;
    if (h.norm() < 1e-12) return std::nullopt;
    return h;
  }
  if (p.norm() < 1e-9) return std::nullopt;
  return p;
}

AvmSampler::AvmSampler(const camera::Rig& rig, const AvmOptions& opt) : opt_(opt) {
  if (opt.cameras.empty()) {
    for (const auto& c : rig.cameras) cams_.push_back(&c);
  } else {
    for (const auto& n : opt.cameras) cams_.push_back(&rig.camera(n));
  }
  if (cams_.empty()) throw InputError("rig '" + rig.name + "': no cameras");
  for (const camera::RigCamera* c : cams_) {
    if (!c->model) throw InputError("rig '" + rig.name + "': camera '" + c->name + "' has no model");
    const Eigen::Vector3d t = c->T_vehicle_camera.translation();
    const Eigen::Vector3d axis = c->T_vehicle_camera.rotation().col(2);
    cam_xy_.push_back(t.head<2>());
    Eigen::Vector2d h = axis.head<2>();
    // A camera looking straight down has no heading; its weight then ignores direction.
    cam_heading_.push_back(h.norm() > 1e-6 ? Eigen::Vector2d(h.normalized())
                                           : Eigen::Vector2d::Zero());
  }
  const camera::VehicleGeometry& v = rig.vehicle;
  for (const camera::RigCamera* c : cams_) cam_pos_.push_back(c->T_vehicle_camera.translation());
  if (opt.body_occlusion && v.length > 0.0 && v.width > 0.0) {
    double zmin = 1e9;
    for (const auto& p : cam_pos_) zmin = std::min(zmin, p.z());
    const Eigen::Vector3d lo(-v.rear_overhang, -0.5 * v.width, opt.body_bottom_m);
    const Eigen::Vector3d hi(v.wheelbase + v.front_overhang, 0.5 * v.width, 0.9 * zmin);
    for (const auto& p : cam_pos_) {
      // Pull the box face nearest the camera in behind it, so the camera sits on the outside.
      Eigen::Vector3d l = lo, h = hi;
      const double d[4] = {std::abs(p.x() - l.x()), std::abs(h.x() - p.x()),
                           std::abs(p.y() - l.y()), std::abs(h.y() - p.y())};
      const int k = int(std::min_element(d, d + 4) - d);
      constexpr double kGap = 0.02;
      if (k == 0) l.x() = std::max(l.x(), p.x() + kGap);
      if (k == 1) h.x() = std::min(h.x(), p.x() - kGap);
      if (k == 2) l.y() = std::max(l.y(), p.y() + kGap);
      if (k == 3) h.y() = std::min(h.y(), p.y() - kGap);
      const bool usable = h.z() > l.z() && h.x() > l.x() && h.y() > l.y();
      body_lo_.push_back(usable ? l : Eigen::Vector3d::Constant(1.0));
      body_hi_.push_back(usable ? h : Eigen::Vector3d::Constant(-1.0));  // empty box
    }
  }
  if (opt.mask_vehicle && v.length > 0.0 && v.width > 0.0) {
    const double m = opt.mask_margin;
    const double x0 = -v.rear_overhang - m, x1 = v.wheelbase + v.front_overhang + m;
    const double y = 0.5 * v.width + m;
    footprint_ = {{x1, y}, {x0, y}, {x0, -y}, {x1, -y}};
  }
}

bool AvmSampler::hidden_by_body(std::size_t k, const Eigen::Vector2d& g) const {
  if (body_lo_.empty()) return false;
  // Slab test of the segment camera → ground point against the box.
  const Eigen::Vector3d& a = cam_pos_[k];
  const Eigen::Vector3d d = Eigen::Vector3d(g.x(), g.y(), 0.0) - a;
  double t0 = 0.0, t1 = 1.0;
  return geometry::clip_to_box(a, d, body_lo_[k], body_hi_[k], &t0, &t1);
}

bool AvmSampler::masked(const Eigen::Vector2d& g) const {
  if (footprint_.empty()) return false;
  // Convex, counter-clockwise: inside when left of every edge.
  for (std::size_t i = 0; i < footprint_.size(); ++i) {
    const Eigen::Vector2d& a = footprint_[i];
    const Eigen::Vector2d& b = footprint_[(i + 1) % footprint_.size()];
    const Eigen::Vector2d e = b - a, d = g - a;
    if (e.x() * d.y() - e.y() * d.x() < 0.0) return false;
  }
  return true;
}

int AvmSampler::sample(const Eigen::Vector2d& g,
                       std::array<AvmSample, kMaxContributors>* out) const {
  if (masked(g)) return 0;
  constexpr int kMaxCams = 16;
  struct Cand {
    int cam;
    Eigen::Vector2d px;
    double edge, cost;
  };
  std::array<Cand, kMaxCams> cand;
  int n = 0;
  const double band = std::max(opt_.blend_band_deg, 1e-3) * M_PI / 180.0;
  const double fade_ang = std::max(opt_.edge_fade_deg, 1e-3) * M_PI / 180.0;
  const double fade_px = std::max(opt_.edge_fade_px, 1e-3);
  for (std::size_t k = 0; k < cams_.size() && n < kMaxCams; ++k) {
    const camera::RigCamera& c = *cams_[k];
    const auto bearing = ground_bearing(c, opt_.mapping, g);
    if (!bearing || hidden_by_body(k, g)) continue;
    const camera::CameraModel& m = *c.model;
    const double theta = camera::angle_from_axis(*bearing);
    if (theta >= m.max_angle()) continue;
    Eigen::Vector2d px;
    if (!m.project(*bearing, &px) || !in_sample_area(m, px)) continue;
    const double border =
        std::min({px.x(), px.y(), m.width() - 1.0 - px.x(), m.height() - 1.0 - px.y()});
    const double edge = smoothstep01((m.max_angle() - theta) / fade_ang) *
                        smoothstep01(border / fade_px);
    if (edge <= 0.0) continue;
    // Viewing angle: between the camera's heading and the direction to the point, on the ground.
    double alpha = 0.0;
    const Eigen::Vector2d d = g - cam_xy_[k];
    if (cam_heading_[k].squaredNorm() > 0.0 && d.norm() > 1e-9) {
      alpha = std::acos(std::clamp(cam_heading_[k].dot(d.normalized()), -1.0, 1.0));
    }
    // Fading cameras look "worse", so their neighbour takes over before they end.
    cand[n++] = {int(k), px, edge, alpha / band + 2.0 * (1.0 - edge)};
  }
  if (n == 0) return 0;
  double cmin = cand[0].cost;
  for (int i = 1; i < n; ++i) cmin = std::min(cmin, cand[i].cost);
  // Full weight for the best camera; the others fall smoothly to 0 one band away.
  std::array<AvmSample, kMaxCams> w;
  int m = 0;
  for (int i = 0; i < n; ++i) {
    const double wt = cand[i].edge * smoothstep01(1.0 - (cand[i].cost - cmin));
    if (wt > 1e-4) w[m++] = {cand[i].cam, cand[i].px, wt};
  }
  std::sort(w.begin(), w.begin() + m, [](auto& a, auto& b) { return a.weight > b.weight; });
  m = std::min(m, kMaxContributors);
  double sum = 0;
  for (int i = 0; i < m; ++i) sum += w[i].weight;
  for (int i = 0; i < m; ++i) {
    (*out)[i] = w[i];
    (*out)[i].weight /= sum;
  }
  return m;
}

// ---------------------------------------------------------------------------------------------
// Table builders

std::string describe_avm(const AvmOptions& opt, ViewKind kind) {
  std::string d = std::string(kind == ViewKind::kRoi ? "roi of avm " : "avm ") +
                  opt.geometry.describe() +
                  (opt.mapping == GroundMapping::kHomography ? ", ground by homography"
                                                             : ", ground by rigid pose");
  if (!opt.body_occlusion) d += ", no body occlusion";
  return d;
}

std::string describe_cubemap(const std::string& camera, int face_size) {
  return "cubemap of " + camera + ", face " + std::to_string(face_size) + " px";
}

std::string describe_perspective(const std::string& camera, const PerspectiveView& view) {
  const Eigen::Matrix3d& K = view.K;
  const bool rotated = !view.R_camera_view.isIdentity(1e-12);
  char desc[200];
  std::snprintf(desc, sizeof desc, "perspective of %s, %dx%d, K [%.2f %.2f %.2f %.2f]%s",
                camera.c_str(), view.width, view.height, K(0, 0), K(1, 1), K(0, 2), K(1, 2),
                rotated ? ", rotated" : "");
  return desc;
}

namespace {

// Runs row(y, &samples) for every target row in parallel and concatenates in row order.
Lut build_rows(LutHeader header, const std::function<void(int, std::vector<LutSample>*)>& row) {
  std::vector<std::vector<LutSample>> rows(std::size_t(header.height));
  tbb::parallel_for(0, header.height, [&](int y) { row(y, &rows[std::size_t(y)]); });
  std::size_t n = 0;
  for (const auto& r : rows) n += r.size();
  std::vector<LutSample> all;
  all.reserve(n);
  for (auto& r : rows) all.insert(all.end(), r.begin(), r.end());
  return Lut::build(std::move(header), std::move(all));
}

LutHeader avm_header(const camera::Rig& rig, const AvmOptions& opt, const AvmSampler& s,
                     ViewKind kind) {
  LutHeader h;
  h.kind = kind;
  h.rig_name = rig.name;
  h.rig_hash = rig_hash(rig);
  h.width = opt.geometry.width();
  h.height = opt.geometry.height();
  if (h.width <= 0 || h.height <= 0 || h.width > 16384 || h.height > 16384) {
    throw InputError("avm: image size " + std::to_string(h.width) + "x" +
                     std::to_string(h.height) + " out of range (check --extent and --ppm)");
  }
  h.description = describe_avm(opt, kind);
  for (const camera::RigCamera* c : s.cameras()) {
    h.sources.push_back({c->name, c->model->width(), c->model->height()});
  }
  return h;
}

void avm_row(const AvmGeometry& g, const AvmSampler& s, int y, int x0, int x1,
             std::vector<LutSample>* out) {
  std::array<AvmSample, kMaxContributors> smp;
  for (int x = x0; x < x1; ++x) {
    const int n = s.sample(g.to_ground(Eigen::Vector2d(x, y)), &smp);
    for (int i = 0; i < n; ++i) {
      out->push_back({std::uint32_t(y) * std::uint32_t(g.width()) + std::uint32_t(x),
                      std::uint8_t(smp[i].camera), float(smp[i].pixel.x()),
                      float(smp[i].pixel.y()), float(smp[i].weight)});
    }
  }
}

}  // namespace

Lut build_avm_lut(const camera::Rig& rig, const AvmOptions& opt) {
  const AvmSampler s(rig, opt);
  LutHeader h = avm_header(rig, opt, s, ViewKind::kAvm);
  const int w = h.width;
  return build_rows(std::move(h), [&](int y, std::vector<LutSample>* out) {
    avm_row(opt.geometry, s, y, 0, w, out);
  });
}

Lut build_roi_lut(const camera::Rig& rig, const AvmOptions& opt,
                  const std::vector<cv::Rect>& rois) {
  const AvmSampler s(rig, opt);
  LutHeader h = avm_header(rig, opt, s, ViewKind::kRoi);
  const cv::Rect image(0, 0, h.width, h.height);
  // Row spans of the union of the rectangles.
  std::vector<std::vector<std::pair<int, int>>> spans(std::size_t(h.height));
  for (const cv::Rect& r0 : rois) {
    const cv::Rect r = r0 & image;
    if (r.empty()) continue;
    h.rois.push_back(r);
    for (int y = r.y; y < r.y + r.height; ++y) spans[std::size_t(y)].push_back({r.x, r.x + r.width});
  }
  if (h.rois.empty()) throw InputError("roi: no rectangle inside the AVM image");
  for (auto& sp : spans) {
    std::sort(sp.begin(), sp.end());
    std::vector<std::pair<int, int>> merged;
    for (const auto& [a, b] : sp) {
      if (!merged.empty() && a <= merged.back().second) {
        merged.back().second = std::max(merged.back().second, b);
      } else {
        merged.push_back({a, b});
      }
    }
    sp = std::move(merged);
  }
  return build_rows(std::move(h), [&](int y, std::vector<LutSample>* out) {
    for (const auto& [a, b] : spans[std::size_t(y)]) avm_row(opt.geometry, s, y, a, b, out);
  });
}

std::vector<cv::Rect> side_strip_rois(const camera::Rig& rig, const AvmGeometry& g,
                                      double strip_width_m) {
  const double half = 0.5 * rig.vehicle.width;
  // Left of the vehicle is image left (smaller u).
  const double u_left_in = g.to_pixel({g.center.x(), half}).x();
  const double u_left_out = g.to_pixel({g.center.x(), half + strip_width_m}).x();
  const double u_right_in = g.to_pixel({g.center.x(), -half}).x();
  const double u_right_out = g.to_pixel({g.center.x(), -half - strip_width_m}).x();
  const cv::Rect image(0, 0, g.width(), g.height());
  auto strip = [&](double a, double b) {
    const int x0 = int(std::floor(std::min(a, b))), x1 = int(std::ceil(std::max(a, b)));
    return cv::Rect(x0, 0, x1 - x0, g.height()) & image;
  };
  return {strip(u_left_out, u_left_in), strip(u_right_in, u_right_out)};
}

// ---------------------------------------------------------------------------------------------
// Cubemap and perspective

const char* cube_face_name(CubeFace face) {
  switch (face) {
    case CubeFace::kFront: return "front";
    case CubeFace::kLeft: return "left";
    case CubeFace::kRight: return "right";
    case CubeFace::kUp: return "up";
    case CubeFace::kDown: return "down";
  }
  return "unknown";
}

Cubemap::Cubemap(int face_size) : face_(face_size) {
  if (face_size < 2 || face_size > 8192) {
    throw InputError("cubemap: face size " + std::to_string(face_size) + " out of range");
  }
  auto cols = [](Eigen::Vector3d x, Eigen::Vector3d y, Eigen::Vector3d z) {
    Eigen::Matrix3d R;
    R << x, y, z;
    return R;
  };
  const Eigen::Vector3d X = Eigen::Vector3d::UnitX(), Y = Eigen::Vector3d::UnitY(),
                        Z = Eigen::Vector3d::UnitZ();
  R_[int(CubeFace::kFront)] = Eigen::Matrix3d::Identity();
  R_[int(CubeFace::kLeft)] = cols(Z, Y, -X);
  R_[int(CubeFace::kRight)] = cols(-Z, Y, X);
  R_[int(CubeFace::kUp)] = cols(X, Z, -Y);
  R_[int(CubeFace::kDown)] = cols(X, -Z, Y);
}

cv::Rect Cubemap::face_rect(CubeFace face) const {
  static constexpr int kCol[5] = {1, 0, 2, 1, 1}, kRow[5] = {1, 1, 1, 0, 2};
  return {kCol[int(face)] * face_, kRow[int(face)] * face_, face_, face_};
}

std::optional<CubeFace> Cubemap::face_at(const Eigen::Vector2d& px) const {
  const int col = int(std::floor((px.x() + 0.5) / face_));
  const int row = int(std::floor((px.y() + 0.5) / face_));
  if (row == 1 && col == 0) return CubeFace::kLeft;
  if (row == 1 && col == 1) return CubeFace::kFront;
  if (row == 1 && col == 2) return CubeFace::kRight;
  if (row == 0 && col == 1) return CubeFace::kUp;
  if (row == 2 && col == 1) return CubeFace::kDown;
  return std::nullopt;
}

bool Cubemap::pixel_to_bearing(const Eigen::Vector2d& px, Eigen::Vector3d* bearing) const {
  const auto f = face_at(px);
  if (!f) return false;
  const cv::Rect r = face_rect(*f);
  const Eigen::Vector3d local((px.x() - r.x - principal()) / focal(),
                              (px.y() - r.y - principal()) / focal(), 1.0);
  *bearing = (R_[int(*f)] * local).normalized();
  return true;
}

bool Cubemap::bearing_to_pixel(const Eigen::Vector3d& b, Eigen::Vector2d* px,
                               CubeFace* face) const {
  int best = -1;
  double best_dot = 0.0;
  for (int i = 0; i < 5; ++i) {
    const double d = R_[i].col(2).dot(b);
    if (d > best_dot) {
      best_dot = d;
      best = i;
    }
  }
  // The back face (-z) is not part of the map.
  if (best < 0 || -b.z() >= best_dot) return false;
  const Eigen::Vector3d local = R_[best].transpose() * b;
  const cv::Rect r = face_rect(CubeFace(best));
  *px = {r.x + principal() + focal() * local.x() / local.z(),
         r.y + principal() + focal() * local.y() / local.z()};
  if (face) *face = CubeFace(best);
  return true;
}

namespace {

// A single-camera view: bearing(x, y, &b) gives the camera-frame ray of a target pixel.
Lut build_camera_view(const camera::Rig& rig, const std::string& camera, ViewKind kind, int width,
                      int height, const std::string& description,
                      const std::function<bool(int, int, Eigen::Vector3d*)>& bearing) {
  const camera::RigCamera& c = rig.camera(camera);
  if (!c.model) throw InputError("rig '" + rig.name + "': camera '" + camera + "' has no model");
  const camera::CameraModel& m = *c.model;
  LutHeader h;
  h.kind = kind;
  h.rig_name = rig.name;
  h.rig_hash = rig_hash(rig);
  h.width = width;
  h.height = height;
  h.description = description;
  h.sources.push_back({c.name, m.width(), m.height()});
  return build_rows(std::move(h), [&](int y, std::vector<LutSample>* out) {
    Eigen::Vector3d b;
    Eigen::Vector2d px;
    for (int x = 0; x < width; ++x) {
      if (!bearing(x, y, &b)) continue;
      if (camera::angle_from_axis(b) >= m.max_angle()) continue;
      if (!m.project(b, &px) || !in_sample_area(m, px)) continue;
      out->push_back({std::uint32_t(y) * std::uint32_t(width) + std::uint32_t(x), 0,
                      float(px.x()), float(px.y()), 1.0f});
    }
  });
}

}  // namespace

Lut build_cubemap_lut(const camera::Rig& rig, const std::string& camera, int face_size) {
  const Cubemap cube(face_size);
  return build_camera_view(
      rig, camera, ViewKind::kCubemap, cube.width(), cube.height(),
      describe_cubemap(camera, face_size),
      [&](int x, int y, Eigen::Vector3d* b) { return cube.pixel_to_bearing({x, y}, b); });
}

PerspectiveView PerspectiveView::from_fov(int width, int height, double hfov_deg) {
  if (width <= 0 || height <= 0 || width > 16384 || height > 16384) {
    throw InputError("perspective: bad size " + std::to_string(width) + "x" +
                     std::to_string(height));
  }
  if (!(hfov_deg > 1.0 && hfov_deg < 179.0)) {
    throw InputError("perspective: field of view must be in (1, 179) degrees");
  }
  PerspectiveView v;
  v.width = width;
  v.height = height;
  const double f = 0.5 * width / std::tan(0.5 * hfov_deg * M_PI / 180.0);
  v.K << f, 0, (width - 1) / 2.0, 0, f, (height - 1) / 2.0, 0, 0, 1;
  return v;
}

Lut build_perspective_lut(const camera::Rig& rig, const std::string& camera,
                          const PerspectiveView& view) {
  if (view.width <= 0 || view.height <= 0 || view.width > 16384 || view.height > 16384) {
    throw InputError("perspective: bad size");
  }
  const Eigen::Matrix3d M = view.R_camera_view * view.K.inverse();
  return build_camera_view(rig, camera, ViewKind::kPerspective, view.width, view.height,
                           describe_perspective(camera, view),
                           [&](int x, int y, Eigen::Vector3d* b) {
                             *b = M * Eigen::Vector3d(x, y, 1.0);
                             return true;
                           });
}

}  // namespace valet::surround
