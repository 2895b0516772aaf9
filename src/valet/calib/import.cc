// OCamCalib and WoodScape readers, the rigs built from them, and shared import helpers.
#include "valet/calib/import.h"

#include <fmt/core.h>
#include <spdlog/spdlog.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "valet/calib/internal.h"
#include "valet/common/error.h"

namespace valet::calib {
namespace {

constexpr std::uintmax_t kMaxFileBytes = 1 << 20;

std::string read_text(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw InputError(path.string() + ": no such file");
  const auto size = std::filesystem::file_size(path, ec);
  if (ec || size > kMaxFileBytes) {
    throw InputError(path.string() + ": unreadable or larger than 1 MiB");
  }
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  if (!in && !in.eof()) throw InputError(path.string() + ": cannot be read");
  return ss.str();
}

// Parses one whitespace-separated number, naming the field on failure.
double parse_number(const std::string& token, const std::string& where) {
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(token, &used);
  } catch (const std::exception&) {
    throw InputError(where + ": '" + token + "' is not a number");
  }
  if (used != token.size()) throw InputError(where + ": '" + token + "' is not a number");
  if (!std::isfinite(v)) throw InputError(where + ": not a finite number");
  return v;
}

// Camera looking along yaw (about +z from +x) and pitched down by `down` (radians).
Eigen::Matrix3d looking(double yaw, double down) {
  const Eigen::Vector3d z(std::cos(down) * std::cos(yaw), std::cos(down) * std::sin(yaw),
                          -std::sin(down));
  const Eigen::Vector3d x(std::sin(yaw), -std::cos(yaw), 0);
  Eigen::Matrix3d R;
  R << x, z.cross(x), z;
  return R;
}

// Placeholder mounting of a generic car's surround cameras, for formats without extrinsics.
geometry::SE3 nominal_pose(const std::string& name, const camera::VehicleGeometry& v) {
  const double front = v.wheelbase + v.front_overhang, half = 0.5 * v.width;
  if (name == "front") return {looking(0, 0.5), Eigen::Vector3d(front, 0, 0.6)};
  if (name == "rear") return {looking(M_PI, 0.6), Eigen::Vector3d(-v.rear_overhang, 0, 0.9)};
  if (name == "left") return {looking(M_PI / 2, 1.0), Eigen::Vector3d(0.7 * front, half, 1.0)};
  if (name == "right") return {looking(-M_PI / 2, 1.0), Eigen::Vector3d(0.7 * front, -half, 1.0)};
  return {looking(0, 0.5), Eigen::Vector3d(front, 0, 1.0)};
}

// The files in rig order: front, rear, left, right, then any others by name.
std::vector<std::pair<std::string, std::filesystem::path>> ordered_files(
    const std::map<std::string, std::filesystem::path>& files) {
  std::vector<std::pair<std::string, std::filesystem::path>> out;
  for (const auto& name : camera::required_cameras()) {
    auto it = files.find(name);
    if (it == files.end())
      throw InputError("--" + name + ": missing (a rig needs all four cameras)");
    out.emplace_back(*it);
  }
  for (const auto& [name, path] : files) {
    if (std::find(out.begin(), out.end(), std::make_pair(name, path)) == out.end()) {
      out.emplace_back(name, path);
    }
  }
  return out;
}

// ---- JSON field access with messages naming the field -------------------------------------

const nlohmann::json& field(const nlohmann::json& obj, const std::string& key,
                            const std::string& path) {
  if (!obj.is_object()) throw InputError(path + ": expected an object");
  auto it = obj.find(key);
  if (it == obj.end()) throw InputError((path.empty() ? "" : path + ".") + key + ": missing");
  return *it;
}

double json_number(const nlohmann::json& obj, const std::string& key, const std::string& path) {
  const auto& v = field(obj, key, path);
  const std::string name = (path.empty() ? "" : path + ".") + key;
  if (!v.is_number()) throw InputError(name + ": expected a number");
  const double d = v.get<double>();
  if (!std::isfinite(d)) throw InputError(name + ": not a finite number");
  return d;
}

std::vector<double> json_numbers(const nlohmann::json& obj, const std::string& key,
                                 const std::string& path, std::size_t n) {
  const auto& v = field(obj, key, path);
  const std::string name = path + "." + key;
  if (!v.is_array() || v.size() != n) {
    throw InputError(name + ": expected a list of " + std::to_string(n) + " numbers");
  }
  std::vector<double> out;
  for (std::size_t i = 0; i < n; ++i) {
    if (!v[i].is_number())
      throw InputError(name + "[" + std::to_string(i) + "]: expected a number");
    out.push_back(v[i].get<double>());
    if (!std::isfinite(out.back())) throw InputError(name + ": not a finite number");
  }
  return out;
}

}  // namespace

// ---- shared helpers ---------------------------------------------------------------------

std::string format_px(double v) { return fmt::format("{:.2f}", v); }

double kb_max_fov_deg(const camera::KannalaBrandtParams& p, int width, int height, double cap_deg) {
  // Distorted normalized radius of the image corner farthest from the centre.
  double rd_corner = 0;
  for (double u : {-0.5, width - 0.5}) {
    for (double v : {-0.5, height - 0.5}) {
      rd_corner = std::max(rd_corner, std::hypot((u - p.cx) / p.fx, (v - p.cy) / p.fy));
    }
  }
  const double cap = 0.5 * cap_deg * M_PI / 180.0;
  const auto theta_d = [&](double t) {
    const double t2 = t * t;
    return t * (1 + t2 * (p.k1 + t2 * (p.k2 + t2 * (p.k3 + t2 * p.k4))));
  };
  constexpr double kStep = 1e-3;
  double t = kStep;
  for (; t < cap; t += kStep) {
    if (theta_d(t) <= theta_d(t - kStep) || theta_d(t) >= rd_corner) break;
  }
  return 2.0 * std::min(t, cap) * 180.0 / M_PI;
}

std::vector<double> fit_kb_radial(const std::vector<double>& theta, const std::vector<double>& rho,
                                  bool minimax) {
  // Linear in (f, f k1, ..., f k4). Columns scaled by the largest angle for conditioning.
  double tmax = 0;
  for (double t : theta) tmax = std::max(tmax, t);
  if (tmax <= 0) tmax = 1;
  const Eigen::Index n = static_cast<Eigen::Index>(theta.size());
  Eigen::MatrixXd A(n, 5);
  Eigen::VectorXd b(n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double s = theta[i] / tmax;
    for (int j = 0; j < 5; ++j) A(i, j) = std::pow(s, 2 * j + 1);
    b(i) = rho[i];
  }
  Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
  if (minimax) {
    // Lawson: weights grow where the error is large; converges towards the minimax fit.
    Eigen::VectorXd w = Eigen::VectorXd::Constant(n, 1.0 / n);
    Eigen::VectorXd best = x;
    double best_err = (A * x - b).cwiseAbs().maxCoeff();
    for (int it = 0; it < 100; ++it) {
      const Eigen::VectorXd sw = w.cwiseSqrt();
      x = (sw.asDiagonal() * A).colPivHouseholderQr().solve(sw.asDiagonal() * b);
      const Eigen::VectorXd e = (A * x - b).cwiseAbs();
      if (e.maxCoeff() < best_err) {
        best_err = e.maxCoeff();
        best = x;
      }
      w = w.cwiseProduct(e);
      const double sum = w.sum();
      if (!(sum > 0)) break;
      w /= sum;
    }
    x = best;
  }
  std::vector<double> out(5);
  const double f = x(0) / tmax;
  out[0] = f;
  for (int j = 1; j < 5; ++j) out[j] = x(j) / std::pow(tmax, 2 * j + 1) / f;
  return out;
}

camera::VehicleGeometry assumed_vehicle() {
  camera::VehicleGeometry v;
  v.length = 4.7;
  v.width = 1.85;
  v.wheelbase = 2.8;
  v.front_overhang = 0.95;
  v.rear_overhang = 0.95;
  v.track = 1.6;
  v.max_steer = 33.0 * M_PI / 180.0;
  return v;
}

// ---- (b) OCamCalib ------------------------------------------------------------------------

OCamCalibFile parse_ocamcalib(const std::string& text, const std::string& source) {
  // Five data lines in order; '#' starts a comment line, blank lines are skipped.
  static const char* const kLines[] = {"poly", "inv_poly", "centre", "affine", "size"};
  std::vector<std::vector<std::string>> lines;
  bool zero_based = false;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos) continue;
    if (line[first] == '#') {
      if (line.find("starting from 0") != std::string::npos ||
          line.find("C convention") != std::string::npos) {
        zero_based = true;
      }
      continue;
    }
    std::istringstream tok(line);
    std::vector<std::string> words;
    for (std::string w; tok >> w;) words.push_back(w);
    lines.push_back(words);
  }
  if (lines.size() < 5) {
    throw InputError(source + ": " + kLines[lines.size()] +
                     ": missing (expected 5 data lines: "
                     "poly, inverse poly, centre, affine, image size)");
  }
  OCamCalibFile f;
  const auto poly_line = [&](int i, std::vector<double>* out) {
    const std::string where = source + ": " + kLines[i];
    const auto& w = lines[i];
    const double n = parse_number(w[0], where + " length");
    if (n != std::floor(n) || n < 1 || n > 64)
      throw InputError(where + ": bad length '" + w[0] + "'");
    if (w.size() != static_cast<std::size_t>(n) + 1) {
      throw InputError(where + ": length says " + w[0] + " coefficients, line has " +
                       std::to_string(w.size() - 1));
    }
    for (std::size_t k = 1; k < w.size(); ++k) {
      out->push_back(parse_number(w[k], where + "[" + std::to_string(k - 1) + "]"));
    }
  };
  poly_line(0, &f.poly);
  poly_line(1, &f.inv_poly);
  const auto fixed = [&](int i, std::size_t n) {
    if (lines[i].size() != n) {
      throw InputError(source + ": " + kLines[i] + ": expected " + std::to_string(n) +
                       " numbers, got " + std::to_string(lines[i].size()));
    }
    std::vector<double> v;
    for (const auto& w : lines[i]) v.push_back(parse_number(w, source + ": " + kLines[i]));
    return v;
  };
  const auto centre = fixed(2, 2);
  const auto affine = fixed(3, 3);
  const auto size = fixed(4, 2);
  f.xc = centre[0];
  f.yc = centre[1];
  if (!zero_based) {  // MATLAB's 1-based centre in files from older toolbox versions
    f.xc -= 1;
    f.yc -= 1;
  }
  f.c = affine[0];
  f.d = affine[1];
  f.e = affine[2];
  if (size[0] != std::floor(size[0]) || size[1] != std::floor(size[1]) || size[0] < 1 ||
      size[1] < 1 || size[0] > 16384 || size[1] > 16384) {
    throw InputError(source + ": size: expected two positive integers (height width)");
  }
  f.height = static_cast<int>(size[0]);
  f.width = static_cast<int>(size[1]);
  if (f.poly.size() < 2) throw InputError(source + ": poly: needs at least 2 coefficients");
  if (!(f.poly[0] < 0)) {
    throw InputError(source +
                     ": poly[0]: must be negative (OCamCalib's z points away from the scene)");
  }
  if (std::abs(f.c - f.d * f.e) < 1e-9) throw InputError(source + ": affine: singular matrix");
  return f;
}

OCamCalibFile read_ocamcalib(const std::filesystem::path& path) {
  return parse_ocamcalib(read_text(path), path.string());
}

std::string ocamcalib_to_text(const OCamCalibFile& f) {
  std::string s;
  s += "#polynomial coefficients for the DIRECT mapping function (ocam_model.ss in MATLAB). "
       "These are used by cam2world\n\n";
  s += std::to_string(f.poly.size());
  for (double a : f.poly) s += fmt::format(" {:.10e}", a);
  s += "\n\n#polynomial coefficients for the inverse mapping function (ocam_model.invpol in "
       "MATLAB). These are used by world2cam\n\n";
  s += std::to_string(f.inv_poly.size());
  for (double a : f.inv_poly) s += fmt::format(" {:.10f}", a);
  s += "\n\n#center: \"row\" and \"column\", starting from 0 (C convention)\n\n";
  s += fmt::format("{:.10f} {:.10f}\n\n", f.xc, f.yc);
  s += "#affine parameters \"c\", \"d\", \"e\"\n\n";
  s += fmt::format("{:.10f} {:.10f} {:.10f}\n\n", f.c, f.d, f.e);
  s += "#image size: \"height\" and \"width\"\n\n";
  s += fmt::format("{} {}\n\n", f.height, f.width);
  return s;
}

std::unique_ptr<camera::OCamCamera> ocam_camera(const OCamCalibFile& f, double max_fov_deg) {
  // Conventions in models.h: Valet's cx is the file's column centre yc, cy its row centre xc;
  // poly and the affine values carry over; the inverse polynomial is refitted in Valet's angle.
  camera::OCamParams p;
  p.poly = f.poly;
  p.c = f.c;
  p.d = f.d;
  p.e = f.e;
  p.cx = f.yc;
  p.cy = f.xc;
  p = camera::fit_ocam_inverse_poly(p, f.width, f.height, max_fov_deg);
  return std::make_unique<camera::OCamCamera>(f.width, f.height, p, max_fov_deg);
}

OCamCalibFile ocamcalib_of(const camera::OCamCamera& cam) {
  const camera::OCamParams& p = cam.params();
  OCamCalibFile f;
  f.poly = p.poly;
  f.c = p.c;
  f.d = p.d;
  f.e = p.e;
  f.xc = p.cy;
  f.yc = p.cx;
  f.width = cam.width();
  f.height = cam.height();
  // OCamCalib's world2cam polynomial is in its elevation angle θ - π/2: re-expand ours around it
  // by sampling and a least-squares fit of the same degree.
  const int deg = std::max<int>(4, static_cast<int>(p.inv_poly.size()) - 1);
  const int n = 200;
  Eigen::MatrixXd A(n, deg + 1);
  Eigen::VectorXd b(n);
  for (int i = 0; i < n; ++i) {
    const double theta = cam.max_angle() * i / (n - 1);
    double rho = 0, tp = 1;
    for (double a : p.inv_poly) {
      rho += a * tp;
      tp *= theta;
    }
    const double elev = theta - M_PI / 2;
    for (int j = 0; j <= deg; ++j) A(i, j) = std::pow(elev, j);
    b(i) = rho;
  }
  const Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
  f.inv_poly.assign(x.data(), x.data() + x.size());
  return f;
}

namespace {

// The file's world2cam polynomial (in OCamCalib's elevation angle θ - π/2) against our refit.
double file_inverse_error(const OCamCalibFile& f, const camera::OCamCamera& cam) {
  if (f.inv_poly.empty()) return -1;
  const auto& p = cam.params();
  Eigen::Matrix2d A;
  A << p.c, p.d, p.e, 1;
  const double gain = Eigen::JacobiSVD<Eigen::Matrix2d>(A).singularValues()(0);
  double worst = 0;
  constexpr int kSamples = 500;
  for (int i = 0; i < kSamples; ++i) {
    const double theta = cam.max_angle() * i / (kSamples - 1);
    double ours = 0, theirs = 0, tp = 1, ep = 1;
    for (double a : p.inv_poly) ours += a * tp, tp *= theta;
    for (double a : f.inv_poly) theirs += a * ep, ep *= theta - M_PI / 2;
    worst = std::max(worst, std::abs(ours - theirs) * gain);
  }
  return worst;
}

}  // namespace

camera::Rig import_ocam_rig(const std::map<std::string, std::filesystem::path>& files,
                            const camera::Rig* extrinsics, ImportReport* report) {
  const auto ordered = ordered_files(files);
  camera::Rig rig;
  rig.name = "ocam-import";
  rig.vehicle = extrinsics ? extrinsics->vehicle : assumed_vehicle();
  rig.description = extrinsics
                        ? "OCamCalib intrinsics with extrinsics of rig '" + extrinsics->name + "'"
                        : "OCamCalib intrinsics; extrinsics and vehicle are PLACEHOLDERS "
                          "(nominal mounting of a generic car)";
  if (!extrinsics && report) {
    report->notes.push_back("no --extrinsics: camera poses are nominal placeholders");
  }
  for (const auto& [name, path] : ordered) {
    const OCamCalibFile f = read_ocamcalib(path);
    camera::RigCamera cam;
    cam.name = name;
    try {
      cam.model = ocam_camera(f);
    } catch (const InputError& e) {
      throw InputError(path.string() + ": " + e.what());
    }
    if (extrinsics) {
      const camera::RigCamera* other = extrinsics->find(name);
      if (!other)
        throw InputError("--extrinsics: rig '" + extrinsics->name + "' has no camera " + name);
      cam.T_vehicle_camera = other->T_vehicle_camera;
    } else {
      cam.T_vehicle_camera = nominal_pose(name, rig.vehicle);
    }
    if (report) {
      CameraImportReport r;
      r.name = name;
      r.source = path.string();
      r.file_inverse_max_px =
          file_inverse_error(f, dynamic_cast<const camera::OCamCamera&>(*cam.model));
      report->cameras.push_back(r);
    }
    rig.cameras.push_back(std::move(cam));
  }
  return rig;
}

// ---- (c) WoodScape ------------------------------------------------------------------------

WoodScapeCalib parse_woodscape(const std::string& json_text, const std::string& source) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(json_text);
  } catch (const nlohmann::json::parse_error& e) {
    throw InputError(source + ": not valid JSON (byte " + std::to_string(e.byte) + ")");
  }
  WoodScapeCalib w;
  try {
    if (!j.is_object()) throw InputError("expected a JSON object at the top level");
    if (j.contains("name") && j["name"].is_string()) w.name = j["name"].get<std::string>();
    const auto& ex = field(j, "extrinsic", "");
    const auto q = json_numbers(ex, "quaternion", "extrinsic", 4);
    const auto t = json_numbers(ex, "translation", "extrinsic", 3);
    const Eigen::Quaterniond quat(q[3], q[0], q[1], q[2]);  // file order x, y, z, w
    if (std::abs(quat.norm() - 1) > 1e-3) {
      throw InputError("extrinsic.quaternion: not a unit quaternion (norm " +
                       format_px(quat.norm()) + ")");
    }
    w.T_vehicle_camera = geometry::SE3(quat, Eigen::Vector3d(t[0], t[1], t[2]));
    const auto& in = field(j, "intrinsic", "");
    const auto& model = field(in, "model", "intrinsic");
    if (!model.is_string() || model.get<std::string>() != "radial_poly") {
      throw InputError("intrinsic.model: only 'radial_poly' is supported");
    }
    const double wd = json_number(in, "width", "intrinsic");
    const double ht = json_number(in, "height", "intrinsic");
    if (wd != std::floor(wd) || wd < 1 || wd > 16384) {
      throw InputError("intrinsic.width: expected a positive integer");
    }
    if (ht != std::floor(ht) || ht < 1 || ht > 16384) {
      throw InputError("intrinsic.height: expected a positive integer");
    }
    w.width = static_cast<int>(wd);
    w.height = static_cast<int>(ht);
    w.cx_offset = json_number(in, "cx_offset", "intrinsic");
    w.cy_offset = json_number(in, "cy_offset", "intrinsic");
    w.aspect_ratio = json_number(in, "aspect_ratio", "intrinsic");
    if (!(w.aspect_ratio > 0)) throw InputError("intrinsic.aspect_ratio: must be positive");
    for (int i = 0; i < 4; ++i) w.k[i] = json_number(in, "k" + std::to_string(i + 1), "intrinsic");
    if (!(w.k[0] > 0)) throw InputError("intrinsic.k1: must be positive (pixels per radian)");
  } catch (const InputError& e) {
    throw InputError(source + ": " + e.what());
  }
  return w;
}

WoodScapeCalib read_woodscape(const std::filesystem::path& path) {
  return parse_woodscape(read_text(path), path.string());
}

std::unique_ptr<camera::KannalaBrandtCamera> woodscape_to_kb(const WoodScapeCalib& w,
                                                             CameraImportReport* report) {
  const auto rho_ws = [&](double t) {
    return t * (w.k[0] + t * (w.k[1] + t * (w.k[2] + t * w.k[3])));
  };
  const double cx = w.cx_offset + 0.5 * w.width - 0.5;
  const double cy = w.cy_offset + 0.5 * w.height - 0.5;
  // Lens-plane radius (before the aspect scaling of v) of the farthest image corner.
  double rho_corner = 0;
  for (double u : {-0.5, w.width - 0.5}) {
    for (double v : {-0.5, w.height - 0.5}) {
      rho_corner = std::max(rho_corner, std::hypot(u - cx, (v - cy) / w.aspect_ratio));
    }
  }
  // WoodScape's lenses cover about 190°: beyond 100° from the axis the image is outside the lens
  // circle, so the fit stops there even where the image corners reach further.
  constexpr double kStep = 1e-3, kCap = 100.0 * M_PI / 180.0;
  double tmax = kStep;
  for (; tmax < kCap; tmax += kStep) {
    if (rho_ws(tmax) <= rho_ws(tmax - kStep) || rho_ws(tmax) >= rho_corner) break;
  }
  tmax = std::min(tmax, kCap);
  std::vector<double> theta, rho;
  constexpr int kSamples = 400;
  for (int i = 1; i <= kSamples; ++i) {
    theta.push_back(tmax * i / kSamples);
    rho.push_back(rho_ws(theta.back()));
  }
  const std::vector<double> fit = fit_kb_radial(theta, rho, /*minimax=*/true);
  camera::KannalaBrandtParams p{fit[0], fit[0] * w.aspect_ratio, cx, cy, fit[1], fit[2], fit[3],
                                fit[4]};
  const double fov = 2.0 * tmax * 180.0 / M_PI;
  auto cam = std::make_unique<camera::KannalaBrandtCamera>(w.width, w.height, p, fov);
  // Fit error as image displacement (the larger of the two axis scalings).
  double sum2 = 0, worst = 0;
  const double gain = std::max(1.0, w.aspect_ratio);
  for (std::size_t i = 0; i < theta.size(); ++i) {
    const double t = theta[i], t2 = t * t;
    const double rho_kb = p.fx * t * (1 + t2 * (p.k1 + t2 * (p.k2 + t2 * (p.k3 + t2 * p.k4))));
    const double e = std::abs(rho_kb - rho[i]) * gain;
    sum2 += e * e;
    worst = std::max(worst, e);
  }
  if (report) {
    report->fit_rms_px = std::sqrt(sum2 / theta.size());
    report->fit_max_px = worst;
    report->fit_max_angle_deg = tmax * 180.0 / M_PI;
  }
  return cam;
}

camera::Rig import_woodscape_rig(const std::map<std::string, std::filesystem::path>& files,
                                 const camera::Rig* vehicle, ImportReport* report) {
  const auto ordered = ordered_files(files);
  camera::Rig rig;
  rig.name = "woodscape-import";
  rig.vehicle = vehicle ? vehicle->vehicle : assumed_vehicle();
  rig.description = "WoodScape calibration (radial_poly fitted by Kannala-Brandt)";
  if (!vehicle && report) {
    report->notes.push_back("no vehicle geometry in WoodScape files: a generic car is assumed");
  }
  for (const auto& [name, path] : ordered) {
    const WoodScapeCalib w = read_woodscape(path);
    CameraImportReport r;
    r.name = name;
    r.source = path.string();
    camera::RigCamera cam;
    cam.name = name;
    cam.model = woodscape_to_kb(w, &r);
    cam.T_vehicle_camera = w.T_vehicle_camera;
    rig.cameras.push_back(std::move(cam));
    spdlog::debug(
        "woodscape {} ({}): Kannala-Brandt fit rms {:.3f} px, max {:.3f} px up to {:.1f} "
        "deg",
        name, w.name, r.fit_rms_px, r.fit_max_px, r.fit_max_angle_deg);
    if (report) report->cameras.push_back(r);
  }
  return rig;
}

}  // namespace valet::calib
