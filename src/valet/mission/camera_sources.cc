#include "valet/mission/camera_sources.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <cmath>
#include <span>

#include <opencv2/imgproc.hpp>

#include "valet/common/error.h"
#include "valet/slam/scale.h"
#include "valet/surround/views.h"

namespace valet::mission {

using geometry::SE3;

// ---- SLAM ------------------------------------------------------------------------------------

SlamLocalizer::SlamLocalizer(const camera::Rig& rig, const std::string& camera,
                             const SlamLocalizerOptions& o)
    : cam_(rig.camera(camera)), camera_(camera), scale_every_(std::max(1, o.scale_every)) {
  lut_ = surround::build_cubemap_lut(rig, camera, o.face_size);
  auto geometry = slam::rig_cubemap_geometry(rig, camera, o.face_size);
  slam::SlamOptions opt;
  // Reproducible runs: tracking waits for the mapping thread at every keyframe.
  opt.deterministic = true;
  opt.up_in_camera = cam_.T_vehicle_camera.rotation().transpose() * Eigen::Vector3d::UnitZ();
  opt.extractor.num_features = o.features;
  opt.seed = o.seed;
  if (o.ground_odometry) {
    surround::AvmOptions ao;
    ao.geometry = surround::default_avm_geometry(rig);
    odometry_.emplace(ao.geometry, surround::build_avm_lut(rig, ao));
    opt.T_vehicle_camera = cam_.T_vehicle_camera;
  }
  slam_ = std::make_unique<slam::Slam>(geometry, opt);
}

SlamLocalizer::~SlamLocalizer() = default;

SE2 SlamLocalizer::ground(const SE3& T_cw) const {
  // The camera→vehicle extrinsics in map units (the map is metric only after fix_scale, which
  // scales it; before, the provisional estimate converts).
  const double s = metric_ ? 1.0 : provisional_;
  const SE3 T_cv = cam_.T_vehicle_camera.inverse();
  const SE3 T_cv_map(T_cv.quaternion(), T_cv.translation() / s);
  const std::optional<SE3> T0 = origin_kf_ >= 0 ? slam_->keyframe_pose(origin_kf_) : std::nullopt;
  const SE3 T_map_v0 = (T0 ? T0->inverse() : SE3()) * T_cv_map;
  const SE3 T_v0_v = T_map_v0.inverse() * (T_cw.inverse() * T_cv_map);
  const Eigen::Matrix3d R = T_v0_v.rotation();
  const Eigen::Vector3d t = T_v0_v.translation() * s;
  return SE2(t.x(), t.y(), std::atan2(R(1, 0), R(0, 0)));
}

namespace {

const cv::Mat& camera_image(const std::map<std::string, cv::Mat>& cameras, const std::string& name,
                            int index) {
  auto it = cameras.find(name);
  if (it == cameras.end()) {
    throw InputError(fmt::format("SLAM: frame {} has no '{}' camera image", index, name));
  }
  return it->second;
}

}  // namespace

void SlamLocalizer::process(const std::map<std::string, cv::Mat>& cameras, double time, int index) {
  ++frames_;
  const cv::Mat& front = camera_image(cameras, camera_, index);
  cv::Mat grey = front;
  if (front.channels() == 3) cv::cvtColor(front, grey, cv::COLOR_BGR2GRAY);
  const cv::Mat src[1] = {grey};
  const cv::Mat cube = lut_.apply(std::span<const cv::Mat>(src, 1));
  std::optional<SE3> odometry;
  if (odometry_) {
    // A failed frame gives no odometry: the SLAM tracks it by sight alone.
    if (const auto pose = odometry_->add(cameras, index)) odometry = geometry::se3_from_se2(*pose);
  }
  const slam::FrameResult r = slam_->track_image(cube, time, index, odometry);
  last_T_cw_.reset();
  if (r.loop_closed && loop_frame_ < 0) {
    loop_frame_ = index;
    spdlog::info("mission: SLAM closed the loop at frame {}", index);
  }
  if (r.state == slam::TrackState::kTracking) {
    ++tracked_;
    if (origin_kf_ < 0) {
      // The map's first keyframe defines the ground frame.
      slam_->wait_for_mapping();
      const auto& kfs = slam_->map().keyframes();
      if (!kfs.empty()) {
        origin_kf_ = kfs.begin()->first;
        origin_time_ = kfs.begin()->second->timestamp;
        spdlog::info("mission: SLAM initialized at frame {} (map origin at t = {:.2f} s)", index,
                     *origin_time_);
        if (slam_->map().metric_from_odometry()) {
          // The two-view baseline was the odometry's: metric since initialization.
          metric_ = true;
          fixed_scale_ = 1.0;
          spdlog::info("mission: the SLAM map is metric from the ground odometry");
        }
      }
    }
    // A loop correction during this frame moved the map under its pose: skip the frame.
    if (!r.loop_closed) last_T_cw_ = r.T_cw;
  } else if (origin_kf_ >= 0) {
    ++lost_;
  }
  // A provisional scale before the loop, so the poses are roughly metric from the start.
  if (!metric_ && origin_kf_ >= 0 && frames_ % scale_every_ == 0) {
    slam_->wait_for_mapping();
    slam::FloorScaleOptions fo;
    fo.camera_height = cam_.T_vehicle_camera.translation().z();
    fo.up_in_camera = cam_.T_vehicle_camera.rotation().transpose() * Eigen::Vector3d::UnitZ();
    if (auto f = slam::scale_from_floor(slam_->map(), fo)) provisional_ = f->scale;
  }
}

std::optional<SE2> SlamLocalizer::pose() const {
  if (!last_T_cw_ || origin_kf_ < 0) return std::nullopt;
  return ground(*last_T_cw_);
}

bool SlamLocalizer::fix_scale(std::string* why) {
  if (metric_) return true;
  slam_->wait_for_mapping();
  slam::FloorScaleOptions fo;
  fo.camera_height = cam_.T_vehicle_camera.translation().z();
  fo.up_in_camera = cam_.T_vehicle_camera.rotation().transpose() * Eigen::Vector3d::UnitZ();
  const auto f = slam::scale_from_floor(slam_->map(), fo);
  if (!f) {
    if (why) *why = "no floor plane found under the keyframes";
    return false;
  }
  slam_->apply_scale(f->scale);
  if (last_T_cw_) {
    last_T_cw_ = SE3(last_T_cw_->quaternion(), last_T_cw_->translation() * f->scale);
  }
  fixed_scale_ = f->scale;
  metric_ = true;
  spdlog::info("mission: metric scale {:.4f} m per map unit from {} floor points", f->scale,
               f->inliers);
  return true;
}

std::vector<MapKeyframe> SlamLocalizer::keyframes() const {
  slam_->wait_for_mapping();
  std::vector<MapKeyframe> out;
  if (origin_kf_ < 0) return out;
  for (const auto& [id, kf] : slam_->map().keyframes()) {
    out.push_back({static_cast<long>(id), kf->timestamp, ground(kf->T_cw)});
  }
  return out;  // std::map: already in id order
}

std::string SlamLocalizer::status() const {
  return fmt::format("SLAM {}: {} of {} frames tracked, {} lost after init, {} keyframes",
                     slam::track_state_name(slam_->state()), tracked_, frames_, lost_,
                     slam_->map().num_keyframes());
}

// ---- arrows ----------------------------------------------------------------------------------

CameraArrowSource::CameraArrowSource(const camera::Rig& rig, const std::string& camera,
                                     int frames_required)
    : filter_(frames_required) {
  // The floor ahead from the front camera alone, sized to the vehicle (as `valet detect arrows
  // --view top`): arrows keep their true shape, which the head-edge rule relies on.
  const auto& v = rig.vehicle;
  surround::AvmOptions o;
  o.cameras = {camera};
  o.mask_vehicle = false;
  const double L = v.length > 0 ? v.length : 4.8;
  o.geometry.extent_width = o.geometry.extent_height = 2.5 * L;
  o.geometry.ppm = 480.0 / (2.5 * L);
  o.geometry.center = {v.wheelbase + v.front_overhang + 0.15 * L + 1.25 * L, 0.0};
  lut_ = surround::build_avm_lut(rig, o);
  view_.width = o.geometry.width();
  view_.height = o.geometry.height();
  view_.px_per_m = o.geometry.ppm;
  view_.center = o.geometry.center;
}

std::optional<ArrowSighting> CameraArrowSource::read(const cv::Mat& front, bool turning) {
  const cv::Mat src[1] = {front};
  const cv::Mat img = lut_.apply(std::span<const cv::Mat>(src, 1));
  std::optional<perception::ArrowDirection> reading;
  if (!turning) {
    const auto arrows = detector_.detect(img);
    if (!arrows.empty()) {
      reading = arrows.front().direction;
      last_position_ = view_.to_vehicle(arrows.front().center);
    }
  }
  const auto cmd = filter_.update(reading, turning);
  if (!cmd) return std::nullopt;
  ArrowSighting s;
  s.command = *cmd == perception::ArrowDirection::kLeft    ? motion::ArrowCommand::kLeft
              : *cmd == perception::ArrowDirection::kRight ? motion::ArrowCommand::kRight
                                                           : motion::ArrowCommand::kNone;
  s.position = last_position_.value_or(Eigen::Vector2d::Zero());
  return s;
}

// ---- bays ------------------------------------------------------------------------------------

AvmBaySource::AvmBaySource(const camera::Rig& rig) : db_(perception::TemplateDatabase::generate()) {
  surround::AvmOptions opt;
  opt.geometry = surround::lot_avm_geometry(rig);
  lut_ = surround::build_avm_lut(rig, opt);
  frame_.width = opt.geometry.width();
  frame_.height = opt.geometry.height();
  frame_.px_per_m = opt.geometry.ppm;
  frame_.center = opt.geometry.center;
  detector_ = std::make_unique<perception::SlotDetector>(
      perception::scaled_slot_options(rig.vehicle.length, rig.vehicle.width), &db_);
}

cv::Mat AvmBaySource::avm(const std::map<std::string, cv::Mat>& cameras) const {
  std::vector<cv::Mat> src;
  for (const auto& s : lut_.header().sources) {
    auto it = cameras.find(s.name);
    if (it == cameras.end()) throw InputError("AVM look: camera '" + s.name + "' missing");
    src.push_back(it->second);
  }
  return lut_.apply(src);
}

std::vector<SlotSighting> AvmBaySource::look(const std::map<std::string, cv::Mat>& cameras) {
  ++looks_;
  const perception::SlotDetection det = detector_->detect(avm(cameras), frame_);
  std::vector<SlotSighting> out;
  for (const perception::Slot& slot : det.slots) {
    SlotSighting s;
    if (!motion::parse_bay_type(perception::slot_type_name(slot.type), &s.type)) continue;
    s.corners = slot.corners_m;
    s.occupied = slot.occupied;
    out.push_back(s);
  }
  return out;
}

BaySource::InsideLook AvmBaySource::look_inside(const std::map<std::string, cv::Mat>& cameras,
                                                const SlotSighting& bay) {
  const cv::Mat image = avm(cameras);
  const auto type = perception::slot_type_from_name(motion::bay_type_name(bay.type))
                        .value_or(perception::SlotType::kPerpendicular);
  const perception::SlotDetection det = detector_->detect(image, frame_);
  return {detector_->measure_back(image, frame_, det, bay.corners, type),
          detector_->measure_axis(frame_, det, bay.corners, type)};
}

}  // namespace valet::mission
