#include "valet/slam/map.h"

#include <algorithm>

namespace valet::slam {

KeyFrame* Map::add_keyframe(std::unique_ptr<KeyFrame> kf) {
  kf->id = next_kf_;
  if (kf->points.size() != kf->features.size()) kf->points.assign(kf->features.size(), kNone);
  return insert_keyframe(std::move(kf));
}

KeyFrame* Map::insert_keyframe(std::unique_ptr<KeyFrame> kf) {
  next_kf_ = std::max(next_kf_, kf->id + 1);
  KeyFrame* raw = kf.get();
  keyframes_[kf->id] = std::move(kf);
  return raw;
}

MapPoint* Map::add_point(const Eigen::Vector3d& position, const cv::Mat& descriptor,
                         int64_t ref_keyframe) {
  auto p = std::make_unique<MapPoint>();
  p->id = next_pt_;
  p->position = position;
  p->descriptor = descriptor.clone();
  p->ref_keyframe = ref_keyframe;
  p->first_keyframe = ref_keyframe;
  return insert_point(std::move(p));
}

MapPoint* Map::insert_point(std::unique_ptr<MapPoint> p) {
  next_pt_ = std::max(next_pt_, p->id + 1);
  MapPoint* raw = p.get();
  points_[p->id] = std::move(p);
  return raw;
}

KeyFrame* Map::keyframe(int64_t id) {
  auto it = keyframes_.find(id);
  return it == keyframes_.end() ? nullptr : it->second.get();
}
const KeyFrame* Map::keyframe(int64_t id) const {
  auto it = keyframes_.find(id);
  return it == keyframes_.end() ? nullptr : it->second.get();
}
MapPoint* Map::point(int64_t id) {
  auto it = points_.find(id);
  return it == points_.end() ? nullptr : it->second.get();
}
const MapPoint* Map::point(int64_t id) const {
  auto it = points_.find(id);
  return it == points_.end() ? nullptr : it->second.get();
}

void Map::add_observation(int64_t kf_id, int idx, int64_t pt_id) {
  KeyFrame* kf = keyframe(kf_id);
  MapPoint* p = point(pt_id);
  if (kf == nullptr || p == nullptr) return;
  if (kf->points[idx] != kNone && kf->points[idx] != pt_id) erase_observation(kf_id, idx);
  // A point is seen at most once per keyframe.
  auto old = p->observations.find(kf_id);
  if (old != p->observations.end() && old->second != idx) kf->points[old->second] = kNone;
  kf->points[idx] = pt_id;
  p->observations[kf_id] = idx;
}

void Map::erase_observation(int64_t kf_id, int idx) {
  KeyFrame* kf = keyframe(kf_id);
  if (kf == nullptr || idx < 0 || idx >= static_cast<int>(kf->points.size())) return;
  const int64_t pt_id = kf->points[idx];
  kf->points[idx] = kNone;
  MapPoint* p = point(pt_id);
  if (p == nullptr) return;
  p->observations.erase(kf_id);
  if (p->ref_keyframe == kf_id && !p->observations.empty()) {
    p->ref_keyframe = p->observations.begin()->first;
  }
  // A point seen by fewer than two keyframes cannot be triangulated any more.
  if (p->observations.size() < 2) erase_point(pt_id);
}

void Map::erase_point(int64_t id) {
  MapPoint* p = point(id);
  if (p == nullptr) return;
  for (const auto& [kf_id, idx] : p->observations) {
    KeyFrame* kf = keyframe(kf_id);
    if (kf != nullptr && kf->points[idx] == id) kf->points[idx] = kNone;
  }
  points_.erase(id);
}

void Map::erase_keyframe(int64_t id) {
  KeyFrame* kf = keyframe(id);
  if (kf == nullptr) return;
  for (std::size_t i = 0; i < kf->points.size(); ++i) {
    if (kf->points[i] != kNone) erase_observation(id, static_cast<int>(i));
  }
  for (const auto& [other, w] : kf->covisibility) {
    if (KeyFrame* o = keyframe(other)) o->covisibility.erase(id);
  }
  for (int64_t l : kf->loop_edges) {
    if (KeyFrame* o = keyframe(l)) o->loop_edges.erase(id);
  }
  // Children go to the parent (or to their strongest other neighbour).
  KeyFrame* parent = keyframe(kf->parent);
  if (parent != nullptr) parent->children.erase(id);
  for (int64_t c : kf->children) {
    KeyFrame* child = keyframe(c);
    if (child == nullptr) continue;
    int64_t np = kf->parent;
    if (np == kNone || np == c) {
      for (int64_t cand : covisible(c)) {
        if (cand != id) {
          np = cand;
          break;
        }
      }
    }
    child->parent = np;
    if (KeyFrame* p = keyframe(np)) p->children.insert(c);
  }
  keyframes_.erase(id);
}

void Map::replace_point(int64_t old_id, int64_t new_id) {
  if (old_id == new_id) return;
  MapPoint* o = point(old_id);
  MapPoint* n = point(new_id);
  if (o == nullptr || n == nullptr) return;
  const auto obs = o->observations;
  for (const auto& [kf_id, idx] : obs) {
    KeyFrame* kf = keyframe(kf_id);
    if (kf == nullptr) continue;
    if (n->observations.count(kf_id)) {
      kf->points[idx] = kNone;  // already seen there through another keypoint
    } else {
      kf->points[idx] = new_id;
      n->observations[kf_id] = idx;
    }
  }
  n->visible += o->visible;
  n->found += o->found;
  points_.erase(old_id);
  update_point_descriptor(new_id);
}

void Map::update_connections(int64_t kf_id, int min_shared) {
  KeyFrame* kf = keyframe(kf_id);
  if (kf == nullptr) return;
  std::map<int64_t, int> counts;
  for (int64_t pid : kf->points) {
    const MapPoint* p = point(pid);
    if (p == nullptr) continue;
    for (const auto& [other, idx] : p->observations) {
      if (other != kf_id) ++counts[other];
    }
  }
  for (const auto& [other, w] : kf->covisibility) {
    if (KeyFrame* o = keyframe(other)) o->covisibility.erase(kf_id);
  }
  kf->covisibility.clear();
  int64_t best = kNone;
  int best_w = 0;
  for (const auto& [other, w] : counts) {
    if (w > best_w) {
      best_w = w;
      best = other;
    }
    if (w >= min_shared) {
      kf->covisibility[other] = w;
      keyframe(other)->covisibility[kf_id] = w;
    }
  }
  // Keep at least the strongest edge so the graph stays connected.
  if (kf->covisibility.empty() && best != kNone) {
    kf->covisibility[best] = best_w;
    keyframe(best)->covisibility[kf_id] = best_w;
  }
  if (kf->parent == kNone && kf_id != keyframes_.begin()->first) {
    int64_t parent = kNone;
    int pw = 0;
    for (const auto& [other, w] : counts) {
      if (other < kf_id && w > pw) {
        pw = w;
        parent = other;
      }
    }
    if (parent != kNone) {
      kf->parent = parent;
      keyframe(parent)->children.insert(kf_id);
    }
  }
}

std::vector<int64_t> Map::covisible(int64_t kf_id, int max_count) const {
  const KeyFrame* kf = keyframe(kf_id);
  std::vector<int64_t> out;
  if (kf == nullptr) return out;
  std::vector<std::pair<int, int64_t>> v;
  for (const auto& [other, w] : kf->covisibility) v.emplace_back(-w, other);
  std::sort(v.begin(), v.end());
  for (const auto& [w, id] : v) {
    if (max_count >= 0 && static_cast<int>(out.size()) >= max_count) break;
    out.push_back(id);
  }
  return out;
}

int Map::tracked_points(int64_t kf_id, int min_observations) const {
  const KeyFrame* kf = keyframe(kf_id);
  if (kf == nullptr) return 0;
  int n = 0;
  for (int64_t pid : kf->points) {
    const MapPoint* p = point(pid);
    if (p != nullptr && static_cast<int>(p->observations.size()) >= min_observations) ++n;
  }
  return n;
}

void Map::update_point_descriptor(int64_t pt_id) {
  MapPoint* p = point(pt_id);
  if (p == nullptr || p->observations.empty()) return;
  std::vector<const uint8_t*> d;
  for (const auto& [kf_id, idx] : p->observations) {
    if (const KeyFrame* kf = keyframe(kf_id)) d.push_back(kf->features.descriptor(idx));
  }
  // The descriptor with the least median distance to the others.
  int best = 0, best_med = 1 << 30;
  for (std::size_t i = 0; i < d.size(); ++i) {
    std::vector<int> dist;
    for (std::size_t j = 0; j < d.size(); ++j) {
      if (i != j) dist.push_back(hamming(d[i], d[j]));
    }
    if (dist.empty()) break;
    std::nth_element(dist.begin(), dist.begin() + dist.size() / 2, dist.end());
    if (dist[dist.size() / 2] < best_med) {
      best_med = dist[dist.size() / 2];
      best = static_cast<int>(i);
    }
  }
  if (!d.empty()) p->descriptor = cv::Mat(1, 32, CV_8U, const_cast<uint8_t*>(d[best])).clone();
}

void Map::update_point_normal(int64_t pt_id) {
  MapPoint* p = point(pt_id);
  if (p == nullptr) return;
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  for (const auto& [kf_id, idx] : p->observations) {
    if (const KeyFrame* kf = keyframe(kf_id)) n += (p->position - kf->center()).normalized();
  }
  if (n.norm() > 0) p->normal = n.normalized();
}

void Map::transform(const Sim3& S) {
  for (auto& [id, p] : points_) p->position = S * p->position;
  for (auto& [id, kf] : keyframes_) {
    // T_cw' = T_cw * S^-1, with the scale moved into the translation.
    const Sim3 c = Sim3(kf->T_cw) * S.inverse();
    kf->T_cw = SE3(c.quaternion(), c.translation() / c.scale());
    // Odometry lives in its own frame; only its units follow the map's.
    if (kf->odometry)
      kf->odometry = SE3(kf->odometry->quaternion(), kf->odometry->translation() * S.scale());
  }
}

void Map::clear() {
  keyframes_.clear();
  points_.clear();
  next_kf_ = next_pt_ = 0;
}

}  // namespace valet::slam
