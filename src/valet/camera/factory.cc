#include "valet/camera/factory.h"

#include <cmath>

#include "valet/camera/models.h"
#include "valet/common/error.h"

namespace valet::camera {
namespace {

double need(const ModelSpec& s, const std::string& key) {
  auto it = s.scalars.find(key);
  if (it == s.scalars.end()) throw InputError("intrinsics." + key + ": missing");
  if (!std::isfinite(it->second)) throw InputError("intrinsics." + key + ": not a finite number");
  return it->second;
}

double optional(const ModelSpec& s, const std::string& key, double fallback) {
  auto it = s.scalars.find(key);
  if (it == s.scalars.end()) return fallback;
  if (!std::isfinite(it->second)) throw InputError("intrinsics." + key + ": not a finite number");
  return it->second;
}

void positive(double v, const std::string& key) {
  if (!(v > 0)) throw InputError("intrinsics." + key + ": must be positive, got " + std::to_string(v));
}

// The principal point may sit off-centre, but not far outside the sensor.
void centre(double c, int size, const std::string& key) {
  if (c < -size || c > 2.0 * size) {
    throw InputError("intrinsics." + key + ": " + std::to_string(c) + " is far outside the image");
  }
}

void check_unknown(const ModelSpec& s, std::initializer_list<const char*> allowed) {
  for (const auto& [k, v] : s.scalars) {
    bool ok = false;
    for (const char* a : allowed) ok = ok || k == a;
    if (!ok) throw InputError("intrinsics." + k + ": unknown parameter for model " + s.model);
  }
}

}  // namespace

std::unique_ptr<CameraModel> make_camera(const ModelSpec& s) {
  if (s.width <= 0 || s.width > 16384) throw InputError("width: must be in 1..16384");
  if (s.height <= 0 || s.height > 16384) throw InputError("height: must be in 1..16384");
  if (!std::isfinite(s.max_fov_deg) || s.max_fov_deg < 0 || s.max_fov_deg > 360) {
    throw InputError("max_fov_deg: must be in [0, 360] (0: the model default)");
  }
  if (s.model == "kannala_brandt") {
    check_unknown(s, {"fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"});
    KannalaBrandtParams p{need(s, "fx"), need(s, "fy"), need(s, "cx"), need(s, "cy"),
                          need(s, "k1"), need(s, "k2"), need(s, "k3"), need(s, "k4")};
    positive(p.fx, "fx");
    positive(p.fy, "fy");
    centre(p.cx, s.width, "cx");
    centre(p.cy, s.height, "cy");
    return std::make_unique<KannalaBrandtCamera>(s.width, s.height, p, s.max_fov_deg);
  }
  if (s.model == "pinhole_radtan") {
    check_unknown(s, {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"});
    PinholeRadTanParams p{need(s, "fx"),          need(s, "fy"),          need(s, "cx"),
                          need(s, "cy"),          optional(s, "k1", 0.0), optional(s, "k2", 0.0),
                          optional(s, "p1", 0.0), optional(s, "p2", 0.0), optional(s, "k3", 0.0)};
    positive(p.fx, "fx");
    positive(p.fy, "fy");
    centre(p.cx, s.width, "cx");
    centre(p.cy, s.height, "cy");
    if (s.max_fov_deg >= 180) throw InputError("max_fov_deg: a pinhole model must stay below 180");
    return std::make_unique<PinholeRadTanCamera>(s.width, s.height, p, s.max_fov_deg);
  }
  if (s.model == "double_sphere") {
    check_unknown(s, {"fx", "fy", "cx", "cy", "xi", "alpha"});
    DoubleSphereParams p{need(s, "fx"), need(s, "fy"), need(s, "cx"),
                         need(s, "cy"), need(s, "xi"), need(s, "alpha")};
    positive(p.fx, "fx");
    positive(p.fy, "fy");
    centre(p.cx, s.width, "cx");
    centre(p.cy, s.height, "cy");
    if (p.alpha < 0 || p.alpha > 1) throw InputError("intrinsics.alpha: must be in [0, 1]");
    if (p.xi <= -1 || p.xi > 10) throw InputError("intrinsics.xi: must be in (-1, 10]");
    return std::make_unique<DoubleSphereCamera>(s.width, s.height, p, s.max_fov_deg);
  }
  if (s.model == "ocam") {
    check_unknown(s, {"c", "d", "e", "cx", "cy"});
    OCamParams p;
    auto poly = s.arrays.find("poly");
    if (poly == s.arrays.end() || poly->second.size() < 2) {
      throw InputError("intrinsics.poly: missing or fewer than 2 coefficients");
    }
    p.poly = poly->second;
    auto inv = s.arrays.find("inv_poly");
    if (inv != s.arrays.end()) p.inv_poly = inv->second;
    for (const auto& [name, arr] : s.arrays) {
      if (name != "poly" && name != "inv_poly") {
        throw InputError("intrinsics." + name + ": unknown parameter for model ocam");
      }
      for (double v : arr) {
        if (!std::isfinite(v)) throw InputError("intrinsics." + name + ": not a finite number");
      }
    }
    if (p.poly[0] == 0) throw InputError("intrinsics.poly: a0 must not be zero");
    p.c = need(s, "c");
    p.d = need(s, "d");
    p.e = need(s, "e");
    p.cx = need(s, "cx");
    p.cy = need(s, "cy");
    if (std::abs(p.c - p.d * p.e) < 1e-9) throw InputError("intrinsics.c: affine matrix is singular");
    centre(p.cx, s.width, "cx");
    centre(p.cy, s.height, "cy");
    if (p.inv_poly.empty()) p = fit_ocam_inverse_poly(p, s.width, s.height, s.max_fov_deg);
    return std::make_unique<OCamCamera>(s.width, s.height, p, s.max_fov_deg);
  }
  throw InputError("model: unknown camera model '" + s.model +
                   "' (kannala_brandt, ocam, pinhole_radtan, double_sphere)");
}

ModelSpec spec_of(const CameraModel& cam) {
  ModelSpec s;
  s.model = cam.model_name();
  s.width = cam.width();
  s.height = cam.height();
  s.max_fov_deg = cam.fov_deg();
  if (const auto* o = dynamic_cast<const OCamCamera*>(&cam)) {
    s.arrays["poly"] = o->params().poly;
    s.arrays["inv_poly"] = o->params().inv_poly;
    s.scalars = {{"c", o->params().c}, {"d", o->params().d}, {"e", o->params().e},
                 {"cx", o->params().cx}, {"cy", o->params().cy}};
    return s;
  }
  for (const auto& [k, v] : cam.parameters()) s.scalars[k] = v;
  return s;
}

}  // namespace valet::camera
