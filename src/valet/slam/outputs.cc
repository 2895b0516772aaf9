#include "valet/slam/outputs.h"

#include <algorithm>
#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "valet/common/error.h"

namespace valet::slam {

std::string keyframe_graph_json(const Map& map, bool metric) {
  nlohmann::json j;
  j["metric"] = metric;
  j["points"] = map.num_points();
  nlohmann::json kfs = nlohmann::json::array();
  for (const auto& [id, kf] : map.keyframes()) {
    const SE3 T_wc = kf->T_cw.inverse();
    const auto& q = T_wc.quaternion();
    nlohmann::json k;
    k["id"] = id;
    k["frame"] = kf->frame_index;
    k["t"] = kf->timestamp;
    k["position"] = {T_wc.translation().x(), T_wc.translation().y(), T_wc.translation().z()};
    k["quaternion_xyzw"] = {q.x(), q.y(), q.z(), q.w()};
    k["parent"] = kf->parent;
    nlohmann::json cov = nlohmann::json::array();
    for (const auto& [o, w] : kf->covisibility) cov.push_back({{"id", o}, {"weight", w}});
    k["covisibility"] = cov;
    k["loop_edges"] = std::vector<int64_t>(kf->loop_edges.begin(), kf->loop_edges.end());
    kfs.push_back(k);
  }
  j["keyframes"] = kfs;
  return j.dump(1);
}

void write_points_ply(const Map& map, const std::filesystem::path& path) {
  std::ofstream out(path);
  if (!out) throw InputError(path.string() + ": cannot write");
  out << "ply\nformat ascii 1.0\nelement vertex " << map.num_points()
      << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar observations\n"
         "end_header\n";
  std::vector<int64_t> ids;
  for (const auto& [id, p] : map.points()) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  for (int64_t id : ids) {
    const MapPoint* p = map.point(id);
    out << p->position.x() << ' ' << p->position.y() << ' ' << p->position.z() << ' '
        << std::min<std::size_t>(255, p->observations.size()) << '\n';
  }
}

std::string loop_events_json(const std::vector<LoopEvent>& loops, const Map& map) {
  nlohmann::json j = nlohmann::json::array();
  for (const LoopEvent& e : loops) {
    const KeyFrame* lk = map.keyframe(e.loop_keyframe);
    j.push_back({{"frame", e.frame_index},
                 {"keyframe", e.keyframe},
                 {"loop_keyframe", e.loop_keyframe},
                 {"loop_frame", lk ? lk->frame_index : -1},
                 {"matches", e.inliers},
                 {"sim3_scale", e.scale},
                 {"corrected", e.corrected}});
  }
  return j.dump(1);
}

cv::Mat draw_top_view(const Map& map, const std::vector<StampedPose>& frames,
                      const Eigen::Vector3d& up_in, int size) {
  const Eigen::Vector3d up = up_in.normalized();
  // Axes in the plane: the first keyframe's forward direction and its left.
  Eigen::Vector3d fwd = Eigen::Vector3d::UnitZ();
  if (!map.keyframes().empty()) {
    fwd = map.keyframes().begin()->second->T_cw.rotation().transpose() * Eigen::Vector3d::UnitZ();
  }
  Eigen::Vector3d e1 = (fwd - fwd.dot(up) * up);
  if (e1.norm() < 1e-6) e1 = up.unitOrthogonal();
  e1.normalize();
  const Eigen::Vector3d e2 = up.cross(e1);
  auto plane = [&](const Eigen::Vector3d& X) { return Eigen::Vector2d(e1.dot(X), e2.dot(X)); };
  std::vector<Eigen::Vector2d> all;
  for (const auto& [id, kf] : map.keyframes()) all.push_back(plane(kf->center()));
  for (const auto& f : frames) all.push_back(plane(f.T_world_body.translation()));
  Eigen::Vector2d lo(-1, -1), hi(1, 1);
  if (!all.empty()) {
    lo = hi = all.front();
    for (const auto& p : all) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
  }
  const Eigen::Vector2d span = (hi - lo).cwiseMax(Eigen::Vector2d(1e-3, 1e-3));
  const Eigen::Vector2d mid = 0.5 * (lo + hi);
  const double ppu = 0.8 * size / std::max(span.x(), span.y());
  // Image up = forward (e1), image right = right (-e2).
  auto px = [&](const Eigen::Vector2d& p) {
    return cv::Point(static_cast<int>(size / 2 - (p.y() - mid.y()) * ppu),
                     static_cast<int>(size / 2 - (p.x() - mid.x()) * ppu));
  };
  cv::Mat img(size, size, CV_8UC3, cv::Scalar(255, 255, 255));
  for (const auto& [id, p] : map.points()) {
    const cv::Point q = px(plane(p->position));
    if (q.x >= 0 && q.y >= 0 && q.x < size && q.y < size) img.at<cv::Vec3b>(q) = {150, 150, 150};
  }
  for (std::size_t i = 1; i < frames.size(); ++i) {
    cv::line(img, px(plane(frames[i - 1].T_world_body.translation())),
             px(plane(frames[i].T_world_body.translation())), cv::Scalar(60, 170, 60), 1,
             cv::LINE_AA);
  }
  const KeyFrame* prev = nullptr;
  for (const auto& [id, kf] : map.keyframes()) {
    if (prev)
      cv::line(img, px(plane(prev->center())), px(plane(kf->center())), cv::Scalar(200, 90, 30), 1,
               cv::LINE_AA);
    cv::circle(img, px(plane(kf->center())), 2, cv::Scalar(200, 90, 30), cv::FILLED);
    for (int64_t l : kf->loop_edges) {
      if (const KeyFrame* o = map.keyframe(l)) {
        cv::line(img, px(plane(kf->center())), px(plane(o->center())), cv::Scalar(0, 0, 230), 2);
      }
    }
    prev = kf.get();
  }
  cv::putText(img, "points grey, keyframes blue, frames green, loops red", {10, size - 12},
              cv::FONT_HERSHEY_SIMPLEX, 0.5, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  return img;
}

}  // namespace valet::slam
