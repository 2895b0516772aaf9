#include "valet/sim/scenario.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

#include "valet/common/error.h"

namespace valet::sim {
namespace {

constexpr double kDeg = M_PI / 180.0;

// Reads one YAML map, naming "<file>: <field>: <problem>" on errors and rejecting unknown keys.
class Reader {
 public:
  Reader(const YAML::Node& node, std::string source, std::string path)
      : node_(node), source_(std::move(source)), path_(std::move(path)) {
    if (node_ && !node_.IsMap()) fail("", "expected a map");
  }
  ~Reader() = default;

  [[noreturn]] void fail(const std::string& key, const std::string& problem) const {
    std::string field = path_;
    if (!key.empty()) field += (field.empty() ? "" : ".") + key;
    throw InputError(source_ + ": " + (field.empty() ? "" : field + ": ") + problem);
  }
  std::string field(const std::string& key) const {
    return path_.empty() ? key : path_ + "." + key;
  }
  const std::string& source() const { return source_; }

  YAML::Node get(const std::string& key) {
    seen_.insert(key);
    // A missing map or key reads as undefined (false), not as null (true).
    if (!node_ || !node_.IsMap() || !node_[key]) return YAML::Node(YAML::NodeType::Undefined);
    return node_[key];
  }
  bool has(const std::string& key) const { return node_ && node_[key]; }

  double num(const std::string& key, double def, double lo = -1e9, double hi = 1e9) {
    YAML::Node n = get(key);
    if (!n) return def;
    double v;
    try {
      v = n.as<double>();
    } catch (const YAML::Exception&) {
      fail(key, "expected a number");
    }
    if (!std::isfinite(v) || v < lo || v > hi) {
      std::ostringstream ss;
      ss << "value " << v << " outside [" << lo << ", " << hi << "]";
      fail(key, ss.str());
    }
    return v;
  }
  double angle(const std::string& key, double def_rad, double lo = -720, double hi = 720) {
    return num(key, def_rad / kDeg, lo, hi) * kDeg;
  }
  int integer(const std::string& key, int def, int lo, int hi) {
    const double v = num(key, def, lo, hi);
    if (v != std::floor(v)) fail(key, "expected an integer");
    return static_cast<int>(v);
  }
  bool boolean(const std::string& key, bool def) {
    YAML::Node n = get(key);
    if (!n) return def;
    try {
      return n.as<bool>();
    } catch (const YAML::Exception&) {
      fail(key, "expected true or false");
    }
  }
  std::string str(const std::string& key, const std::string& def,
                  const std::vector<std::string>& allowed = {}) {
    YAML::Node n = get(key);
    if (!n) return def;
    if (!n.IsScalar()) fail(key, "expected a string");
    const std::string v = n.as<std::string>();
    if (!allowed.empty()) {
      bool ok = false;
      std::string list;
      for (const auto& a : allowed) {
        ok |= a == v;
        list += (list.empty() ? "" : ", ") + a;
      }
      if (!ok) fail(key, "'" + v + "' is not one of " + list);
    }
    return v;
  }
  std::vector<double> numbers(const YAML::Node& n, const std::string& key, size_t count) {
    if (!n.IsSequence() || (count && n.size() != count)) {
      fail(key, count ? "expected a list of " + std::to_string(count) + " numbers"
                      : "expected a list of numbers");
    }
    std::vector<double> out;
    for (const auto& e : n) {
      try {
        out.push_back(e.as<double>());
      } catch (const YAML::Exception&) {
        fail(key, "expected numbers");
      }
      if (!std::isfinite(out.back())) fail(key, "not a finite number");
    }
    return out;
  }
  Eigen::Vector2d vec2(const std::string& key, const Eigen::Vector2d& def, bool required = false) {
    YAML::Node n = get(key);
    if (!n) {
      if (required) fail(key, "missing");
      return def;
    }
    const auto v = numbers(n, key, 2);
    return {v[0], v[1]};
  }
  Eigen::Vector2d size2(const std::string& key, const Eigen::Vector2d& def) {
    const Eigen::Vector2d v = vec2(key, def);
    if (v.x() <= 0 || v.y() <= 0) fail(key, "sizes must be positive");
    return v;
  }
  Eigen::Vector3d vec3(const std::string& key, const Eigen::Vector3d& def) {
    YAML::Node n = get(key);
    if (!n) return def;
    const auto v = numbers(n, key, 3);
    return {v[0], v[1], v[2]};
  }
  // [x, y, heading_deg] -> (x, y, rad)
  Eigen::Vector3d pose(const std::string& key, const Eigen::Vector3d& def, bool required) {
    if (!has(key)) {
      if (required) fail(key, "missing");
      get(key);
      return def;
    }
    const Eigen::Vector3d v = vec3(key, def);
    return {v.x(), v.y(), v.z() * kDeg};
  }
  Color color(const std::string& key, const Color& def) {
    YAML::Node n = get(key);
    if (!n) return def;
    const auto v = numbers(n, key, 3);
    for (double c : v) {
      if (c < 0 || c > 255) fail(key, "colour components must be 0..255");
    }
    return Color(v[0], v[1], v[2]) / 255.0;
  }
  // Every key must have been read.
  void finish() const {
    if (!node_) return;
    for (const auto& kv : node_) {
      if (!kv.first.IsScalar()) fail("", "keys must be plain names");
      const std::string k = kv.first.as<std::string>();
      if (!seen_.count(k)) fail(k, "unknown key");
    }
  }

 private:
  YAML::Node node_;
  std::string source_, path_;
  std::set<std::string> seen_;
};

template <typename F>
void for_each_item(Reader& parent, const std::string& key, F&& f) {
  YAML::Node n = parent.get(key);
  if (!n) return;
  if (!n.IsSequence()) parent.fail(key, "expected a list");
  for (size_t i = 0; i < n.size(); ++i) {
    Reader r(n[i], parent.source(), parent.field(key) + "[" + std::to_string(i) + "]");
    f(r, static_cast<int>(i));
    r.finish();
  }
}

Paint read_paint(Reader& parent, const std::string& key, const Paint& def) {
  if (!parent.has(key)) {
    parent.get(key);
    return def;
  }
  Reader r(parent.get(key), parent.source(), parent.field(key));
  Paint p;
  p.width = r.num("width", def.width, 0.005, 2.0);
  p.color = r.color("color", def.color);
  p.wear = r.num("wear", def.wear, 0.0, 1.0);
  p.gap = r.num("gap", def.gap, 0.0, 0.9);
  r.finish();
  return p;
}

LineSpec read_line(Reader& r, const Paint& def) {
  LineSpec l;
  l.start = r.vec2("start", Eigen::Vector2d::Zero(), true);
  l.end = r.vec2("end", Eigen::Vector2d::Zero(), true);
  if ((l.end - l.start).norm() < 1e-6) r.fail("end", "line has zero length");
  l.paint = read_paint(r, "paint", def);
  return l;
}

}  // namespace

static Scenario parse_scenario_checked(const std::string& yaml_text, const std::string& source) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw InputError(source + ": line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
  if (!root || !root.IsMap()) throw InputError(source + ": expected a YAML map at the top");
  Reader top(root, source, "");
  Scenario s;
  s.name = top.str("name", "");
  if (s.name.empty()) top.fail("name", "missing");
  s.description = top.str("description", "");
  s.rig = top.str("rig", "");
  s.seed = top.integer("seed", 1, 0, 2000000000);
  s.frame_rate = top.num("frame_rate", 10.0, 0.1, 1000.0);
  {
    YAML::Node n = top.get("extent");
    if (!n) top.fail("extent", "missing");
    const auto v = top.numbers(n, "extent", 4);
    if (v[2] <= v[0] || v[3] <= v[1]) top.fail("extent", "expected [xmin, ymin, xmax, ymax]");
    s.extent = Eigen::Vector4d(v[0], v[1], v[2], v[3]);
  }
  {
    Reader r(top.get("floor"), source, "floor");
    s.floor.material =
        r.str("material", s.floor.material, {"asphalt", "concrete", "epoxy", "pavers"});
    s.floor.color = r.color("color", s.floor.color);
    s.floor.texture = r.num("texture", s.floor.texture, 0.0, 2.0);
    s.floor.stains = r.num("stains", s.floor.stains, 0.0, 1.0);
    s.floor.patches = r.num("patches", s.floor.patches, 0.0, 1.0);
    s.floor.tile = r.num("tile", 0.0, 0.0, 100.0);
    s.floor.texel = r.num("texel", 0.0, 0.0, 0.5);
    r.finish();
  }
  {
    Reader r(top.get("lighting"), source, "lighting");
    LightingSpec& l = s.lighting;
    l.kind = r.str("kind", l.kind, {"sun", "overcast", "indoor"});
    l.sun_azimuth = r.angle("sun_azimuth_deg", l.sun_azimuth);
    l.sun_elevation = r.angle("sun_elevation_deg", l.sun_elevation, 1, 90);
    l.sun = r.num("sun", l.kind == "sun" ? 1.0 : 0.0, 0.0, 5.0);
    l.ambient = r.num("ambient", l.kind == "overcast" ? 0.9 : l.ambient, 0.0, 5.0);
    l.ceiling_height = r.num("ceiling_height", l.ceiling_height, 1.0, 30.0);
    l.light_spacing = r.size2("light_spacing", l.light_spacing);
    l.light_size = r.size2("light_size", l.light_size);
    l.light = r.num("light", l.light, 0.0, 5.0);
    l.glare = r.num("glare", l.glare, 0.0, 5.0);
    l.glare_width = r.angle("glare_width_deg", l.glare_width, 0.1, 45);
    r.finish();
  }
  {
    Reader r(top.get("effects"), source, "effects");
    EffectsSpec& e = s.effects;
    e.noise = r.num("noise", e.noise, 0.0, 50.0);
    e.exposure_jitter = r.num("exposure_jitter", e.exposure_jitter, 0.0, 1.0);
    e.white_balance_jitter = r.num("white_balance_jitter", e.white_balance_jitter, 0.0, 1.0);
    e.vignetting = r.num("vignetting", e.vignetting, 0.0, 1.0);
    e.motion_blur = r.integer("motion_blur", e.motion_blur, 0, 16);
    e.exposure_time = r.num("exposure_time", e.exposure_time, 0.0, 1.0);
    r.finish();
  }
  s.default_paint = read_paint(top, "paint", s.default_paint);
  {
    const Eigen::Vector3d cs = top.vec3("car_size", s.car_size);
    if (cs.minCoeff() <= 0) top.fail("car_size", "sizes must be positive");
    s.car_size = cs;
  }
  for_each_item(top, "bay_rows", [&](Reader& r, int) {
    BayRow b;
    b.type = r.str("type", b.type, {"perpendicular", "parallel", "angled"});
    b.origin = r.vec2("origin", Eigen::Vector2d::Zero(), true);
    b.direction = r.angle("direction_deg", 0.0);
    b.side = r.str("side", b.side, {"left", "right"});
    b.count = r.integer("count", 1, 1, 1000);
    b.bay_width = r.num("bay_width", b.type == "parallel" ? 6.0 : 2.5, 0.1, 50.0);
    b.depth = r.num("depth", b.type == "parallel" ? 2.2 : 5.0, 0.1, 50.0);
    b.angle = r.angle("angle_deg", b.angle, 10, 170);
    b.base_line = r.boolean("base_line", true);
    if (r.has("occupied")) {
      YAML::Node n = r.get("occupied");
      for (double v : r.numbers(n, "occupied", 0)) {
        if (v < 0 || v >= b.count || v != std::floor(v)) {
          std::ostringstream ss;
          ss << "bay index " << v << " not in 0.." << b.count - 1;
          r.fail("occupied", ss.str());
        }
        b.occupied.push_back(static_cast<int>(v));
      }
    }
    b.paint = read_paint(r, "paint", s.default_paint);
    s.bay_rows.push_back(b);
  });
  for_each_item(top, "arrows", [&](Reader& r, int) {
    ArrowSpec a;
    a.position = r.vec2("position", Eigen::Vector2d::Zero(), true);
    a.heading = r.angle("heading_deg", 0.0);
    a.direction = r.str("direction", "", {"left", "right", "straight"});
    if (a.direction.empty()) r.fail("direction", "missing");
    a.length = r.num("length", a.length, 0.1, 20.0);
    a.width = r.num("width", 0.0, 0.0, 5.0);
    Paint def = s.default_paint;
    a.paint = read_paint(r, "paint", def);
    s.arrows.push_back(a);
  });
  if (top.has("scale_line")) {
    Reader r(top.get("scale_line"), source, "scale_line");
    s.scale_line = read_line(r, s.default_paint);
    s.has_scale_line = true;
    r.finish();
  } else {
    top.get("scale_line");
  }
  for_each_item(top, "stop_lines",
                [&](Reader& r, int) { s.stop_lines.push_back(read_line(r, s.default_paint)); });
  for_each_item(top, "lines",
                [&](Reader& r, int) { s.lines.push_back(read_line(r, s.default_paint)); });
  for_each_item(top, "walls", [&](Reader& r, int) {
    WallSpec w;
    w.from = r.vec2("from", Eigen::Vector2d::Zero(), true);
    w.to = r.vec2("to", Eigen::Vector2d::Zero(), true);
    if ((w.to - w.from).norm() < 1e-6) r.fail("to", "wall has zero length");
    w.height = r.num("height", w.height, 0.01, 50.0);
    w.thickness = r.num("thickness", w.thickness, 0.01, 5.0);
    w.color = r.color("color", w.color);
    s.walls.push_back(w);
  });
  for_each_item(top, "pillars", [&](Reader& r, int) {
    PillarSpec p;
    p.center = r.vec2("center", Eigen::Vector2d::Zero(), true);
    p.size = r.size2("size", p.size);
    p.height = r.num("height", s.lighting.kind == "indoor" ? s.lighting.ceiling_height : p.height,
                     0.01, 50.0);
    p.color = r.color("color", p.color);
    s.pillars.push_back(p);
  });
  for_each_item(top, "curbs", [&](Reader& r, int) {
    CurbSpec c;
    c.from = r.vec2("from", Eigen::Vector2d::Zero(), true);
    c.to = r.vec2("to", Eigen::Vector2d::Zero(), true);
    if ((c.to - c.from).norm() < 1e-6) r.fail("to", "curb has zero length");
    c.height = r.num("height", c.height, 0.01, 1.0);
    c.width = r.num("width", c.width, 0.01, 2.0);
    c.color = r.color("color", c.color);
    s.curbs.push_back(c);
  });
  for_each_item(top, "cars", [&](Reader& r, int) {
    CarSpec c;
    c.pose = r.pose("pose", Eigen::Vector3d::Zero(), true);
    c.size = r.vec3("size", s.car_size);
    if (c.size.minCoeff() <= 0) r.fail("size", "sizes must be positive");
    c.color = r.color("color", c.color);
    s.cars.push_back(c);
  });
  for_each_item(top, "posters", [&](Reader& r, int i) {
    PosterSpec p;
    p.on = r.str("on", p.on, {"wall", "pillar"});
    p.index = r.integer("index", 0, 0, 100000);
    p.at = r.num("at", 0.0, -1000, 1000);
    p.face = r.integer("face", 0, 0, 3);
    p.z = r.num("z", p.z, 0.0, 50.0);
    p.size = r.size2("size", p.size);
    p.kind = r.str("kind", p.kind, {"poster", "sign"});
    p.seed = r.integer("seed", i, 0, 2000000000);
    s.posters.push_back(p);
  });
  {
    Reader r(top.get("route"), source, "route");
    if (!r.has("waypoints")) r.fail("waypoints", "missing");
    YAML::Node wp = r.get("waypoints");
    if (!wp.IsSequence() || wp.size() < 3) r.fail("waypoints", "expected a loop of >= 3 points");
    for (size_t i = 0; i < wp.size(); ++i) {
      const auto v = r.numbers(wp[i], "waypoints[" + std::to_string(i) + "]", 2);
      s.route.waypoints.emplace_back(v[0], v[1]);
    }
    s.route.speed = r.num("speed", s.route.speed, 0.01, 30.0);
    s.route.lookahead = r.num("lookahead", 0.0, 0.0, 50.0);
    r.finish();
  }
  s.start = top.pose("start", Eigen::Vector3d::Zero(), true);
  s.dropoff = top.pose("dropoff", s.start, false);
  s.summon = top.pose("summon", s.start, false);
  top.finish();

  // Cross-references the field checks above cannot see.
  for (size_t i = 0; i < s.posters.size(); ++i) {
    const PosterSpec& p = s.posters[i];
    const size_t n = p.on == "wall" ? s.walls.size() : s.pillars.size();
    if (p.index >= static_cast<int>(n)) {
      throw InputError(source + ": posters[" + std::to_string(i) + "].index: no " + p.on + " " +
                       std::to_string(p.index) + " (there are " + std::to_string(n) + ")");
    }
  }
  return s;
}

Scenario parse_scenario(const std::string& yaml_text, const std::string& source) {
  // The field readers turn every expected conversion failure into a named error; this is the
  // net for any the YAML library raises elsewhere, so bad input never escapes as a crash.
  try {
    return parse_scenario_checked(yaml_text, source);
  } catch (const YAML::Exception& e) {
    throw InputError(source + ": line " + std::to_string(e.mark.line + 1) + ": " + e.msg);
  }
}

Scenario load_scenario(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string() + ": cannot read scenario file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_scenario(ss.str(), path.string());
}

namespace {

void emit_vec(YAML::Emitter& e, std::initializer_list<double> v) {
  e << YAML::Flow << YAML::BeginSeq;
  for (double x : v) e << x;
  e << YAML::EndSeq;
}
void emit_color(YAML::Emitter& e, const Color& c) {
  e << YAML::Flow << YAML::BeginSeq;
  for (int i = 0; i < 3; ++i) e << std::round(c[i] * 255.0);
  e << YAML::EndSeq;
}
double deg(double rad) { return std::round(rad / kDeg * 1e6) / 1e6; }
void emit_paint(YAML::Emitter& e, const Paint& p) {
  e << YAML::Key << "paint" << YAML::Value << YAML::Flow << YAML::BeginMap;
  e << YAML::Key << "width" << YAML::Value << p.width;
  e << YAML::Key << "color" << YAML::Value;
  emit_color(e, p.color);
  e << YAML::Key << "wear" << YAML::Value << p.wear;
  e << YAML::Key << "gap" << YAML::Value << p.gap << YAML::EndMap;
}
void emit_line(YAML::Emitter& e, const LineSpec& l) {
  e << YAML::BeginMap << YAML::Key << "start" << YAML::Value;
  emit_vec(e, {l.start.x(), l.start.y()});
  e << YAML::Key << "end" << YAML::Value;
  emit_vec(e, {l.end.x(), l.end.y()});
  emit_paint(e, l.paint);
  e << YAML::EndMap;
}

}  // namespace

std::string scenario_to_yaml(const Scenario& s) {
  YAML::Emitter e;
  e.SetDoublePrecision(6);
  e << YAML::BeginMap;
  e << YAML::Key << "name" << YAML::Value << s.name;
  e << YAML::Key << "description" << YAML::Value << s.description;
  if (!s.rig.empty()) e << YAML::Key << "rig" << YAML::Value << s.rig;
  e << YAML::Key << "seed" << YAML::Value << s.seed;
  e << YAML::Key << "frame_rate" << YAML::Value << s.frame_rate;
  e << YAML::Key << "extent" << YAML::Value;
  emit_vec(e, {s.extent[0], s.extent[1], s.extent[2], s.extent[3]});
  e << YAML::Key << "floor" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "material" << YAML::Value << s.floor.material;
  if (s.floor.color.minCoeff() >= 0) {
    e << YAML::Key << "color" << YAML::Value;
    emit_color(e, s.floor.color);
  }
  e << YAML::Key << "texture" << YAML::Value << s.floor.texture;
  e << YAML::Key << "stains" << YAML::Value << s.floor.stains;
  e << YAML::Key << "patches" << YAML::Value << s.floor.patches;
  if (s.floor.tile > 0) e << YAML::Key << "tile" << YAML::Value << s.floor.tile;
  if (s.floor.texel > 0) e << YAML::Key << "texel" << YAML::Value << s.floor.texel;
  e << YAML::EndMap;
  const LightingSpec& l = s.lighting;
  e << YAML::Key << "lighting" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "kind" << YAML::Value << l.kind;
  e << YAML::Key << "sun_azimuth_deg" << YAML::Value << deg(l.sun_azimuth);
  e << YAML::Key << "sun_elevation_deg" << YAML::Value << deg(l.sun_elevation);
  e << YAML::Key << "sun" << YAML::Value << l.sun;
  e << YAML::Key << "ambient" << YAML::Value << l.ambient;
  if (l.kind == "indoor") {
    e << YAML::Key << "ceiling_height" << YAML::Value << l.ceiling_height;
    e << YAML::Key << "light_spacing" << YAML::Value;
    emit_vec(e, {l.light_spacing.x(), l.light_spacing.y()});
    e << YAML::Key << "light_size" << YAML::Value;
    emit_vec(e, {l.light_size.x(), l.light_size.y()});
    e << YAML::Key << "light" << YAML::Value << l.light;
    e << YAML::Key << "glare" << YAML::Value << l.glare;
    e << YAML::Key << "glare_width_deg" << YAML::Value << deg(l.glare_width);
  }
  e << YAML::EndMap;
  const EffectsSpec& fx = s.effects;
  e << YAML::Key << "effects" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "noise" << YAML::Value << fx.noise;
  e << YAML::Key << "exposure_jitter" << YAML::Value << fx.exposure_jitter;
  e << YAML::Key << "white_balance_jitter" << YAML::Value << fx.white_balance_jitter;
  e << YAML::Key << "vignetting" << YAML::Value << fx.vignetting;
  e << YAML::Key << "motion_blur" << YAML::Value << fx.motion_blur;
  e << YAML::Key << "exposure_time" << YAML::Value << fx.exposure_time;
  e << YAML::EndMap;
  emit_paint(e, s.default_paint);
  e << YAML::Key << "car_size" << YAML::Value;
  emit_vec(e, {s.car_size.x(), s.car_size.y(), s.car_size.z()});
  e << YAML::Key << "bay_rows" << YAML::Value << YAML::BeginSeq;
  for (const BayRow& b : s.bay_rows) {
    e << YAML::BeginMap;
    e << YAML::Key << "type" << YAML::Value << b.type;
    e << YAML::Key << "origin" << YAML::Value;
    emit_vec(e, {b.origin.x(), b.origin.y()});
    e << YAML::Key << "direction_deg" << YAML::Value << deg(b.direction);
    e << YAML::Key << "side" << YAML::Value << b.side;
    e << YAML::Key << "count" << YAML::Value << b.count;
    e << YAML::Key << "bay_width" << YAML::Value << b.bay_width;
    e << YAML::Key << "depth" << YAML::Value << b.depth;
    if (b.type == "angled") e << YAML::Key << "angle_deg" << YAML::Value << deg(b.angle);
    e << YAML::Key << "base_line" << YAML::Value << b.base_line;
    e << YAML::Key << "occupied" << YAML::Value << YAML::Flow << b.occupied;
    emit_paint(e, b.paint);
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::Key << "arrows" << YAML::Value << YAML::BeginSeq;
  for (const ArrowSpec& a : s.arrows) {
    e << YAML::BeginMap;
    e << YAML::Key << "position" << YAML::Value;
    emit_vec(e, {a.position.x(), a.position.y()});
    e << YAML::Key << "heading_deg" << YAML::Value << deg(a.heading);
    e << YAML::Key << "direction" << YAML::Value << a.direction;
    e << YAML::Key << "length" << YAML::Value << a.length;
    if (a.width > 0) e << YAML::Key << "width" << YAML::Value << a.width;
    emit_paint(e, a.paint);
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  if (s.has_scale_line) {
    e << YAML::Key << "scale_line" << YAML::Value;
    emit_line(e, s.scale_line);
  }
  auto lines = [&](const char* key, const std::vector<LineSpec>& v) {
    if (v.empty()) return;
    e << YAML::Key << key << YAML::Value << YAML::BeginSeq;
    for (const auto& x : v) emit_line(e, x);
    e << YAML::EndSeq;
  };
  lines("stop_lines", s.stop_lines);
  lines("lines", s.lines);
  e << YAML::Key << "walls" << YAML::Value << YAML::BeginSeq;
  for (const WallSpec& w : s.walls) {
    e << YAML::Flow << YAML::BeginMap << YAML::Key << "from" << YAML::Value;
    emit_vec(e, {w.from.x(), w.from.y()});
    e << YAML::Key << "to" << YAML::Value;
    emit_vec(e, {w.to.x(), w.to.y()});
    e << YAML::Key << "height" << YAML::Value << w.height;
    e << YAML::Key << "thickness" << YAML::Value << w.thickness;
    e << YAML::Key << "color" << YAML::Value;
    emit_color(e, w.color);
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::Key << "pillars" << YAML::Value << YAML::BeginSeq;
  for (const PillarSpec& p : s.pillars) {
    e << YAML::Flow << YAML::BeginMap << YAML::Key << "center" << YAML::Value;
    emit_vec(e, {p.center.x(), p.center.y()});
    e << YAML::Key << "size" << YAML::Value;
    emit_vec(e, {p.size.x(), p.size.y()});
    e << YAML::Key << "height" << YAML::Value << p.height;
    e << YAML::Key << "color" << YAML::Value;
    emit_color(e, p.color);
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::Key << "curbs" << YAML::Value << YAML::BeginSeq;
  for (const CurbSpec& c : s.curbs) {
    e << YAML::Flow << YAML::BeginMap << YAML::Key << "from" << YAML::Value;
    emit_vec(e, {c.from.x(), c.from.y()});
    e << YAML::Key << "to" << YAML::Value;
    emit_vec(e, {c.to.x(), c.to.y()});
    e << YAML::Key << "height" << YAML::Value << c.height;
    e << YAML::Key << "width" << YAML::Value << c.width;
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::Key << "cars" << YAML::Value << YAML::BeginSeq;
  for (const CarSpec& c : s.cars) {
    e << YAML::Flow << YAML::BeginMap << YAML::Key << "pose" << YAML::Value;
    emit_vec(e, {c.pose.x(), c.pose.y(), deg(c.pose.z())});
    e << YAML::Key << "size" << YAML::Value;
    emit_vec(e, {c.size.x(), c.size.y(), c.size.z()});
    e << YAML::Key << "color" << YAML::Value;
    emit_color(e, c.color);
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::Key << "posters" << YAML::Value << YAML::BeginSeq;
  for (const PosterSpec& p : s.posters) {
    e << YAML::Flow << YAML::BeginMap;
    e << YAML::Key << "on" << YAML::Value << p.on;
    e << YAML::Key << "index" << YAML::Value << p.index;
    if (p.on == "wall") e << YAML::Key << "at" << YAML::Value << p.at;
    e << YAML::Key << "face" << YAML::Value << p.face;
    e << YAML::Key << "z" << YAML::Value << p.z;
    e << YAML::Key << "size" << YAML::Value;
    emit_vec(e, {p.size.x(), p.size.y()});
    e << YAML::Key << "kind" << YAML::Value << p.kind;
    e << YAML::Key << "seed" << YAML::Value << p.seed;
    e << YAML::EndMap;
  }
  e << YAML::EndSeq;
  e << YAML::Key << "route" << YAML::Value << YAML::BeginMap;
  e << YAML::Key << "waypoints" << YAML::Value << YAML::BeginSeq;
  for (const auto& w : s.route.waypoints) emit_vec(e, {w.x(), w.y()});
  e << YAML::EndSeq;
  e << YAML::Key << "speed" << YAML::Value << s.route.speed;
  if (s.route.lookahead > 0) e << YAML::Key << "lookahead" << YAML::Value << s.route.lookahead;
  e << YAML::EndMap;
  auto pose = [&](const char* key, const Eigen::Vector3d& p) {
    e << YAML::Key << key << YAML::Value;
    emit_vec(e, {p.x(), p.y(), deg(p.z())});
  };
  pose("start", s.start);
  pose("dropoff", s.dropoff);
  pose("summon", s.summon);
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

void save_scenario(const Scenario& s, const std::filesystem::path& path) {
  std::ofstream out(path);
  if (!out) throw InputError(path.string() + ": cannot write");
  out << "# Valet scenario (docs/scenarios.md)\n" << scenario_to_yaml(s);
}

}  // namespace valet::sim
