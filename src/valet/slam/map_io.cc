#include "valet/slam/map_io.h"

#include <cstring>
#include <fstream>
#include <iterator>
#include <type_traits>
#include <vector>

#include "valet/common/error.h"

namespace valet::slam {
namespace {

constexpr char kMagic[8] = {'V', 'A', 'L', 'E', 'T', 'M', 'A', 'P'};

uint64_t fnv1a(const std::vector<uint8_t>& data) {
  uint64_t h = 1469598103934665603ull;
  for (uint8_t b : data) {
    h ^= b;
    h *= 1099511628211ull;
  }
  return h;
}

class Writer {
 public:
  template <typename T>
  void put(const T& v) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto* p = reinterpret_cast<const uint8_t*>(&v);
    buf.insert(buf.end(), p, p + sizeof(T));
  }
  void bytes(const uint8_t* p, std::size_t n) { buf.insert(buf.end(), p, p + n); }
  void str(const std::string& s) {
    put<uint32_t>(static_cast<uint32_t>(s.size()));
    bytes(reinterpret_cast<const uint8_t*>(s.data()), s.size());
  }
  void pose(const SE3& T) {
    const auto& q = T.quaternion();
    for (double v : {q.x(), q.y(), q.z(), q.w()}) put(v);
    for (int k = 0; k < 3; ++k) put(T.translation()(k));
  }
  void vec3(const Eigen::Vector3d& v) {
    for (int k = 0; k < 3; ++k) put(v(k));
  }
  std::vector<uint8_t> buf;
};

class Reader {
 public:
  Reader(const std::vector<uint8_t>& b, std::string file) : buf(b), file_(std::move(file)) {}
  template <typename T>
  T get() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, buf.data() + pos, sizeof(T));
    pos += sizeof(T);
    return v;
  }
  void bytes(uint8_t* p, std::size_t n) {
    need(n);
    std::memcpy(p, buf.data() + pos, n);
    pos += n;
  }
  std::string str() {
    const uint32_t n = get<uint32_t>();
    need(n);
    std::string s(reinterpret_cast<const char*>(buf.data() + pos), n);
    pos += n;
    return s;
  }
  // A count of items of at least `item_bytes` each must fit in what is left.
  uint64_t count(std::size_t item_bytes, const char* what) {
    const uint64_t n = get<uint64_t>();
    if (item_bytes > 0 && n > (buf.size() - pos) / item_bytes) {
      throw InputError(file_ + ": corrupted map file (" + what + " count " + std::to_string(n) +
                       " exceeds the file)");
    }
    return n;
  }
  SE3 pose() {
    double q[4], t[3];
    for (double& v : q) v = get<double>();
    for (double& v : t) v = get<double>();
    const Eigen::Quaterniond qq(q[3], q[0], q[1], q[2]);
    if (!(std::abs(qq.norm() - 1.0) < 1e-3)) throw InputError(file_ + ": corrupted map file (pose)");
    return SE3(qq, Eigen::Vector3d(t[0], t[1], t[2]));
  }
  Eigen::Vector3d vec3() {
    Eigen::Vector3d v;
    for (int k = 0; k < 3; ++k) v(k) = get<double>();
    return v;
  }
  bool done() const { return pos == buf.size(); }

 private:
  void need(std::size_t n) const {
    if (n > buf.size() - pos) throw InputError(file_ + ": corrupted map file (truncated payload)");
  }
  const std::vector<uint8_t>& buf;
  std::size_t pos = 0;
  std::string file_;
};

}  // namespace

void save_map(const Map& map, const MapMetadata& meta, const std::filesystem::path& path) {
  Writer w;
  w.str(meta.geometry);
  w.str(meta.source);
  w.put<uint8_t>(meta.metric ? 1 : 0);
  w.put(meta.scale);
  w.put<int64_t>(map.next_keyframe_id());
  w.put<int64_t>(map.next_point_id());
  w.put<uint64_t>(map.num_keyframes());
  for (const auto& [id, kf] : map.keyframes()) {
    w.put<int64_t>(id);
    w.put<int32_t>(kf->frame_index);
    w.put(kf->timestamp);
    w.pose(kf->T_cw);
    w.put<int64_t>(kf->parent);
    w.put<uint8_t>(kf->fixed ? 1 : 0);
    w.put<uint64_t>(kf->loop_edges.size());
    for (int64_t l : kf->loop_edges) w.put<int64_t>(l);
    const Features& f = kf->features;
    w.put<int32_t>(f.width);
    w.put<int32_t>(f.height);
    w.put<uint64_t>(f.size());
    for (std::size_t i = 0; i < f.size(); ++i) {
      const cv::KeyPoint& k = f.keypoints[i];
      for (float v : {k.pt.x, k.pt.y, k.size, k.angle, k.response}) w.put(v);
      w.put<int32_t>(k.octave);
      w.vec3(f.bearings[i]);
      w.bytes(f.descriptor(i), 32);
      const int64_t pid = kf->points[i];
      w.put<int64_t>(map.point(pid) != nullptr ? pid : kNone);
    }
  }
  w.put<uint64_t>(map.num_points());
  // Points in id order, so equal maps give equal files.
  std::vector<int64_t> ids;
  for (const auto& [id, p] : map.points()) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  for (int64_t id : ids) {
    const MapPoint* p = map.point(id);
    w.put<int64_t>(id);
    w.vec3(p->position);
    w.vec3(p->normal);
    w.bytes(p->descriptor.ptr<uint8_t>(0), 32);
    w.put<int64_t>(p->ref_keyframe);
    w.put<int64_t>(p->first_keyframe);
    w.put<int32_t>(p->visible);
    w.put<int32_t>(p->found);
  }
  std::ofstream out(path, std::ios::binary);
  if (!out) throw InputError(path.string() + ": cannot write map file");
  const uint32_t version = kMapFileVersion, reserved = 0;
  const uint64_t size = w.buf.size(), sum = fnv1a(w.buf);
  out.write(kMagic, 8);
  out.write(reinterpret_cast<const char*>(&version), 4);
  out.write(reinterpret_cast<const char*>(&reserved), 4);
  out.write(reinterpret_cast<const char*>(&size), 8);
  out.write(reinterpret_cast<const char*>(w.buf.data()), static_cast<std::streamsize>(size));
  out.write(reinterpret_cast<const char*>(&sum), 8);
  if (!out) throw InputError(path.string() + ": write failed");
}

Map load_map(const std::filesystem::path& path, MapMetadata* meta_out) {
  const std::string file = path.string();
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(file + ": cannot open map file");
  std::vector<uint8_t> all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (all.size() < 32 || std::memcmp(all.data(), kMagic, 8) != 0) {
    throw InputError(file + ": not a Valet map file");
  }
  uint32_t version;
  uint64_t size;
  std::memcpy(&version, all.data() + 8, 4);
  std::memcpy(&size, all.data() + 16, 8);
  if (version == 0 || version > kMapFileVersion) {
    throw InputError(file + ": map file version " + std::to_string(version) +
                     " is not supported (this build reads up to " +
                     std::to_string(kMapFileVersion) + ")");
  }
  if (size != all.size() - 32) throw InputError(file + ": corrupted map file (size mismatch)");
  const std::vector<uint8_t> payload(all.begin() + 24, all.end() - 8);
  uint64_t sum;
  std::memcpy(&sum, all.data() + all.size() - 8, 8);
  if (sum != fnv1a(payload)) throw InputError(file + ": corrupted map file (checksum mismatch)");

  Reader r(payload, file);
  MapMetadata meta;
  meta.geometry = r.str();
  meta.source = r.str();
  meta.metric = r.get<uint8_t>() != 0;
  meta.scale = r.get<double>();
  const int64_t next_kf = r.get<int64_t>();
  const int64_t next_pt = r.get<int64_t>();
  Map map;
  const uint64_t n_kf = r.count(80, "keyframe");
  for (uint64_t k = 0; k < n_kf; ++k) {
    auto kf = std::make_unique<KeyFrame>();
    kf->id = r.get<int64_t>();
    kf->frame_index = r.get<int32_t>();
    kf->timestamp = r.get<double>();
    kf->T_cw = r.pose();
    kf->parent = r.get<int64_t>();
    kf->fixed = r.get<uint8_t>() != 0;
    const uint64_t n_loop = r.count(8, "loop edge");
    for (uint64_t i = 0; i < n_loop; ++i) kf->loop_edges.insert(r.get<int64_t>());
    Features& f = kf->features;
    f.width = r.get<int32_t>();
    f.height = r.get<int32_t>();
    const uint64_t n = r.count(20 + 4 + 24 + 32 + 8, "keypoint");
    f.keypoints.resize(n);
    f.bearings.resize(n);
    f.descriptors.create(static_cast<int>(n), 32, CV_8U);
    kf->points.resize(n);
    for (uint64_t i = 0; i < n; ++i) {
      cv::KeyPoint& kp = f.keypoints[i];
      kp.pt.x = r.get<float>();
      kp.pt.y = r.get<float>();
      kp.size = r.get<float>();
      kp.angle = r.get<float>();
      kp.response = r.get<float>();
      kp.octave = r.get<int32_t>();
      f.bearings[i] = r.vec3();
      r.bytes(f.descriptors.ptr<uint8_t>(static_cast<int>(i)), 32);
      kf->points[i] = r.get<int64_t>();
    }
    f.build_grid();
    if (map.keyframe(kf->id) != nullptr || kf->id < 0) {
      throw InputError(file + ": corrupted map file (keyframe id " + std::to_string(kf->id) + ")");
    }
    map.insert_keyframe(std::move(kf));
  }
  const uint64_t n_pt = r.count(8 + 48 + 32 + 24, "map point");
  for (uint64_t k = 0; k < n_pt; ++k) {
    auto p = std::make_unique<MapPoint>();
    p->id = r.get<int64_t>();
    p->position = r.vec3();
    p->normal = r.vec3();
    p->descriptor.create(1, 32, CV_8U);
    r.bytes(p->descriptor.ptr<uint8_t>(0), 32);
    p->ref_keyframe = r.get<int64_t>();
    p->first_keyframe = r.get<int64_t>();
    p->visible = r.get<int32_t>();
    p->found = r.get<int32_t>();
    map.insert_point(std::move(p));
  }
  if (!r.done()) throw InputError(file + ": corrupted map file (trailing bytes)");
  // Observations from the keyframes' point lists; references to unknown points are dropped.
  for (const auto& [id, kf] : map.keyframes()) {
    for (std::size_t i = 0; i < kf->points.size(); ++i) {
      MapPoint* p = map.point(kf->points[i]);
      if (p == nullptr) {
        kf->points[i] = kNone;
        continue;
      }
      p->observations[id] = static_cast<int>(i);
    }
  }
  for (const auto& [id, kf] : map.keyframes()) {
    if (map.keyframe(kf->parent) == nullptr) kf->parent = kNone;
    if (kf->parent != kNone) map.keyframe(kf->parent)->children.insert(id);
    std::set<int64_t> loops;
    for (int64_t l : kf->loop_edges) {
      if (map.keyframe(l) != nullptr) loops.insert(l);
    }
    kf->loop_edges = loops;
  }
  for (const auto& [id, kf] : map.keyframes()) map.update_connections(id);
  map.set_next_ids(next_kf, next_pt);
  if (meta_out) *meta_out = meta;
  return map;
}

}  // namespace valet::slam
