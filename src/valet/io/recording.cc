#include "valet/io/recording.h"

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>

#include "valet/common/error.h"

namespace valet::io {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

json vec2(const Eigen::Vector2d& v) { return json::array({v.x(), v.y()}); }

Eigen::Vector2d read_vec2(const json& j, const std::string& where) {
  if (!j.is_array() || j.size() != 2 || !j[0].is_number() || !j[1].is_number()) {
    throw InputError(where + ": expected [x, y]");
  }
  return {j[0].get<double>(), j[1].get<double>()};
}

json line_json(const GtLine& l) {
  return {{"start", vec2(l.start)}, {"end", vec2(l.end)}, {"width", l.width}};
}

GtLine read_line(const json& j, const std::string& where) {
  if (!j.is_object()) throw InputError(where + ": expected an object");
  GtLine l;
  l.start = read_vec2(j.value("start", json()), where + ".start");
  l.end = read_vec2(j.value("end", json()), where + ".end");
  l.width = j.value("width", 0.0);
  return l;
}

std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) {
    while (!cell.empty() && (cell.back() == '\r' || cell.back() == ' ')) cell.pop_back();
    while (!cell.empty() && cell.front() == ' ') cell.erase(cell.begin());
    out.push_back(cell);
  }
  return out;
}

}  // namespace

std::string world_to_json(const GtWorld& w) {
  json j;
  j["format"] = "valet-world";
  j["version"] = 1;
  j["scenario"] = w.scenario;
  j["frame"] = "world: x east, y north, z up, metres; headings rad from +x, counter-clockwise";
  json bays = json::array();
  for (const GtBay& b : w.bays) {
    json c = json::array();
    for (const auto& p : b.corners) c.push_back(vec2(p));
    bays.push_back({{"id", b.id},
                    {"type", b.type},
                    {"occupied", b.occupied},
                    {"base_line", b.base_line},
                    {"corners", c}});
  }
  j["bays"] = bays;
  json arrows = json::array();
  for (const GtArrow& a : w.arrows) {
    arrows.push_back({{"position", vec2(a.position)},
                      {"heading", a.heading},
                      {"direction", a.direction},
                      {"length", a.length}});
  }
  j["arrows"] = arrows;
  j["scale_line"] = w.scale_line ? line_json(*w.scale_line) : json();
  json stops = json::array();
  for (const GtLine& l : w.stop_lines) stops.push_back(line_json(l));
  j["stop_lines"] = stops;
  json route = json::array();
  for (const auto& p : w.route) route.push_back(vec2(p));
  j["route"] = route;
  auto pose = [](const std::optional<Eigen::Vector3d>& p) {
    return p ? json::array({p->x(), p->y(), p->z()}) : json();
  };
  j["start"] = pose(w.start);
  j["dropoff"] = pose(w.dropoff);
  j["summon"] = pose(w.summon);
  return j.dump(1);
}

GtWorld world_from_json(const std::string& text, const std::string& source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(source + ": not valid JSON (" + e.what() + ")");
  }
  if (!j.is_object() || j.value("format", "") != "valet-world") {
    throw InputError(source + ": format: expected \"valet-world\"");
  }
  GtWorld w;
  try {
    w.scenario = j.value("scenario", "");
    int i = 0;
    for (const json& b : j.value("bays", json::array())) {
      const std::string where = fmt::format("{}: bays[{}]", source, i++);
      GtBay bay;
      bay.id = b.value("id", 0);
      bay.type = b.value("type", "");
      bay.occupied = b.value("occupied", false);
      bay.base_line = b.value("base_line", true);
      const json c = b.value("corners", json());
      if (!c.is_array() || c.size() != 4) throw InputError(where + ".corners: expected 4 points");
      for (int k = 0; k < 4; ++k) bay.corners[k] = read_vec2(c[k], where + ".corners");
      w.bays.push_back(bay);
    }
    i = 0;
    for (const json& a : j.value("arrows", json::array())) {
      const std::string where = fmt::format("{}: arrows[{}]", source, i++);
      GtArrow arrow;
      arrow.position = read_vec2(a.value("position", json()), where + ".position");
      arrow.heading = a.value("heading", 0.0);
      arrow.direction = a.value("direction", "");
      arrow.length = a.value("length", 0.0);
      w.arrows.push_back(arrow);
    }
    if (j.contains("scale_line") && !j["scale_line"].is_null()) {
      w.scale_line = read_line(j["scale_line"], source + ": scale_line");
    }
    i = 0;
    for (const json& l : j.value("stop_lines", json::array())) {
      w.stop_lines.push_back(read_line(l, fmt::format("{}: stop_lines[{}]", source, i++)));
    }
    for (const json& p : j.value("route", json::array())) {
      w.route.push_back(read_vec2(p, source + ": route"));
    }
    auto pose = [&](const char* key) -> std::optional<Eigen::Vector3d> {
      if (!j.contains(key) || j[key].is_null()) return std::nullopt;
      const json& p = j[key];
      if (!p.is_array() || p.size() != 3) {
        throw InputError(source + ": " + key + ": expected [x, y, heading]");
      }
      return Eigen::Vector3d(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
    };
    w.start = pose("start");
    w.dropoff = pose("dropoff");
    w.summon = pose("summon");
  } catch (const json::exception& e) {
    throw InputError(source + ": " + e.what());
  }
  return w;
}

void save_tum(const std::vector<StampedPose>& poses, const fs::path& path) {
  std::ofstream out(path);
  if (!out) throw InputError(path.string() + ": cannot write");
  out << "# t x y z qx qy qz qw (T_world_body)\n";
  for (const StampedPose& p : poses) {
    const auto& t = p.pose.translation();
    const auto& q = p.pose.quaternion();
    out << fmt::format("{:.6f} {:.6f} {:.6f} {:.6f} {:.9f} {:.9f} {:.9f} {:.9f}\n", p.t, t.x(),
                       t.y(), t.z(), q.x(), q.y(), q.z(), q.w());
  }
}

std::vector<StampedPose> load_tum(const fs::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string() + ": cannot read");
  std::vector<StampedPose> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ss(line);
    double v[8];
    for (double& x : v) {
      if (!(ss >> x)) {
        throw InputError(
            fmt::format("{}: line {}: expected t x y z qx qy qz qw", path.string(), n));
      }
    }
    const Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (std::abs(q.norm() - 1.0) > 1e-3) {
      throw InputError(fmt::format("{}: line {}: quaternion is not unit", path.string(), n));
    }
    out.push_back({v[0], geometry::SE3(q, Eigen::Vector3d(v[1], v[2], v[3]))});
  }
  return out;
}

RecordingWriter::RecordingWriter(const fs::path& dir, const camera::Rig& rig)
    : dir_(dir), rig_(rig) {
  std::error_code ec;
  if (fs::exists(dir_) && !fs::is_empty(dir_)) {
    throw InputError(dir_.string() + ": output folder exists and is not empty");
  }
  fs::create_directories(dir_, ec);
  if (ec) throw InputError(dir_.string() + ": cannot create (" + ec.message() + ")");
  for (const auto& c : rig_.cameras) {
    names_.push_back(c.name);
    fs::create_directories(dir_ / "images" / c.name, ec);
    if (ec) throw InputError(dir_.string() + ": cannot create images folder");
  }
  camera::save_rig(rig_, dir_ / "rig.yaml");
}

RecordingWriter::~RecordingWriter() {
  try {
    close();
  } catch (...) {
    // A destructor must not throw; close() explicitly to see errors.
  }
}

void RecordingWriter::add_frame(double timestamp, const std::vector<cv::Mat>& images,
                                const std::optional<geometry::SE3>& T_world_vehicle) {
  if (images.size() != names_.size()) {
    throw InputError(fmt::format("recording: frame {}: {} images for {} cameras", frames_.size(),
                                 images.size(), names_.size()));
  }
  FrameEntry e;
  e.index = static_cast<int>(frames_.size());
  e.timestamp = timestamp;
  const std::vector<int> params{cv::IMWRITE_PNG_COMPRESSION, 1};
  for (size_t c = 0; c < names_.size(); ++c) {
    const std::string rel = fmt::format("images/{}/{:06d}.png", names_[c], e.index);
    if (!cv::imwrite((dir_ / rel).string(), images[c], params)) {
      throw InputError((dir_ / rel).string() + ": cannot write image");
    }
    e.images.push_back(rel);
  }
  frames_.push_back(e);
  if (T_world_vehicle) trajectory_.push_back({timestamp, *T_world_vehicle});
}

void RecordingWriter::set_world(const GtWorld& world) { world_ = world; }

void RecordingWriter::close() {
  if (closed_) return;
  closed_ = true;
  std::ofstream csv(dir_ / "frames.csv");
  csv << "frame,timestamp";
  for (const auto& n : names_) csv << "," << n;
  csv << "\n";
  for (const FrameEntry& e : frames_) {
    csv << e.index << "," << fmt::format("{:.6f}", e.timestamp);
    for (const auto& p : e.images) csv << "," << p;
    csv << "\n";
  }
  if (!csv) throw InputError((dir_ / "frames.csv").string() + ": cannot write");
  if (trajectory_.empty() && !world_) return;
  fs::create_directories(dir_ / "groundtruth");
  if (!trajectory_.empty()) {
    save_tum(trajectory_, dir_ / "groundtruth" / "trajectory.tum");
    std::ofstream cp(dir_ / "groundtruth" / "camera_poses.csv");
    cp << "frame,timestamp,camera,x,y,z,qx,qy,qz,qw\n";
    for (size_t i = 0; i < trajectory_.size(); ++i) {
      for (const auto& c : rig_.cameras) {
        const geometry::SE3 T = trajectory_[i].pose * c.T_vehicle_camera;
        const auto& t = T.translation();
        const auto& q = T.quaternion();
        cp << fmt::format("{},{:.6f},{},{:.6f},{:.6f},{:.6f},{:.9f},{:.9f},{:.9f},{:.9f}\n", i,
                          trajectory_[i].t, c.name, t.x(), t.y(), t.z(), q.x(), q.y(), q.z(),
                          q.w());
      }
    }
  }
  if (world_) {
    std::ofstream wj(dir_ / "groundtruth" / "world.json");
    wj << world_to_json(*world_) << "\n";
  }
}

RecordingReader::RecordingReader(const fs::path& dir) : dir_(dir) {
  if (!fs::is_directory(dir_)) throw InputError(dir_.string() + ": not a recording folder");
  rig_ = camera::load_rig(dir_ / "rig.yaml");
  const fs::path csv_path = dir_ / "frames.csv";
  std::ifstream csv(csv_path);
  if (!csv) throw InputError(csv_path.string() + ": cannot read");
  std::string line;
  if (!std::getline(csv, line)) throw InputError(csv_path.string() + ": empty");
  const auto header = split_csv(line);
  if (header.size() < 3 || header[0] != "frame" || header[1] != "timestamp") {
    throw InputError(csv_path.string() + ": line 1: expected frame,timestamp,<camera>...");
  }
  names_.assign(header.begin() + 2, header.end());
  for (const auto& n : names_) {
    if (!rig_.find(n)) {
      throw InputError(csv_path.string() + ": line 1: camera '" + n + "' is not in rig.yaml");
    }
  }
  int n = 1;
  while (std::getline(csv, line)) {
    ++n;
    if (line.empty() || line == "\r") continue;
    const auto cells = split_csv(line);
    if (cells.size() != header.size()) {
      throw InputError(fmt::format("{}: line {}: {} fields, expected {}", csv_path.string(), n,
                                   cells.size(), header.size()));
    }
    FrameEntry e;
    size_t used_i = 0, used_t = 0;
    try {
      e.index = std::stoi(cells[0], &used_i);
      e.timestamp = std::stod(cells[1], &used_t);
    } catch (const std::exception&) {
      used_i = used_t = 0;
    }
    if (used_i == 0 || used_i != cells[0].size() || e.index < 0) {
      throw InputError(
          fmt::format("{}: line {}: bad frame index '{}'", csv_path.string(), n, cells[0]));
    }
    if (used_t == 0 || used_t != cells[1].size() || !std::isfinite(e.timestamp)) {
      throw InputError(
          fmt::format("{}: line {}: bad timestamp '{}'", csv_path.string(), n, cells[1]));
    }
    if (!frames_.empty() && e.timestamp < frames_.back().timestamp) {
      throw InputError(fmt::format("{}: line {}: timestamp {} goes back in time (previous {})",
                                   csv_path.string(), n, cells[1], frames_.back().timestamp));
    }
    e.images.assign(cells.begin() + 2, cells.end());
    for (const auto& img : e.images) {
      // Relative and inside the folder, so a recording can be moved and never reads elsewhere.
      const fs::path ip(img);
      bool escapes = ip.is_absolute() || img.empty();
      for (const auto& part : ip) escapes = escapes || part == "..";
      if (escapes) {
        throw InputError(fmt::format("{}: line {}: image path '{}' must be relative to the folder",
                                     csv_path.string(), n, img));
      }
    }
    frames_.push_back(e);
  }
  const fs::path gt = dir_ / "groundtruth";
  if (fs::exists(gt / "trajectory.tum")) {
    trajectory_ = load_tum(gt / "trajectory.tum");
    if (trajectory_.size() != frames_.size()) {
      throw InputError(fmt::format("{}: {} poses for {} frames", (gt / "trajectory.tum").string(),
                                   trajectory_.size(), frames_.size()));
    }
  }
  if (fs::exists(gt / "world.json")) {
    std::ifstream wj(gt / "world.json");
    std::stringstream ss;
    ss << wj.rdbuf();
    world_ = world_from_json(ss.str(), (gt / "world.json").string());
  }
}

FrameSet RecordingReader::frame(int i) const {
  if (i < 0 || i >= frame_count()) {
    throw InputError(
        fmt::format("{}: frame {} out of range (0..{})", dir_.string(), i, frame_count() - 1));
  }
  const FrameEntry& e = frames_[i];
  FrameSet fset;
  fset.index = e.index;
  fset.timestamp = e.timestamp;
  for (size_t c = 0; c < names_.size(); ++c) {
    const fs::path p = dir_ / e.images[c];
    cv::Mat img = cv::imread(p.string(), cv::IMREAD_COLOR);
    if (img.empty()) throw InputError(p.string() + ": missing or unreadable image");
    fset.images[names_[c]] = img;
  }
  return fset;
}

std::map<std::string, geometry::SE3> RecordingReader::camera_poses(int i) const {
  std::map<std::string, geometry::SE3> out;
  if (!has_ground_truth()) return out;
  const geometry::SE3& T_wv = trajectory_.at(i).pose;
  for (const auto& c : rig_.cameras) out[c.name] = T_wv * c.T_vehicle_camera;
  return out;
}

}  // namespace valet::io
