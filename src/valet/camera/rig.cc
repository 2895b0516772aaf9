#include "valet/camera/rig.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "valet/camera/factory.h"
#include "valet/common/error.h"

namespace valet::camera {
namespace {

constexpr int kRigVersion = 1;
constexpr std::size_t kMaxRigBytes = 1 << 20;

// Reads one YAML node as a number with a message naming the field path.
double number(const YAML::Node& n, const std::string& path) {
  if (!n) throw InputError(path + ": missing");
  if (!n.IsScalar()) throw InputError(path + ": expected a number");
  double v;
  try {
    v = n.as<double>();
  } catch (const YAML::Exception&) {
    throw InputError(path + ": expected a number, got '" + n.Scalar() + "'");
  }
  if (!std::isfinite(v)) throw InputError(path + ": not a finite number");
  return v;
}

int integer(const YAML::Node& n, const std::string& path) {
  const double v = number(n, path);
  if (v != std::floor(v) || std::abs(v) > 1e9) throw InputError(path + ": expected an integer");
  return static_cast<int>(v);
}

std::string text(const YAML::Node& n, const std::string& path) {
  if (!n) throw InputError(path + ": missing");
  if (!n.IsScalar()) throw InputError(path + ": expected a string");
  return n.Scalar();
}

std::vector<double> numbers(const YAML::Node& n, const std::string& path, std::size_t min_size,
                            std::size_t max_size) {
  if (!n) throw InputError(path + ": missing");
  if (!n.IsSequence()) throw InputError(path + ": expected a list of numbers");
  if (n.size() < min_size || n.size() > max_size) {
    throw InputError(path + ": expected " +
                     (min_size == max_size ? std::to_string(min_size)
                                           : std::to_string(min_size) + ".." + std::to_string(max_size)) +
                     " numbers, got " + std::to_string(n.size()));
  }
  std::vector<double> out;
  for (std::size_t i = 0; i < n.size(); ++i) out.push_back(number(n[i], path + "[" + std::to_string(i) + "]"));
  return out;
}

double positive(const YAML::Node& n, const std::string& path) {
  const double v = number(n, path);
  if (!(v > 0)) throw InputError(path + ": must be positive");
  return v;
}

double non_negative(const YAML::Node& n, const std::string& path) {
  const double v = number(n, path);
  if (v < 0) throw InputError(path + ": must not be negative");
  return v;
}

// Orientation written as yaw, pitch, roll (degrees) of the camera relative to a camera looking
// along the vehicle's +x axis with its image upright: R = Rz(yaw) Ry(pitch) Rx(roll) R0, where R0
// maps camera axes to vehicle axes (z→x, x→−y, y→−z). Positive pitch tilts the view down.
Eigen::Matrix3d rotation_from_ypr_deg(double yaw, double pitch, double roll) {
  const double d = M_PI / 180.0;
  Eigen::Matrix3d r0;
  r0 << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  return (Eigen::AngleAxisd(yaw * d, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(pitch * d, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(roll * d, Eigen::Vector3d::UnitX()))
             .toRotationMatrix() *
         r0;
}

VehicleGeometry parse_vehicle(const YAML::Node& v) {
  if (!v) throw InputError("vehicle: missing");
  if (!v.IsMap()) throw InputError("vehicle: expected a mapping");
  VehicleGeometry g;
  g.length = positive(v["length"], "vehicle.length");
  g.width = positive(v["width"], "vehicle.width");
  g.wheelbase = positive(v["wheelbase"], "vehicle.wheelbase");
  g.track = positive(v["track"], "vehicle.track");
  g.front_overhang = non_negative(v["front_overhang"], "vehicle.front_overhang");
  g.rear_overhang = non_negative(v["rear_overhang"], "vehicle.rear_overhang");
  const double steer = number(v["max_steer_deg"], "vehicle.max_steer_deg");
  if (!(steer > 0 && steer < 80)) throw InputError("vehicle.max_steer_deg: must be in (0, 80)");
  g.max_steer = steer * M_PI / 180.0;
  if (std::abs(g.front_overhang + g.wheelbase + g.rear_overhang - g.length) > 0.02 * g.length + 0.01) {
    throw InputError("vehicle.length: does not equal front_overhang + wheelbase + rear_overhang");
  }
  if (g.track > g.width) throw InputError("vehicle.track: wider than vehicle.width");
  return g;
}

RigCamera parse_camera(const YAML::Node& c, const std::string& path) {
  if (!c.IsMap()) throw InputError(path + ": expected a mapping");
  RigCamera cam;
  cam.name = text(c["name"], path + ".name");
  const std::string p = "cameras." + cam.name;
  ModelSpec spec;
  spec.model = text(c["model"], p + ".model");
  spec.width = integer(c["width"], p + ".width");
  spec.height = integer(c["height"], p + ".height");
  if (c["max_fov_deg"]) spec.max_fov_deg = number(c["max_fov_deg"], p + ".max_fov_deg");
  const YAML::Node in = c["intrinsics"];
  if (!in) throw InputError(p + ".intrinsics: missing");
  if (!in.IsMap()) throw InputError(p + ".intrinsics: expected a mapping");
  for (const auto& kv : in) {
    const std::string key = kv.first.as<std::string>();
    if (kv.second.IsSequence()) {
      spec.arrays[key] = numbers(kv.second, p + ".intrinsics." + key, 1, 64);
    } else {
      spec.scalars[key] = number(kv.second, p + ".intrinsics." + key);
    }
  }
  try {
    cam.model = make_camera(spec);
  } catch (const InputError& e) {
    throw InputError(p + "." + e.what());
  }

  const YAML::Node ex = c["extrinsics"];
  if (!ex) throw InputError(p + ".extrinsics: missing");
  if (!ex.IsMap()) throw InputError(p + ".extrinsics: expected a mapping");
  const auto t = numbers(ex["translation"], p + ".extrinsics.translation", 3, 3);
  Eigen::Matrix3d R;
  if (ex["rotation_wxyz"]) {
    const auto q = numbers(ex["rotation_wxyz"], p + ".extrinsics.rotation_wxyz", 4, 4);
    Eigen::Quaterniond quat(q[0], q[1], q[2], q[3]);
    const double n = quat.norm();
    if (std::abs(n - 1.0) > 1e-3) {
      throw InputError(p + ".extrinsics.rotation_wxyz: not a unit quaternion (norm " +
                       std::to_string(n) + ")");
    }
    R = quat.normalized().toRotationMatrix();
  } else if (ex["rotation_ypr_deg"]) {
    const auto a = numbers(ex["rotation_ypr_deg"], p + ".extrinsics.rotation_ypr_deg", 3, 3);
    R = rotation_from_ypr_deg(a[0], a[1], a[2]);
  } else {
    throw InputError(p + ".extrinsics: needs rotation_wxyz or rotation_ypr_deg");
  }
  cam.T_vehicle_camera = geometry::SE3(R, Eigen::Vector3d(t[0], t[1], t[2]));

  if (c["ground_homography"]) {
    const auto h = numbers(c["ground_homography"], p + ".ground_homography", 9, 9);
    Eigen::Matrix3d H;
    H << h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8];
    if (std::abs(H.determinant()) < 1e-12) throw InputError(p + ".ground_homography: singular");
    cam.ground_homography = H;
    if (c["ground_homography_note"]) {
      cam.ground_homography_note = text(c["ground_homography_note"], p + ".ground_homography_note");
    }
  }
  return cam;
}

Rig parse_root(const YAML::Node& root) {
  if (root.IsNull()) throw InputError("empty file (expected a valet-rig mapping)");
  if (!root.IsMap()) throw InputError("expected a YAML mapping at the top level");
  if (text(root["format"], "format") != "valet-rig") throw InputError("format: expected 'valet-rig'");
  const int version = integer(root["version"], "version");
  if (version != kRigVersion) {
    throw InputError("version: " + std::to_string(version) + " is not supported (this build reads " +
                     std::to_string(kRigVersion) + ")");
  }
  Rig rig;
  rig.name = text(root["name"], "name");
  if (root["description"]) rig.description = text(root["description"], "description");
  rig.vehicle = parse_vehicle(root["vehicle"]);
  const YAML::Node cams = root["cameras"];
  if (!cams) throw InputError("cameras: missing");
  if (!cams.IsSequence()) throw InputError("cameras: expected a list");
  std::set<std::string> seen;
  for (std::size_t i = 0; i < cams.size(); ++i) {
    RigCamera cam = parse_camera(cams[i], "cameras[" + std::to_string(i) + "]");
    if (!seen.insert(cam.name).second) throw InputError("cameras." + cam.name + ": defined twice");
    rig.cameras.push_back(std::move(cam));
  }
  for (const auto& name : required_cameras()) {
    if (!seen.count(name)) throw InputError("cameras." + name + ": missing (a rig needs front, rear, left, right)");
  }
  return rig;
}

}  // namespace

double VehicleGeometry::min_turning_radius() const { return wheelbase / std::tan(max_steer); }

double VehicleGeometry::footprint_center_x() const {
  return 0.5 * (wheelbase + front_overhang - rear_overhang);
}

double VehicleGeometry::outer_turning_radius() const {
  const double r = min_turning_radius() + 0.5 * width;
  const double ahead = wheelbase + front_overhang;
  return std::hypot(r, ahead);
}

std::vector<Eigen::Vector2d> VehicleGeometry::footprint() const {
  const double front = wheelbase + front_overhang, rear = -rear_overhang, half = 0.5 * width;
  return {{front, half}, {rear, half}, {rear, -half}, {front, -half}};
}

const RigCamera* Rig::find(const std::string& n) const {
  for (const auto& c : cameras) {
    if (c.name == n) return &c;
  }
  return nullptr;
}

const RigCamera& Rig::camera(const std::string& n) const {
  const RigCamera* c = find(n);
  if (!c) throw InputError("rig '" + name + "': no camera named '" + n + "'");
  return *c;
}

Rig parse_rig(const std::string& yaml_text, const std::string& source) {
  try {
    return parse_root(YAML::Load(yaml_text));
  } catch (const InputError& e) {
    throw InputError(source + ": " + e.what());
  } catch (const YAML::Exception& e) {
    throw InputError(source + ": not valid YAML (line " + std::to_string(e.mark.line + 1) + ": " +
                     e.msg + ")");
  }
}

Rig load_rig(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw InputError(path.string() + ": no such file");
  const auto size = std::filesystem::file_size(path, ec);
  if (ec || size > kMaxRigBytes) throw InputError(path.string() + ": unreadable or larger than 1 MiB");
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  if (!in && !in.eof()) throw InputError(path.string() + ": cannot be read");
  return parse_rig(ss.str(), path.string());
}

std::string rig_to_yaml(const Rig& rig) {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap;
  out << YAML::Key << "format" << YAML::Value << "valet-rig";
  out << YAML::Key << "version" << YAML::Value << kRigVersion;
  out << YAML::Key << "name" << YAML::Value << rig.name;
  if (!rig.description.empty()) out << YAML::Key << "description" << YAML::Value << rig.description;
  const auto& v = rig.vehicle;
  out << YAML::Key << "vehicle" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "length" << YAML::Value << v.length;
  out << YAML::Key << "width" << YAML::Value << v.width;
  out << YAML::Key << "wheelbase" << YAML::Value << v.wheelbase;
  out << YAML::Key << "track" << YAML::Value << v.track;
  out << YAML::Key << "front_overhang" << YAML::Value << v.front_overhang;
  out << YAML::Key << "rear_overhang" << YAML::Value << v.rear_overhang;
  out << YAML::Key << "max_steer_deg" << YAML::Value << v.max_steer * 180.0 / M_PI;
  out << YAML::EndMap;
  out << YAML::Key << "cameras" << YAML::Value << YAML::BeginSeq;
  for (const auto& c : rig.cameras) {
    const ModelSpec s = spec_of(*c.model);
    out << YAML::BeginMap;
    out << YAML::Key << "name" << YAML::Value << c.name;
    out << YAML::Key << "model" << YAML::Value << s.model;
    out << YAML::Key << "width" << YAML::Value << s.width;
    out << YAML::Key << "height" << YAML::Value << s.height;
    out << YAML::Key << "max_fov_deg" << YAML::Value << s.max_fov_deg;
    out << YAML::Key << "intrinsics" << YAML::Value << YAML::BeginMap;
    for (const auto& [k, val] : c.model->parameters()) out << YAML::Key << k << YAML::Value << val;
    for (const auto& [k, arr] : s.arrays) {
      out << YAML::Key << k << YAML::Value << YAML::Flow << YAML::BeginSeq;
      for (double a : arr) out << a;
      out << YAML::EndSeq;
    }
    out << YAML::EndMap;
    const auto& q = c.T_vehicle_camera.quaternion();
    const auto& t = c.T_vehicle_camera.translation();
    out << YAML::Key << "extrinsics" << YAML::Value << YAML::BeginMap;
    out << YAML::Key << "translation" << YAML::Value << YAML::Flow << YAML::BeginSeq << t.x() << t.y()
        << t.z() << YAML::EndSeq;
    out << YAML::Key << "rotation_wxyz" << YAML::Value << YAML::Flow << YAML::BeginSeq << q.w()
        << q.x() << q.y() << q.z() << YAML::EndSeq;
    out << YAML::EndMap;
    if (c.ground_homography) {
      out << YAML::Key << "ground_homography" << YAML::Value << YAML::Flow << YAML::BeginSeq;
      for (int r = 0; r < 3; ++r)
        for (int k = 0; k < 3; ++k) out << (*c.ground_homography)(r, k);
      out << YAML::EndSeq;
      if (!c.ground_homography_note.empty()) {
        out << YAML::Key << "ground_homography_note" << YAML::Value << c.ground_homography_note;
      }
    }
    out << YAML::EndMap;
  }
  out << YAML::EndSeq;
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

void save_rig(const Rig& rig, const std::filesystem::path& path) {
  std::ofstream f(path);
  if (!f) throw InputError(path.string() + ": cannot be written");
  f << rig_to_yaml(rig);
  if (!f) throw InputError(path.string() + ": write failed");
}

double worst_round_trip_error(const CameraModel& cam, int step) {
  double worst = 0.0;
  for (int v = 0; v < cam.height(); v += step) {
    for (int u = 0; u < cam.width(); u += step) {
      const Eigen::Vector2d px(u, v);
      Eigen::Vector3d b;
      if (!cam.unproject(px, &b)) continue;
      Eigen::Vector2d back;
      if (!cam.project(b, &back)) {
        worst = std::max(worst, 1e9);  // a valid pixel whose bearing does not project back
        continue;
      }
      worst = std::max(worst, (back - px).norm());
    }
  }
  return worst;
}

}  // namespace valet::camera
