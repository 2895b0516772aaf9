#include "valet/slam/system.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "valet/common/log.h"
#include "valet/slam/matcher.h"

namespace valet::slam {

using geometry::SE3;
using geometry::Sim3;

const char* track_state_name(TrackState s) {
  switch (s) {
    case TrackState::kNotInitialized:
      return "not_initialized";
    case TrackState::kTracking:
      return "tracking";
    case TrackState::kLost:
      return "lost";
  }
  return "?";
}

Slam::Slam(std::shared_ptr<const ImageGeometry> geometry, const SlamOptions& opt)
    : geometry_(std::move(geometry)),
      opt_(opt),
      extractor_(geometry_, opt.extractor),
      places_(opt.place),
      rng_state_(opt.seed) {
  worker_ = std::thread([this] { mapping_loop(); });
}

Slam::~Slam() {
  {
    const std::lock_guard<std::mutex> q(queue_mutex_);
    stop_ = true;
  }
  queue_cv_.notify_all();
  worker_.join();
}

void Slam::mapping_loop() {
  for (;;) {
    QueuedKeyFrame q{};
    {
      std::unique_lock<std::mutex> lk(queue_mutex_);
      queue_cv_.wait(lk, [&] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, nothing left
      q = queue_.front();
      queue_.pop_front();
      busy_ = true;
    }
    process_keyframe(q.id, q.frame_index);
    {
      const std::lock_guard<std::mutex> lk(queue_mutex_);
      busy_ = false;
    }
    idle_cv_.notify_all();
  }
}

void Slam::wait_for_mapping() {
  std::unique_lock<std::mutex> lk(queue_mutex_);
  idle_cv_.wait(lk, [&] { return queue_.empty() && !busy_; });
}

void Slam::wait_idle(std::unique_lock<std::mutex>& map_lock) {
  map_lock.unlock();
  wait_for_mapping();
  map_lock.lock();
}

void Slam::process_keyframe(int64_t kf, int frame_index) {
  std::unique_lock<std::mutex> lock(map_mutex_);
  if (map_.keyframe(kf) == nullptr) return;
  const int culled = cull_points(kf);
  const int created = create_points(kf);
  spdlog::debug("slam: keyframe {} (frame {}): {} new points, {} recent points culled", kf,
                frame_index, created, culled);
  fuse_neighbours(kf);
  map_.update_connections(kf);
  estimate_floor_height();
  if (map_.num_keyframes() > 2) {
    lock.unlock();
    BaOptions ba = ba_options(opt_.local_ba_iterations);
    ba.map_mutex = &map_mutex_;
    local_bundle_adjustment(map_, kf, ba);
    lock.lock();
  }
  if (map_.keyframe(kf) == nullptr) return;
  cull_keyframes(kf);
  if (const KeyFrame* k = map_.keyframe(kf)) places_.add(kf, k->bow);
  if (opt_.loop_closing && map_.keyframe(kf) != nullptr) {
    detect_and_close_loop(kf, frame_index, lock);
  }
}

double Slam::sigma(int octave) const {
  const auto& s = extractor_.pyramid().scale;
  return geometry_->pixel_angle() * s[std::clamp<std::size_t>(octave, 0, s.size() - 1)];
}

BaOptions Slam::ba_options(int iterations) const {
  BaOptions o;
  o.iterations = iterations;
  o.sigma_pixel_angle = geometry_->pixel_angle();
  o.level_scale = extractor_.pyramid().scale;
  if (opt_.up_in_camera) {
    o.up_in_camera = *opt_.up_in_camera;
    o.floor_height = floor_height_;
  }
  if (opt_.T_vehicle_camera) {
    o.odometry_sigma_frac = opt_.odometry_ba_sigma_frac;
    o.odometry_sigma_min *= odometry_scale_;
    o.odometry_sigma_r_per_unit /= odometry_scale_;
    o.odometry_max_gap *= odometry_scale_;
  }
  return o;
}

void Slam::estimate_floor_height() {
  if (!opt_.up_in_camera || floor_height_ > 0) return;
  if (opt_.T_vehicle_camera && map_.metric_from_odometry()) {
    // A metric map (from the odometry): the floor is where the rig says, below the camera.
    floor_height_ = opt_.T_vehicle_camera->translation().z() * odometry_scale_;
    return;
  }
  if (static_cast<int>(map_.num_keyframes()) < opt_.floor_prior_keyframes) return;
  const Eigen::Vector3d up = opt_.up_in_camera->normalized();
  const double min_cos = std::cos(BaOptions().floor_cone_deg * M_PI / 180.0);
  std::vector<double> per_kf;
  for (const auto& [id, kf] : map_.keyframes()) {
    std::vector<double> h;
    for (std::size_t i = 0; i < kf->points.size(); ++i) {
      const MapPoint* p = map_.point(kf->points[i]);
      if (p == nullptr || kf->features.bearings[i].dot(-up) < min_cos) continue;
      const double height = -up.dot(kf->T_cw * p->position);
      if (height > 0) h.push_back(height);
    }
    if (h.size() < 5) continue;
    std::nth_element(h.begin(), h.begin() + h.size() / 2, h.end());
    per_kf.push_back(h[h.size() / 2]);
  }
  if (static_cast<int>(per_kf.size()) < opt_.floor_prior_keyframes / 2) return;
  std::nth_element(per_kf.begin(), per_kf.begin() + per_kf.size() / 2, per_kf.end());
  floor_height_ = per_kf[per_kf.size() / 2];
  spdlog::debug("slam: floor height {:.4f} map units from {} keyframes", floor_height_,
                per_kf.size());
}

FrameResult Slam::track_image(const cv::Mat& image, double timestamp, int index,
                              const std::optional<SE3>& odometry) {
  return track(extractor_.extract(image), timestamp, index, odometry);
}

FrameResult Slam::track(Features features, double timestamp, int index,
                        const std::optional<SE3>& odometry) {
  Frame f;
  f.index = index;
  f.timestamp = timestamp;
  if (odometry && opt_.T_vehicle_camera) {
    const SE3 c = *odometry * *opt_.T_vehicle_camera;
    f.odometry = SE3(c.quaternion(), c.translation() * odometry_scale_);
  }
  f.features = std::move(features);
  if (f.features.grid_empty()) f.features.build_grid();
  f.points.assign(f.features.size(), kNone);
  f.outlier.assign(f.features.size(), false);
  std::unique_lock<std::mutex> lock(map_mutex_);
  FrameResult r = track_locked(f, lock);
  // The last frame's pose relative to its reference keyframe: a loop correction in the mapping
  // thread moves the keyframe, and the next prediction starts from there.
  last_ref_ = kNone;
  if (last_ && r.state == TrackState::kTracking && r.reference_keyframe != kNone) {
    if (auto T_ref = pose_of(r.reference_keyframe)) {
      last_ref_ = r.reference_keyframe;
      T_last_ref_ = last_->T_cw * T_ref->inverse();
    }
  }
  return r;
}

FrameResult Slam::track_locked(Frame& f, std::unique_lock<std::mutex>& lock) {
  const int index = f.index;
  const double timestamp = f.timestamp;
  FrameResult r;
  r.index = index;
  r.timestamp = timestamp;
  if (state_ == TrackState::kNotInitialized) {
    if (!opt_.localize_only) try_initialize(f);
    r.state = state_;
    if (state_ == TrackState::kTracking) {
      r.T_cw = f.T_cw;
      r.new_keyframe = ref_kf_;
      r.reference_keyframe = ref_kf_;
      r.tracked = map_.tracked_points(ref_kf_, 1);
      last_ = std::move(f);
    }
    return r;
  }

  if (map_generation_ != seen_generation_) {
    // A loop was closed since the last frame: re-anchor it on its (corrected) reference.
    seen_generation_ = map_generation_;
    r.loop_closed = true;
    if (last_ && last_ref_ != kNone) {
      if (auto T_ref = pose_of(last_ref_)) last_->T_cw = T_last_ref_ * *T_ref;
    }
  }
  bool ok = false;
  frame_prior_ = odometry_prior(f);
  if (state_ == TrackState::kTracking) {
    ok = (velocity_ || frame_prior_) && track_motion_model(f);
    if (!ok) ok = track_reference_keyframe(f);
  } else {
    // Lost with odometry: the last tracked frame moved by it is a pose to search from.
    if (frame_prior_) ok = track_motion_model(f);
    if (!ok) {
      frame_prior_.reset();
      ok = relocalize(f);
    }
    r.relocalized = ok;
    if (ok) last_reloc_frame_ = index;
  }
  int tracked = 0;
  if (ok) {
    tracked = track_local_map(f);
    const bool recent = index - last_reloc_frame_ < 5;
    ok = tracked >= (recent ? opt_.min_relocalized : opt_.min_tracked);
    if (!ok) spdlog::debug("slam: frame {}: only {} local-map inliers", index, tracked);
  } else if (state_ == TrackState::kTracking) {
    spdlog::debug("slam: frame {}: motion model and reference keyframe both failed", index);
  }
  if (!ok && frame_prior_ && last_) {
    // Too little to see, but the ground odometry still measures the motion: carry the pose on
    // it (dead reckoning) and keep making keyframes, so points seen from the new places can be
    // triangulated and tracking can pick up again.
    f.T_cw = frame_prior_->T_cw;
    std::fill(f.points.begin(), f.points.end(), kNone);
    state_ = TrackState::kTracking;
    r.state = state_;
    r.odometry_only = true;
    r.tracked = 0;
    if (!opt_.localize_only && f.index - last_kf_frame_ >= opt_.odometry_keyframe_gap) {
      const int64_t kf = insert_keyframe(f);
      r.new_keyframe = kf;
      {
        const std::lock_guard<std::mutex> q(queue_mutex_);
        queue_.push_back({kf, index});
      }
      queue_cv_.notify_one();
      if (opt_.deterministic) wait_idle(lock);
      if (const KeyFrame* k = map_.keyframe(kf)) f.T_cw = k->T_cw;
    }
    velocity_.reset();
    r.T_cw = f.T_cw;
    r.reference_keyframe = ref_kf_;
    last_ = std::move(f);
    return r;
  }
  if (!ok) {
    state_ = TrackState::kLost;
    velocity_.reset();
    r.state = state_;
    // A map lost right after initialization is not worth relocalizing against: start over.
    if (!opt_.localize_only && map_.num_keyframes() <= 4 && loops_.empty()) {
      wait_idle(lock);
      floor_height_ = 0;
      spdlog::debug("slam: lost at frame {} with {} keyframes, reinitializing", index,
                    map_.num_keyframes());
      map_.clear();
      places_ = PlaceRecognizer(opt_.place);
      state_ = TrackState::kNotInitialized;
      r.state = state_;
      init_ref_.reset();
      last_.reset();
    }
    return r;
  }
  state_ = TrackState::kTracking;
  // After a relocalization the last tracked frame is from before the loss: no velocity from it.
  if (last_ && !r.relocalized) {
    velocity_ = f.T_cw * last_->T_cw.inverse();
  } else {
    velocity_.reset();
  }
  r.state = state_;
  r.tracked = tracked;
  if (!opt_.localize_only && need_keyframe(f)) {
    const int64_t kf = insert_keyframe(f);
    r.new_keyframe = kf;
    std::size_t queued = 0;
    {
      const std::lock_guard<std::mutex> q(queue_mutex_);
      queue_.push_back({kf, index});
      queued = queue_.size();
    }
    queue_cv_.notify_one();
    // Deterministic: wait for local mapping and loop closing of this keyframe. Otherwise only
    // when the mapping thread falls behind.
    if (opt_.deterministic || static_cast<int>(queued) > opt_.max_queued_keyframes) {
      wait_idle(lock);
      if (map_generation_ != seen_generation_) {
        seen_generation_ = map_generation_;
        r.loop_closed = true;
        // The frame moves with its keyframe.
        if (const KeyFrame* k = map_.keyframe(kf)) f.T_cw = k->T_cw;
      }
    }
  }
  r.T_cw = f.T_cw;
  r.reference_keyframe = ref_kf_;
  last_ = std::move(f);
  return r;
}

void Slam::try_initialize(Frame& f) {
  if (static_cast<int>(f.features.size()) < opt_.init_min_matches) return;
  auto restart = [&] {
    init_ref_ = f;
    init_seen_px_.clear();
    for (const cv::KeyPoint& k : f.features.keypoints) init_seen_px_.push_back(k.pt);
  };
  if (!init_ref_) {
    restart();
    return;
  }
  // Each reference keypoint is searched where it was last matched: near floor points move
  // fastest and would leave a window around their first position within a few frames, leaving
  // only the far points, which have no parallax.
  const auto m = match_in_window(init_ref_->features, f.features, opt_.init_window_px, 0.9,
                                 kMatchLow, &init_seen_px_);
  if (static_cast<int>(m.size()) < opt_.init_min_matches) {
    restart();  // too little in common: start again from here
    return;
  }
  for (const Match& x : m) init_seen_px_[x.a] = f.features.keypoints[x.b].pt;
  Bearings b1, b2;
  for (const Match& x : m) {
    b1.push_back(init_ref_->features.bearings[x.a]);
    b2.push_back(f.features.bearings[x.b]);
  }
  TwoViewOptions tv = opt_.init;
  tv.max_angle_error = 3.0 * sigma(1);
  std::string why;
  auto res = two_view(b1, b2, tv, &why);
  if (!res) {
    spdlog::debug("slam: frame {} against {}: {} matches, two-view refused: {}", f.index,
                  init_ref_->index, m.size(), why);
    return;
  }

  auto k0 = std::make_unique<KeyFrame>();
  k0->frame_index = init_ref_->index;
  k0->timestamp = init_ref_->timestamp;
  k0->T_cw = SE3();
  k0->features = init_ref_->features;
  k0->fixed = true;
  auto k1 = std::make_unique<KeyFrame>();
  k1->frame_index = f.index;
  k1->timestamp = f.timestamp;
  k1->T_cw = res->T_21;
  k1->features = f.features;
  KeyFrame* a = map_.add_keyframe(std::move(k0));
  KeyFrame* b = map_.add_keyframe(std::move(k1));
  for (std::size_t i = 0; i < m.size(); ++i) {
    if (!res->inlier[i]) continue;
    MapPoint* p = map_.add_point(res->points[i], a->features.descriptors.row(m[i].a), a->id);
    map_.add_observation(a->id, m[i].a, p->id);
    map_.add_observation(b->id, m[i].b, p->id);
    map_.update_point_normal(p->id);
  }
  map_.update_connections(a->id);
  map_.update_connections(b->id);
  global_bundle_adjustment(map_, ba_options(20));
  // Unit median depth in the first keyframe (the scale is unknown until fixed).
  std::vector<double> depth;
  for (int64_t pid : a->points) {
    if (const MapPoint* p = map_.point(pid)) depth.push_back(p->position.norm());
  }
  if (static_cast<int>(depth.size()) < opt_.init.min_triangulated) {
    map_.clear();
    return;
  }
  std::nth_element(depth.begin(), depth.begin() + depth.size() / 2, depth.end());
  double unit = 1.0 / depth[depth.size() / 2];
  if (init_ref_->odometry && f.odometry) {
    // Metric from the start: the baseline the odometry measured (map units per metre stay 1).
    const double odo = (init_ref_->odometry->inverse() * *f.odometry).translation().norm();
    const double vis = b->center().norm();
    if (odo < opt_.odometry_min_baseline * odometry_scale_ || vis <= 0) {
      spdlog::debug("slam: frame {}: odometry baseline {:.3f} m too short to fix the scale",
                    f.index, odo);
      map_.clear();
      return;
    }
    unit = odo / vis;
  }
  map_.transform(Sim3(unit, Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero()));
  a->odometry = init_ref_->odometry;
  b->odometry = f.odometry;
  a->bow = places_.bow(a->features.descriptors);
  b->bow = places_.bow(b->features.descriptors);
  places_.add(a->id, a->bow);
  places_.add(b->id, b->bow);
  f.T_cw = b->T_cw;
  f.points = b->points;
  ref_kf_ = b->id;
  last_kf_frame_ = f.index;
  state_ = TrackState::kTracking;
  velocity_.reset();
  init_ref_.reset();
  for (int64_t pid : b->points) {
    if (pid != kNone) recent_points_.push_back(pid);
  }
  spdlog::debug("slam: initialized at frame {} with {} points (parallax {:.1f} deg)", f.index,
                map_.num_points(), res->median_parallax_deg);
}

std::optional<PosePrior> Slam::odometry_prior(const Frame& f) const {
  if (!f.odometry || !last_ || !last_->odometry) return std::nullopt;
  const SE3 T_last_cur = last_->odometry->inverse() * *f.odometry;
  PosePrior p;
  p.T_cw = T_last_cur.inverse() * last_->T_cw;
  p.sigma_t = opt_.odometry_sigma_t * odometry_scale_ +
              opt_.odometry_sigma_frac * T_last_cur.translation().norm();
  p.sigma_r = opt_.odometry_sigma_r;
  return p;
}

int Slam::optimize_frame(Frame& f) {
  std::vector<PoseObservation> obs;
  std::vector<int> idx;
  for (std::size_t i = 0; i < f.points.size(); ++i) {
    const MapPoint* p = map_.point(f.points[i]);
    if (p == nullptr) {
      f.points[i] = kNone;
      continue;
    }
    obs.push_back({p->position, f.features.bearings[i], sigma(f.features.keypoints[i].octave)});
    idx.push_back(static_cast<int>(i));
  }
  if (obs.size() < 6) return 0;
  std::vector<bool> inlier;
  const int n =
      optimize_pose(obs, &f.T_cw, &inlier, 4, 10, frame_prior_ ? &*frame_prior_ : nullptr);
  for (std::size_t k = 0; k < idx.size(); ++k) {
    if (!inlier[k]) f.points[idx[k]] = kNone;
  }
  return n;
}

bool Slam::track_motion_model(Frame& f) {
  f.T_cw = frame_prior_ ? frame_prior_->T_cw : *velocity_ * last_->T_cw;
  std::vector<int64_t> pts;
  for (int64_t p : last_->points) {
    if (p != kNone) pts.push_back(p);
  }
  ProjectionOptions po;
  po.radius = opt_.motion_radius_px;
  po.min_view_cos = -1.0;
  int n = match_by_projection(map_, pts, f.T_cw, *geometry_, extractor_.pyramid(), f.features,
                              &f.points, po);
  if (n < 20) {
    std::fill(f.points.begin(), f.points.end(), kNone);
    po.radius *= 2;
    n = match_by_projection(map_, pts, f.T_cw, *geometry_, extractor_.pyramid(), f.features,
                            &f.points, po);
  }
  if (n < 20) return false;
  return optimize_frame(f) >= 10;
}

int Slam::match_keyframe(const KeyFrame& kf, const Features& f,
                         std::vector<int64_t>* matched) const {
  std::vector<int> rows;
  for (std::size_t i = 0; i < kf.points.size(); ++i) {
    if (map_.point(kf.points[i]) != nullptr) rows.push_back(static_cast<int>(i));
  }
  cv::Mat d(static_cast<int>(rows.size()), 32, CV_8U);
  for (std::size_t k = 0; k < rows.size(); ++k) {
    kf.features.descriptors.row(rows[k]).copyTo(d.row(static_cast<int>(k)));
  }
  matched->assign(f.size(), kNone);
  int n = 0;
  for (const Match& m : match_descriptors(d, f.descriptors, 0.75)) {
    (*matched)[m.b] = kf.points[rows[m.a]];
    ++n;
  }
  return n;
}

bool Slam::track_reference_keyframe(Frame& f) {
  const KeyFrame* kf = map_.keyframe(ref_kf_);
  if (kf == nullptr || !last_) return false;
  if (match_keyframe(*kf, f.features, &f.points) < 15) return false;
  f.T_cw = frame_prior_ ? frame_prior_->T_cw : last_->T_cw;
  return optimize_frame(f) >= 10;
}

std::vector<int64_t> Slam::local_points(const Frame& f, std::vector<int64_t>* local_kfs) const {
  std::map<int64_t, int> count;
  for (int64_t pid : f.points) {
    if (const MapPoint* p = map_.point(pid)) {
      for (const auto& [kf, idx] : p->observations) ++count[kf];
    }
  }
  std::vector<std::pair<int, int64_t>> ranked;
  for (const auto& [kf, c] : count) ranked.emplace_back(-c, kf);
  std::sort(ranked.begin(), ranked.end());
  std::set<int64_t> kfs;
  for (const auto& [c, kf] : ranked) {
    if (static_cast<int>(kfs.size()) >= opt_.max_local_keyframes) break;
    kfs.insert(kf);
  }
  for (const auto& [c, kf] : ranked) {
    if (static_cast<int>(kfs.size()) >= opt_.max_local_keyframes) break;
    for (int64_t n : map_.covisible(kf, 10)) {
      kfs.insert(n);
      if (static_cast<int>(kfs.size()) >= opt_.max_local_keyframes) break;
    }
  }
  local_kfs->assign(kfs.begin(), kfs.end());
  if (!ranked.empty()) local_kfs->insert(local_kfs->begin(), ranked.front().second);
  std::set<int64_t> have(f.points.begin(), f.points.end());
  std::vector<int64_t> pts;
  std::set<int64_t> seen;
  for (int64_t kf : kfs) {
    for (int64_t pid : map_.keyframe(kf)->points) {
      if (pid != kNone && !have.count(pid) && seen.insert(pid).second) pts.push_back(pid);
    }
  }
  return pts;
}

int Slam::track_local_map(Frame& f) {
  std::vector<int64_t> kfs;
  const auto pts = local_points(f, &kfs);
  if (!kfs.empty()) ref_kf_ = kfs.front();
  ProjectionOptions po;
  po.radius = f.index - last_reloc_frame_ < 3 ? 3 * opt_.local_radius_px : opt_.local_radius_px;
  std::vector<int64_t> in_view;
  match_by_projection(map_, pts, f.T_cw, *geometry_, extractor_.pyramid(), f.features, &f.points,
                      po, &in_view);
  const int n = optimize_frame(f);
  if (!opt_.localize_only) {
    for (int64_t pid : in_view) {
      if (MapPoint* p = map_.point(pid)) ++p->visible;
    }
    // Points matched before the local search were not counted as in view yet.
    const std::set<int64_t> counted(in_view.begin(), in_view.end());
    for (int64_t pid : f.points) {
      if (MapPoint* p = map_.point(pid)) {
        ++p->found;
        if (!counted.count(pid)) ++p->visible;
      }
    }
  }
  return n;
}

bool Slam::need_keyframe(const Frame& f) const {
  const int gap = f.index - last_kf_frame_;
  if (gap < opt_.min_keyframe_gap || f.index - last_reloc_frame_ < 1) return false;
  int tracked = 0;
  for (int64_t p : f.points) tracked += p != kNone;
  const int ref = map_.tracked_points(ref_kf_, map_.num_keyframes() > 2 ? 3 : 2);
  const bool weak = tracked < opt_.keyframe_ratio * ref;
  bool far = false;
  if (opt_.T_vehicle_camera && map_.metric_from_odometry() && map_.num_keyframes() > 0) {
    const Eigen::Vector3d last = map_.keyframes().rbegin()->second->center();
    far = (f.T_cw.inverse().translation() - last).norm() >=
          opt_.keyframe_max_spacing * odometry_scale_;
  }
  return tracked > 15 && (gap >= opt_.max_keyframe_gap || weak || far);
}

int64_t Slam::insert_keyframe(const Frame& f) {
  auto k = std::make_unique<KeyFrame>();
  k->frame_index = f.index;
  k->timestamp = f.timestamp;
  k->T_cw = f.T_cw;
  k->features = f.features;
  k->odometry = f.odometry;
  KeyFrame* kf = map_.add_keyframe(std::move(k));
  for (std::size_t i = 0; i < f.points.size(); ++i) {
    if (map_.point(f.points[i]) == nullptr) continue;
    map_.add_observation(kf->id, static_cast<int>(i), f.points[i]);
  }
  for (int64_t pid : kf->points) {
    if (pid == kNone) continue;
    map_.update_point_normal(pid);
    map_.update_point_descriptor(pid);
  }
  map_.update_connections(kf->id);
  if (kf->parent == kNone && ref_kf_ != kNone && map_.keyframe(ref_kf_) != nullptr) {
    // Nothing shared with the map (made on odometry alone): hang it under the last reference.
    kf->parent = ref_kf_;
    map_.keyframe(ref_kf_)->children.insert(kf->id);
  }
  kf->bow = places_.bow(kf->features.descriptors);
  ref_kf_ = kf->id;
  last_kf_frame_ = f.index;
  return kf->id;
}

int Slam::cull_points(int64_t kf) {
  std::vector<int64_t> keep;
  int culled = 0;
  for (int64_t pid : recent_points_) {
    MapPoint* p = map_.point(pid);
    if (p == nullptr) continue;
    const int64_t age = kf - p->first_keyframe;
    if (p->found_ratio() < 0.25 || (age >= 2 && p->observations.size() <= 2)) {
      map_.erase_point(pid);
      ++culled;
    } else if (age < 3) {
      keep.push_back(pid);
    }
  }
  recent_points_ = std::move(keep);
  return culled;
}

int Slam::create_points(int64_t kf_id) {
  KeyFrame* kf = map_.keyframe(kf_id);
  int created = 0;
  const double max_cos = std::cos(opt_.min_parallax_deg * M_PI / 180.0);
  const double epi = 3.0 * sigma(2);
  std::vector<int64_t> neighbours = map_.covisible(kf_id, opt_.triangulation_neighbours);
  if (kf->odometry) {
    // With odometry the poses of the last keyframes are known even where they share few
    // points (e.g. after dead reckoning): triangulate against them too.
    int added = 0;
    for (auto it = map_.keyframes().find(kf_id); it != map_.keyframes().begin() && added < 3;) {
      --it;
      if (!it->second->odometry) break;
      if (std::find(neighbours.begin(), neighbours.end(), it->first) == neighbours.end()) {
        neighbours.push_back(it->first);
      }
      ++added;
    }
  }
  for (int64_t nb_id : neighbours) {
    KeyFrame* nb = map_.keyframe(nb_id);
    // Skip neighbours too close for any parallax.
    std::vector<double> depth;
    for (int64_t pid : nb->points) {
      if (const MapPoint* p = map_.point(pid)) depth.push_back((nb->T_cw * p->position).norm());
    }
    const double baseline = (kf->center() - nb->center()).norm();
    if (depth.empty()) {
      if (!kf->odometry || baseline < opt_.odometry_min_baseline * odometry_scale_) continue;
    } else {
      std::nth_element(depth.begin(), depth.begin() + depth.size() / 2, depth.end());
      if (baseline < 0.01 * depth[depth.size() / 2]) continue;
    }
    for (const Match& m : match_for_triangulation(*kf, *nb, epi)) {
      if (kf->points[m.a] != kNone || nb->points[m.b] != kNone) continue;
      const Eigen::Vector3d& b1 = kf->features.bearings[m.a];
      const Eigen::Vector3d& b2 = nb->features.bearings[m.b];
      auto X = triangulate(kf->T_cw, b1, nb->T_cw, b2, max_cos);
      if (!X) continue;
      if (whitened_error2(kf->T_cw, *X, b1, sigma(kf->features.keypoints[m.a].octave)) > kChi2Two ||
          whitened_error2(nb->T_cw, *X, b2, sigma(nb->features.keypoints[m.b].octave)) > kChi2Two) {
        continue;
      }
      MapPoint* p = map_.add_point(*X, kf->features.descriptors.row(m.a), kf_id);
      map_.add_observation(kf_id, m.a, p->id);
      map_.add_observation(nb_id, m.b, p->id);
      map_.update_point_normal(p->id);
      recent_points_.push_back(p->id);
      ++created;
    }
  }
  return created;
}

namespace {

// Projects points into a keyframe and merges them with what it sees there: an unmatched
// keypoint gets the observation, a keypoint with another point merges the two (the point with
// more observations survives).
void fuse_into(Map& map, int64_t kf_id, const std::vector<int64_t>& pts, const SE3& T_cw,
               const ImageGeometry& geom, double pixel_angle, const ScalePyramid& pyr) {
  KeyFrame* kf = map.keyframe(kf_id);
  if (kf == nullptr) return;
  for (int64_t pid : pts) {
    MapPoint* p = map.point(pid);
    if (p == nullptr || p->observations.count(kf_id)) continue;
    const Eigen::Vector3d pc = T_cw * p->position;
    Eigen::Vector2d px;
    if (!geom.bearing_to_pixel(pc.normalized(), &px)) continue;
    int best = kMatchLow + 1, best_i = -1;
    for (int i : kf->features.in_radius(
             px, 3.0 * pyr.scale[std::min<std::size_t>(2, pyr.scale.size() - 1)])) {
      const int lvl = kf->features.keypoints[i].octave;
      if (whitened_error2(T_cw, p->position, kf->features.bearings[i],
                          pixel_angle * pyr.scale[lvl]) > kChi2Two) {
        continue;
      }
      const int d = hamming(p->descriptor.ptr<uint8_t>(0), kf->features.descriptor(i));
      if (d < best) {
        best = d;
        best_i = i;
      }
    }
    if (best_i < 0) continue;
    const int64_t other = kf->points[best_i];
    if (other == kNone) {
      map.add_observation(kf_id, best_i, pid);
    } else if (other != pid) {
      const MapPoint* o = map.point(other);
      if (o == nullptr) continue;
      if (o->observations.size() >= p->observations.size()) {
        map.replace_point(pid, other);
      } else {
        map.replace_point(other, pid);
      }
    }
  }
}

}  // namespace

void Slam::fuse_neighbours(int64_t kf_id) {
  const KeyFrame* kf = map_.keyframe(kf_id);
  const auto nbs = map_.covisible(kf_id, opt_.triangulation_neighbours);
  std::vector<int64_t> own;
  for (int64_t p : kf->points) {
    if (p != kNone) own.push_back(p);
  }
  std::vector<int64_t> theirs;
  for (int64_t nb : nbs) {
    const KeyFrame* k = map_.keyframe(nb);
    fuse_into(map_, nb, own, k->T_cw, *geometry_, geometry_->pixel_angle(), extractor_.pyramid());
    for (int64_t p : k->points) {
      if (p != kNone) theirs.push_back(p);
    }
  }
  std::sort(theirs.begin(), theirs.end());
  theirs.erase(std::unique(theirs.begin(), theirs.end()), theirs.end());
  fuse_into(map_, kf_id, theirs, map_.keyframe(kf_id)->T_cw, *geometry_, geometry_->pixel_angle(),
            extractor_.pyramid());
  for (int64_t p : map_.keyframe(kf_id)->points) {
    if (p != kNone) {
      map_.update_point_descriptor(p);
      map_.update_point_normal(p);
    }
  }
  for (int64_t nb : nbs) map_.update_connections(nb);
}

void Slam::cull_keyframes(int64_t kf_id) {
  // A keyframe is redundant when three other keyframes nearby see 90 % of its points. "Nearby"
  // (within keyframe_cull_distance of its median scene depth) keeps keyframes spread along the
  // path even where a wide lens sees the same points from far away: the car follows them.
  const int64_t first = map_.keyframes().begin()->first;
  for (int64_t nb : map_.covisible(kf_id)) {
    if (nb == first || nb == kf_id) continue;
    const KeyFrame* k = map_.keyframe(nb);
    if (k == nullptr || !k->loop_edges.empty()) continue;
    std::vector<double> depth;
    for (int64_t pid : k->points) {
      if (const MapPoint* p = map_.point(pid)) depth.push_back((k->T_cw * p->position).norm());
    }
    if (depth.empty()) continue;
    std::nth_element(depth.begin(), depth.begin() + depth.size() / 2, depth.end());
    const double radius = opt_.keyframe_cull_distance * depth[depth.size() / 2];
    const Eigen::Vector3d c = k->center();
    int total = 0, redundant = 0;
    for (int64_t pid : k->points) {
      const MapPoint* p = map_.point(pid);
      if (p == nullptr) continue;
      ++total;
      int near = 0;
      for (const auto& [o, idx] : p->observations) {
        if (o == nb) continue;
        const KeyFrame* ok = map_.keyframe(o);
        if (ok != nullptr && (ok->center() - c).norm() < radius && ++near >= 3) break;
      }
      if (near >= 3) ++redundant;
    }
    if (total > 0 && redundant > 0.9 * total) {
      const KeyFrame* parent = map_.keyframe(k->parent);
      if (parent == nullptr || leaves_gap(nb)) continue;
      culled_[nb] = {parent->id, k->T_cw * parent->T_cw.inverse()};
      places_.remove(nb);
      if (ref_kf_ == nb) ref_kf_ = kf_id;
      map_.erase_keyframe(nb);
    }
  }
}

bool Slam::leaves_gap(int64_t id) const {
  if (!opt_.T_vehicle_camera || !map_.metric_from_odometry()) return false;
  auto it = map_.keyframes().find(id);
  if (it == map_.keyframes().begin() || it == map_.keyframes().end()) return false;
  const auto next = std::next(it);
  if (next == map_.keyframes().end()) return false;
  const KeyFrame* before = std::prev(it)->second.get();
  return (next->second->center() - before->center()).norm() >
         opt_.keyframe_max_spacing * odometry_scale_;
}

bool Slam::detect_and_close_loop(int64_t kf_id, int frame_index,
                                 std::unique_lock<std::mutex>& lock) {
  KeyFrame* kf = map_.keyframe(kf_id);
  if (kf == nullptr || kf_id < opt_.loop_min_gap) return false;
  if (last_loop_kf_ != kNone && kf_id - last_loop_kf_ < 10) return false;
  const auto nbs = map_.covisible(kf_id);
  const std::set<int64_t> nb_set(nbs.begin(), nbs.end());
  // Back at a place mapped long ago with so little drift that tracking already matched its
  // points: the loop is closed by data association, with nothing to correct. Reported like a
  // corrected loop (it is the revisit), with a loop edge, so followers of loops see it.
  const bool recent_loop = last_loop_kf_ != kNone && kf_id - last_loop_kf_ < opt_.loop_min_gap;
  for (int64_t n : recent_loop ? std::vector<int64_t>() : nbs) {
    const KeyFrame* old = map_.keyframe(n);
    if (old == nullptr || kf_id - n < opt_.loop_min_gap || kf->loop_edges.count(n)) continue;
    if (!kf->covisibility.count(n) || kf->covisibility.at(n) < opt_.loop_min_inliers) continue;
    double path = 0;
    const KeyFrame* prev = nullptr;
    for (auto it = map_.keyframes().find(n); it != map_.keyframes().end() && it->first <= kf_id;
         ++it) {
      if (prev != nullptr) path += (it->second->center() - prev->center()).norm();
      prev = it->second.get();
    }
    // A loop, not a long straight: the way round is four times the distance between them.
    if (path <= 4.0 * (kf->center() - old->center()).norm()) continue;
    kf->loop_edges.insert(n);
    map_.keyframe(n)->loop_edges.insert(kf_id);
    LoopEvent ev;
    ev.frame_index = frame_index;
    ev.keyframe = kf_id;
    ev.loop_keyframe = n;
    ev.inliers = kf->covisibility.count(n) ? kf->covisibility.at(n) : 0;
    ev.corrected = false;
    loops_.push_back(ev);
    last_loop_kf_ = kf_id;
    ++map_generation_;
    spdlog::info(
        "slam: loop closed at frame {}: keyframe {} ↔ {} already tracked ({} shared "
        "points, no correction needed)",
        frame_index, kf_id, n, ev.inliers);
    return true;
  }
  // The weakest covisible neighbour's score sets the bar for a candidate.
  double min_score = 1.0;
  for (int64_t n : nbs)
    min_score = std::min(min_score, places_.score(kf->bow, map_.keyframe(n)->bow));
  if (nbs.empty()) min_score = 0.0;
  // Twenty candidates, not a handful: a few keyframes of a long lap resemble every other one and
  // would crowd the true revisit out of a short list.
  const auto cands = places_.query(kf->bow, 20, [&](int64_t id) {
    return id == kf_id || nb_set.count(id) || kf_id - id < opt_.loop_min_gap ||
           map_.keyframe(id) == nullptr;
  });
  for (const auto& [cand_id, score] : cands) {
    if (score < 0.8 * min_score) continue;
    KeyFrame* cand = map_.keyframe(cand_id);
    std::vector<int64_t> matched;
    if (match_keyframe(*cand, kf->features, &matched) < 20) continue;
    const auto guess = loop_guess(*kf, *cand, matched);
    if (!guess) continue;
    // More matches by projecting the candidate's neighbourhood with the guess.
    Sim3 S_kw = *guess;
    SE3 T_guess(S_kw.quaternion(), S_kw.translation() / S_kw.scale());
    std::vector<int64_t> loop_pts;
    std::set<int64_t> loop_kfs{cand_id};
    for (int64_t n : map_.covisible(cand_id, 10)) loop_kfs.insert(n);
    for (int64_t k : loop_kfs) {
      for (int64_t p : map_.keyframe(k)->points) {
        if (p != kNone) loop_pts.push_back(p);
      }
    }
    std::sort(loop_pts.begin(), loop_pts.end());
    loop_pts.erase(std::unique(loop_pts.begin(), loop_pts.end()), loop_pts.end());
    std::vector<int64_t> loop_match(kf->features.size(), kNone);
    ProjectionOptions po;
    po.radius = 8.0;
    po.min_view_cos = -1.0;
    const int projected = match_by_projection(map_, loop_pts, T_guess, *geometry_,
                                              extractor_.pyramid(), kf->features, &loop_match, po);
    // The guess came from a few matches; all the projected ones refine it.
    const int n = refine_loop_pose(*kf, &loop_match, &T_guess);
    spdlog::debug("slam: loop candidate {} for keyframe {}: score {:.3f}, projected {}, kept {}",
                  cand_id, kf_id, score, projected, n);
    if (n < opt_.loop_min_inliers) continue;
    S_kw = Sim3(S_kw.scale(), T_guess.quaternion(), T_guess.translation() * S_kw.scale());

    // Correct the current neighbourhood with the loop's Sim(3).
    std::set<int64_t> conn{kf_id};
    for (int64_t c : nbs) conn.insert(c);
    std::map<int64_t, Sim3> non_corrected, corrected;
    const SE3 T_wk = kf->T_cw.inverse();
    for (int64_t c : conn) {
      const SE3& T_cw = map_.keyframe(c)->T_cw;
      non_corrected[c] = Sim3(T_cw);
      corrected[c] = Sim3(T_cw * T_wk) * S_kw;
    }
    // Fuse: the loop's points replace the current keyframe's duplicates.
    for (std::size_t i = 0; i < loop_match.size(); ++i) {
      const int64_t lp = loop_match[i];
      if (lp == kNone || map_.point(lp) == nullptr) continue;
      const int64_t cur = kf->points[i];
      if (cur == lp) continue;
      if (cur != kNone && map_.point(cur) != nullptr) {
        map_.replace_point(cur, lp);
      } else if (!map_.point(lp)->observations.count(kf_id)) {
        map_.add_observation(kf_id, static_cast<int>(i), lp);
      }
    }
    for (int64_t c : conn) {
      if (c == kf_id) continue;
      const Sim3& S = corrected.at(c);
      fuse_into(map_, c, loop_pts, SE3(S.quaternion(), S.translation() / S.scale()), *geometry_,
                geometry_->pixel_angle(), extractor_.pyramid());
    }
    // New links: connections of the neighbourhood into the loop side.
    std::vector<LoopConnection> links;
    for (int64_t c : conn) {
      map_.update_connections(c);
      for (const auto& [other, w] : map_.keyframe(c)->covisibility) {
        if (!conn.count(other)) links.push_back({c, other});
      }
    }
    kf->loop_edges.insert(cand_id);
    cand->loop_edges.insert(kf_id);
    optimize_essential_graph(map_, cand_id, non_corrected, corrected, links);
    ++map_generation_;
    if (opt_.global_ba_after_loop) {
      lock.unlock();
      BaOptions ba = ba_options(10);
      ba.map_mutex = &map_mutex_;
      global_bundle_adjustment(map_, ba);
      lock.lock();
    }
    LoopEvent ev;
    ev.frame_index = frame_index;
    ev.keyframe = kf_id;
    ev.loop_keyframe = cand_id;
    ev.inliers = n;
    ev.scale = S_kw.scale();
    loops_.push_back(ev);
    last_loop_kf_ = kf_id;
    spdlog::info("slam: loop closed at frame {}: keyframe {} ↔ {} ({} matches, scale {:.3f})",
                 frame_index, kf_id, cand_id, n, ev.scale);
    return true;
  }
  return false;
}

std::optional<Sim3> Slam::loop_guess(const KeyFrame& kf, const KeyFrame& cand,
                                     const std::vector<int64_t>& matched) {
  if (map_.metric_from_odometry()) {
    // A metric map has no scale to correct, and the candidate's points with the keyframe's
    // bearings fix its pose (P3P): the keyframe need not have triangulated those points itself,
    // which on a sparse revisit it mostly has not.
    Bearings b;
    std::vector<Eigen::Vector3d> X;
    for (std::size_t i = 0; i < matched.size(); ++i) {
      if (const MapPoint* lp = map_.point(matched[i])) {
        b.push_back(kf.features.bearings[i]);
        X.push_back(lp->position);
      }
    }
    if (b.size() < 20) return std::nullopt;
    const auto res = absolute_pose(b, X, 4.0 * sigma(2), 300, 20);
    if (!res) return std::nullopt;
    return Sim3(res->T_cw);
  }
  std::vector<Eigen::Vector3d> p1, p2;
  Bearings b1, b2;
  for (std::size_t i = 0; i < matched.size(); ++i) {
    const MapPoint* lp = map_.point(matched[i]);
    const MapPoint* cp = map_.point(kf.points[i]);
    if (lp == nullptr || cp == nullptr) continue;
    p1.push_back(kf.T_cw * cp->position);
    p2.push_back(cand.T_cw * lp->position);
    b1.push_back(kf.features.bearings[i]);
    b2.push_back(p2.back().normalized());
  }
  if (p1.size() < 20) return std::nullopt;
  const auto s = sim3_ransac(p1, p2, b1, b2, 4.0 * sigma(2), 300, 20, rng_state_++, false);
  if (!s) return std::nullopt;
  return s->S_12 * Sim3(cand.T_cw);
}

int Slam::refine_loop_pose(const KeyFrame& kf, std::vector<int64_t>* loop_match, SE3* T_cw) const {
  std::vector<PoseObservation> obs;
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < loop_match->size(); ++i) {
    const MapPoint* p = map_.point((*loop_match)[i]);
    if (p == nullptr) continue;
    obs.push_back({p->position, kf.features.bearings[i], sigma(kf.features.keypoints[i].octave)});
    idx.push_back(i);
  }
  if (obs.size() < 6) return 0;
  std::vector<bool> inlier;
  const int n = optimize_pose(obs, T_cw, &inlier);
  for (std::size_t k = 0; k < idx.size(); ++k) {
    if (!inlier[k]) (*loop_match)[idx[k]] = kNone;
  }
  return n;
}

bool Slam::relocalize(Frame& f) {
  if (map_.num_keyframes() == 0) return false;
  const BowVector bow = places_.bow(f.features.descriptors);
  const auto cands = places_.query(bow, 8);
  for (const auto& [kf_id, score] : cands) {
    const KeyFrame* kf = map_.keyframe(kf_id);
    if (kf == nullptr) continue;
    std::vector<int64_t> matched;
    if (match_keyframe(*kf, f.features, &matched) < 15) continue;
    Bearings b;
    std::vector<Eigen::Vector3d> X;
    std::vector<int> idx;
    for (std::size_t i = 0; i < matched.size(); ++i) {
      if (const MapPoint* p = map_.point(matched[i])) {
        b.push_back(f.features.bearings[i]);
        X.push_back(p->position);
        idx.push_back(static_cast<int>(i));
      }
    }
    auto res = absolute_pose(b, X, 4.0 * sigma(2), 300, 15);
    if (!res) continue;
    f.T_cw = res->T_cw;
    std::fill(f.points.begin(), f.points.end(), kNone);
    for (std::size_t k = 0; k < idx.size(); ++k) {
      if (res->inlier[k]) f.points[idx[k]] = matched[idx[k]];
    }
    if (optimize_frame(f) < 10) continue;
    ref_kf_ = kf_id;
    spdlog::debug("slam: relocalized frame {} against keyframe {}", f.index, kf_id);
    return true;
  }
  return false;
}

void Slam::set_map(Map map) {
  wait_for_mapping();
  const std::lock_guard<std::mutex> lock(map_mutex_);
  map_ = std::move(map);
  places_ = PlaceRecognizer(opt_.place);
  for (const auto& [id, kf] : map_.keyframes()) {
    if (kf->bow.empty()) kf->bow = places_.bow(kf->features.descriptors);
    if (kf->features.grid_empty()) kf->features.build_grid();
    places_.add(id, kf->bow);
  }
  state_ = map_.num_keyframes() > 0 ? TrackState::kLost : TrackState::kNotInitialized;
  ref_kf_ = map_.num_keyframes() > 0 ? map_.keyframes().rbegin()->first : kNone;
  last_.reset();
  velocity_.reset();
  init_ref_.reset();
  recent_points_.clear();
  culled_.clear();
  last_ref_ = kNone;
  seen_generation_ = map_generation_;
  floor_height_ = 0;
  odometry_scale_ = 1;  // a loaded map is taken to be metric when odometry is given
}

void Slam::apply_scale(double s) {
  wait_for_mapping();
  const std::lock_guard<std::mutex> lock(map_mutex_);
  map_.transform(Sim3(s, Eigen::Quaterniond::Identity(), Eigen::Vector3d::Zero()));
  floor_height_ *= s;
  odometry_scale_ *= s;
  if (last_) {
    last_->T_cw = SE3(last_->T_cw.quaternion(), last_->T_cw.translation() * s);
    if (last_->odometry) {
      last_->odometry = SE3(last_->odometry->quaternion(), last_->odometry->translation() * s);
    }
  }
  if (velocity_) velocity_ = SE3(velocity_->quaternion(), velocity_->translation() * s);
  for (auto& [id, link] : culled_) {
    link.second = SE3(link.second.quaternion(), link.second.translation() * s);
  }
}

std::optional<SE3> Slam::keyframe_pose(int64_t id) const {
  const std::lock_guard<std::mutex> lock(map_mutex_);
  return pose_of(id);
}

std::optional<SE3> Slam::pose_of(int64_t id) const {
  SE3 T;  // T_id_current
  for (int hops = 0; hops < 10000; ++hops) {
    if (const KeyFrame* kf = map_.keyframe(id)) return T * kf->T_cw;
    auto it = culled_.find(id);
    if (it == culled_.end()) return std::nullopt;
    T = T * it->second.second;
    id = it->second.first;
  }
  return std::nullopt;
}

void Slam::global_ba(int iterations) {
  wait_for_mapping();
  const std::lock_guard<std::mutex> lock(map_mutex_);
  global_bundle_adjustment(map_, ba_options(iterations));
}

}  // namespace valet::slam
