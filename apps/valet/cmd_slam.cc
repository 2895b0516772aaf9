// `valet slam`: CubemapSLAM-style mapping / localization on a recording's front camera, and
// `valet eval traj`: trajectory errors against ground truth. Formats: docs/slam.md.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "avm_source.h"
#include "commands.h"
#include "cpu_time.h"
#include "eval_common.h"
#include "valet/common/error.h"
#include "valet/common/log.h"
#include "valet/common/progress.h"
#include "valet/io/recording.h"
#include "valet/slam/map_io.h"
#include "valet/slam/outputs.h"
#include "valet/slam/scale.h"
#include "valet/slam/system.h"
#include "valet/slam/trajectory_eval.h"
#include "valet/surround/ground_odometry.h"
#include "valet/surround/views.h"

namespace valet::cli {
namespace {

namespace fs = std::filesystem;
using geometry::SE3;
using geometry::Sim3;

struct SlamArgs {
  std::string recording, out, map_in, map_out, camera = "front";
  bool localize_only = false, timing = false, no_floor_scale = false, deterministic = false,
       no_floor_prior = false, no_odometry = false;
  int face_size = 256, max_frames = 0, features = 1500;
  std::vector<int> scale_frames;  // two frame indices
  double scale_distance = 0;      // metres between them
  std::vector<int> blackout;      // first, last frame replaced by black images
  uint32_t seed = 1;
};

struct EvalTrajArgs {
  std::string est, gt, align = "sim3", json, errors;
  double rpe_delta = 1.0, max_dt = 0.02;
};

std::string geometry_name(int face) { return "cubemap " + std::to_string(face); }

void write_text(const fs::path& p, const std::string& s) {
  std::ofstream out(p);
  if (!out) throw InputError(p.string() + ": cannot write");
  out << s << '\n';
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5))];
}

nlohmann::json errors_json(const slam::TrajectoryErrors& e) {
  return {{"matched", e.matched},
          {"path_length_m", e.path_length},
          {"ate_rmse", e.ate_rmse},
          {"ate_max", e.ate_max},
          {"ate_percent", e.ate_percent},
          {"rpe_trans_rmse", e.rpe_trans_rmse},
          {"rpe_rot_rmse_deg", e.rpe_rot_rmse_deg},
          {"scale", e.scale},
          {"scale_error_percent", e.scale_error_percent}};
}

void run_slam(const SlamArgs& a) {
  io::RecordingReader rec(a.recording);
  const camera::Rig& rig = rec.rig();
  const camera::RigCamera& cam = rig.camera(a.camera);
  if (a.face_size < 64 || a.face_size > 2048) {
    throw InputError("--face-size: " + std::to_string(a.face_size) + " out of range [64, 2048]");
  }
  if (!a.scale_frames.empty() && (a.scale_frames.size() != 2 || !(a.scale_distance > 0))) {
    throw InputError("--scale-frames needs two frame indices and --scale-distance a length > 0");
  }
  if (!a.blackout.empty() && a.blackout.size() != 2) {
    throw InputError("--blackout needs two frame indices FIRST LAST");
  }
  fs::create_directories(a.out);
  // One core, like the target's figure (and OpenCV's own threads would escape the CPU clock).
  cv::setNumThreads(1);

  // The surround module's LUT turns the front fisheye into the five-face cubemap; SLAM works on
  // the same layout's bearings (masked by the fisheye's field of view and the car's own body).
  const surround::Lut lut = surround::build_cubemap_lut(rig, a.camera, a.face_size);
  auto geometry = slam::rig_cubemap_geometry(rig, a.camera, a.face_size);
  slam::SlamOptions opt;
  opt.localize_only = a.localize_only;
  opt.deterministic = a.deterministic;
  // The floor prior holds the camera at its (unknown-scale) height above the floor it sees.
  if (!a.no_floor_prior) {
    opt.up_in_camera = cam.T_vehicle_camera.rotation().transpose() * Eigen::Vector3d::UnitZ();
  }
  opt.extractor.num_features = a.features;
  opt.seed = a.seed;
  // Ground odometry from the AVM of all the rig's cameras: metric motion between frames.
  std::optional<surround::AvmOdometry> odometry;
  if (!a.no_odometry) {
    AvmSource avm = make_avm(rig);
    // A recording without every AVM camera (e.g. the front camera alone) runs without it.
    std::string missing;
    for (const auto& s : avm.lut.header().sources) {
      const auto& names = rec.camera_names();
      if (std::find(names.begin(), names.end(), s.name) == names.end()) missing = s.name;
    }
    if (missing.empty()) {
      odometry.emplace(avm.geometry, std::move(avm.lut));
      opt.T_vehicle_camera = cam.T_vehicle_camera;
    } else {
      spdlog::warn(
          "slam: the recording has no '{}' camera: no ground odometry (front camera "
          "only, scale from the floor)",
          missing);
    }
  }
  slam::Slam slam(geometry, opt);
  slam::MapMetadata meta;
  meta.geometry = geometry_name(a.face_size);
  meta.source = rig.name + "/" + a.camera + " from " + a.recording;
  if (!a.map_in.empty()) {
    slam::MapMetadata in_meta;
    slam::Map m = slam::load_map(a.map_in, &in_meta);
    if (in_meta.geometry != meta.geometry) {
      throw InputError(a.map_in + ": map was built on '" + in_meta.geometry + "', this run uses '" +
                       meta.geometry + "' (pass --face-size to match)");
    }
    meta.metric = in_meta.metric;
    meta.scale = in_meta.scale;
    if (odometry && !meta.metric) {
      throw InputError(a.map_in +
                       ": map has no metric scale, so odometry cannot be used with "
                       "it (pass --no-odometry)");
    }
    slam.set_map(std::move(m));
    spdlog::info("slam: loaded {} keyframes, {} points from {}", slam.map().num_keyframes(),
                 slam.map().num_points(), a.map_in);
  } else if (a.localize_only) {
    throw InputError("--localize-only needs a map (--map-in)");
  }

  const int n = a.max_frames > 0 ? std::min(a.max_frames, rec.frame_count()) : rec.frame_count();
  struct FrameLog {
    int index;
    double t;
    slam::FrameResult r;
    SE3 T_c_ref;  // pose relative to the reference keyframe (follows loop corrections)
    double ms;
  };
  std::vector<FrameLog> log;
  std::vector<double> track_ms, odometry_ms;
  int lost = 0, relocalized = 0, first_tracked = -1, odometry_failed = 0, odometry_only = 0;
  Progress progress("slam", n);
  for (int i = 0; i < n; ++i) {
    const io::FrameSet fs_ = rec.frame(i);
    auto it = fs_.images.find(a.camera);
    if (it == fs_.images.end()) {
      throw InputError(a.recording + ": frame " + std::to_string(i) + ": no '" + a.camera +
                       "' image");
    }
    cv::Mat grey;
    cv::cvtColor(it->second, grey, cv::COLOR_BGR2GRAY);
    if (a.blackout.size() == 2 && fs_.index >= a.blackout[0] && fs_.index <= a.blackout[1]) {
      grey.setTo(0);
    }
    const cv::Mat src[1] = {grey};
    const cv::Mat cube = lut.apply(std::span<const cv::Mat>(src, 1));
    std::optional<SE3> odo_pose;
    if (odometry) {
      const double t_odo = thread_cpu_ms();
      const auto pose = odometry->add(fs_.images, fs_.index);
      odometry_ms.push_back(thread_cpu_ms() - t_odo);
      if (pose) {
        odo_pose = geometry::se3_from_se2(*pose);
      } else {
        ++odometry_failed;
      }
    }
    // Thread CPU time: on a shared machine wall time measures the neighbours.
    const double t0 = thread_cpu_ms();
    const slam::FrameResult r = slam.track_image(cube, fs_.timestamp, fs_.index, odo_pose);
    const double ms = thread_cpu_ms() - t0;
    track_ms.push_back(ms);
    FrameLog fl{fs_.index, fs_.timestamp, r, SE3(), ms};
    if (r.state == slam::TrackState::kTracking) {
      if (first_tracked < 0) first_tracked = i;
      if (auto T_ref = slam.keyframe_pose(r.reference_keyframe))
        fl.T_c_ref = r.T_cw * T_ref->inverse();
    } else if (first_tracked >= 0) {
      ++lost;
    }
    relocalized += r.relocalized;
    odometry_only += r.odometry_only;
    if (r.loop_closed) spdlog::info("slam: loop closed at frame {}", fs_.index);
    log.push_back(fl);
    progress.tick();
  }
  progress.done();
  slam.wait_for_mapping();
  if (!a.localize_only && slam.map().num_keyframes() > 2) slam.global_ba(15);

  // Metric scale: a known distance between two frames wins; else the floor under the camera.
  nlohmann::json scale_info;
  auto frame_pose = [&](const FrameLog& f) -> std::optional<SE3> {
    if (f.r.state != slam::TrackState::kTracking) return std::nullopt;
    if (auto T_ref = slam.keyframe_pose(f.r.reference_keyframe)) return f.T_c_ref * *T_ref;
    return std::nullopt;
  };
  if (!a.localize_only && !meta.metric && slam.map().metric_from_odometry()) {
    // Metric since initialization: the two-view baseline was the odometry's.
    meta.metric = true;
    meta.scale = 1.0;
    scale_info = {{"method", "ground odometry"}, {"scale", 1.0}};
  } else if (!a.localize_only && !meta.metric) {
    double s = 0;
    if (a.scale_frames.size() == 2) {
      std::optional<SE3> p1, p2;
      for (const FrameLog& f : log) {
        if (f.index == a.scale_frames[0]) p1 = frame_pose(f);
        if (f.index == a.scale_frames[1]) p2 = frame_pose(f);
      }
      if (!p1 || !p2) throw InputError("--scale-frames: a frame was not tracked");
      if (auto v = slam::scale_from_distance(*p1, *p2, a.scale_distance)) {
        s = *v;
        scale_info = {{"method", "distance"}, {"scale", s}};
      }
    } else if (!a.no_floor_scale) {
      slam::FloorScaleOptions fo;
      fo.camera_height = cam.T_vehicle_camera.translation().z();
      fo.up_in_camera = cam.T_vehicle_camera.rotation().transpose() * Eigen::Vector3d::UnitZ();
      if (auto fsc = slam::scale_from_floor(slam.map(), fo)) {
        s = fsc->scale;
        scale_info = {{"method", "floor"},
                      {"scale", s},
                      {"inliers", fsc->inliers},
                      {"candidates", fsc->candidates},
                      {"camera_height_m", fo.camera_height}};
      } else {
        scale_info = {{"method", "none"}, {"reason", "no floor plane found"}};
      }
    }
    if (s > 0) {
      slam.apply_scale(s);
      meta.metric = true;
      meta.scale = s;
      for (FrameLog& f : log) f.T_c_ref = SE3(f.T_c_ref.quaternion(), f.T_c_ref.translation() * s);
    }
  }

  // Trajectories (camera poses in the map frame).
  std::vector<slam::StampedPose> frames, kfs, gt;
  for (const FrameLog& f : log) {
    if (auto T = frame_pose(f)) frames.push_back({f.t, T->inverse()});
  }
  for (const auto& [id, kf] : slam.map().keyframes())
    kfs.push_back({kf->timestamp, kf->T_cw.inverse()});
  const fs::path out(a.out);
  slam::write_tum(frames, (out / "frames.tum").string());
  slam::write_tum(kfs, (out / "keyframes.tum").string());
  write_text(out / "keyframes.json", slam::keyframe_graph_json(slam.map(), meta.metric));
  slam::write_points_ply(slam.map(), out / "map_points.ply");
  write_text(out / "loops.json", slam::loop_events_json(slam.loops(), slam.map()));
  {
    // Per frame: what tracking did, for finding where and why a run went wrong.
    std::ostringstream t;
    t << "# index,timestamp,state,tracked,new_keyframe,reference_keyframe,relocalized,"
         "loop_closed,cpu_ms,odometry_only\n";
    for (const FrameLog& f : log) {
      t << f.index << ',' << fmt::format("{:.6f}", f.t) << ',' << slam::track_state_name(f.r.state)
        << ',' << f.r.tracked << ',' << f.r.new_keyframe << ',' << f.r.reference_keyframe << ','
        << int(f.r.relocalized) << ',' << int(f.r.loop_closed) << ',' << fmt::format("{:.2f}", f.ms)
        << ',' << int(f.r.odometry_only) << '\n';
    }
    write_text(out / "tracking.csv", t.str());
  }
  // Top view on the floor plane: the rig's up direction averaged over the keyframes.
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  const Eigen::Vector3d up_c =
      cam.T_vehicle_camera.rotation().transpose() * Eigen::Vector3d::UnitZ();
  for (const auto& [id, kf] : slam.map().keyframes()) up += kf->T_cw.rotation().transpose() * up_c;
  if (up.norm() < 1e-9) up = -Eigen::Vector3d::UnitY();
  cv::imwrite((out / "topview.png").string(), slam::draw_top_view(slam.map(), frames, up));
  if (!a.map_out.empty()) slam::save_map(slam.map(), meta, a.map_out);

  nlohmann::json summary;
  summary["frames"] = n;
  summary["tracked"] = frames.size();
  summary["first_tracked_frame"] = first_tracked >= 0 ? log[first_tracked].index : -1;
  summary["lost_after_init"] = lost;
  summary["relocalizations"] = relocalized;
  // Frames whose pose came from the ground odometry alone (seen too little to track).
  summary["odometry_only"] = odometry_only;
  summary["keyframes"] = slam.map().num_keyframes();
  summary["points"] = slam.map().num_points();
  summary["loops"] = slam.loops().size();
  summary["metric"] = meta.metric;
  summary["deterministic"] = a.deterministic;
  summary["scale"] = scale_info;
  summary["cpu_ms_per_frame"] = {{"median", percentile(track_ms, 0.5)},
                                 {"p90", percentile(track_ms, 0.9)},
                                 {"max", percentile(track_ms, 1.0)}};
  if (odometry) {
    summary["odometry"] = {{"frames_without_motion", odometry_failed},
                           {"cpu_ms_per_frame_median", percentile(odometry_ms, 0.5)}};
  }
  if (rec.has_ground_truth()) {
    for (int i = 0; i < n; ++i) {
      const auto poses = rec.camera_poses(i);
      auto it = poses.find(a.camera);
      if (it != poses.end()) gt.push_back({rec.entry(i).timestamp, it->second});
    }
    slam::write_tum(gt, (out / ("groundtruth_" + a.camera + ".tum")).string());
    if (frames.size() >= 3) {
      const auto e = slam::evaluate_trajectory(frames, gt, slam::Alignment::kSim3);
      summary["eval_sim3"] = errors_json(e);
      if (meta.metric) {
        const auto e3 = slam::evaluate_trajectory(frames, gt, slam::Alignment::kSE3);
        summary["eval_se3"] = errors_json(e3);
        // The metric estimate's scale against the truth.
        summary["scale_error_percent"] = e.scale_error_percent;
      }
    }
  }
  write_text(out / "summary.json", summary.dump(1));
  std::printf(
      "slam: %d frames, %zu tracked (%d of them on odometry alone; %d lost after init, %d "
      "relocalizations), %zu keyframes, %zu points, %zu loops%s\n",
      n, frames.size(), odometry_only, lost, relocalized, slam.map().num_keyframes(),
      slam.map().num_points(), slam.loops().size(), meta.metric ? ", metric" : "");
  if (summary.contains("eval_sim3")) {
    std::printf("slam: ATE %.3f (%.2f %% of %.1f m, sim3-aligned), scale error %.2f %%\n",
                summary["eval_sim3"]["ate_rmse"].get<double>(),
                summary["eval_sim3"]["ate_percent"].get<double>(),
                summary["eval_sim3"]["path_length_m"].get<double>(),
                summary["eval_sim3"]["scale_error_percent"].get<double>());
  }
  if (a.timing) {
    std::printf(
        "slam: tracking-thread CPU time per frame (extraction + tracking; mapping has "
        "its own thread): median %.1f ms, p90 %.1f ms, max %.1f ms\n",
        percentile(track_ms, 0.5), percentile(track_ms, 0.9), percentile(track_ms, 1.0));
  }
}

void run_eval_traj(const EvalTrajArgs& a) {
  slam::Alignment al;
  if (a.align == "sim3") {
    al = slam::Alignment::kSim3;
  } else if (a.align == "se3") {
    al = slam::Alignment::kSE3;
  } else if (a.align == "none") {
    al = slam::Alignment::kNone;
  } else {
    throw InputError("--align: '" + a.align + "' is not one of se3, sim3, none");
  }
  const auto est = slam::read_tum(a.est);
  const auto gt = slam::read_tum(a.gt);
  const auto e = slam::evaluate_trajectory(est, gt, al, a.rpe_delta, a.max_dt);
  std::printf(
      "poses matched     %d\npath length       %.3f m\nATE RMSE          %.4f (%.3f %% of "
      "the path)\nATE max           %.4f\nRPE trans RMSE    %.4f per %.2f m\nRPE rot RMSE "
      "     %.3f deg\nscale             %.4f (error %.2f %%)\n",
      e.matched, e.path_length, e.ate_rmse, e.ate_percent, e.ate_max, e.rpe_trans_rmse, a.rpe_delta,
      e.rpe_rot_rmse_deg, e.scale, e.scale_error_percent);
  if (!a.json.empty()) write_text(a.json, errors_json(e).dump(1));
  if (!a.errors.empty()) {
    // Per pose, after the alignment: where along the run the error grows.
    std::ostringstream t;
    t << "# timestamp,gt_x,gt_y,gt_z,est_x,est_y,est_z,error_m\n";
    for (const auto& [pe, pg] : slam::associate(est, gt, a.max_dt)) {
      const Eigen::Vector3d g = pg.T_world_body.translation();
      const Eigen::Vector3d x = e.alignment * pe.T_world_body.translation();
      t << fmt::format("{:.6f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f},{:.4f}\n", pe.t, g.x(),
                       g.y(), g.z(), x.x(), x.y(), x.z(), (x - g).norm());
    }
    write_text(a.errors, t.str());
  }
}

}  // namespace

void register_slam(CLI::App& app) {
  auto a = std::make_shared<SlamArgs>();
  CLI::App* s =
      app.add_subcommand("slam", "fisheye visual SLAM (CubemapSLAM style) on a recording");
  s->add_option("--recording", a->recording, "recording folder")->required();
  s->add_option("--out", a->out, "output folder")->required();
  s->add_option("--map-in", a->map_in, "start from this map file");
  s->add_option("--map-out", a->map_out, "save the map here");
  s->add_flag("--localize-only", a->localize_only, "track against --map-in without changing it");
  s->add_flag("--timing", a->timing, "print per-frame tracking times");
  s->add_flag("--deterministic", a->deterministic,
              "tracking waits for the mapping thread at every keyframe (reproducible results)");
  s->add_option("--camera", a->camera, "rig camera to use")->capture_default_str();
  s->add_option("--face-size", a->face_size, "cubemap face size, px")->capture_default_str();
  s->add_option("--features", a->features, "ORB features per frame")->capture_default_str();
  s->add_option("--max-frames", a->max_frames, "stop after this many frames (0: all)");
  s->add_option("--scale-frames", a->scale_frames, "two frame indices a known distance apart")
      ->expected(2);
  s->add_option("--scale-distance", a->scale_distance, "metres between --scale-frames");
  s->add_flag("--no-floor-scale", a->no_floor_scale, "leave the map unscaled without a distance");
  s->add_flag("--no-floor-prior", a->no_floor_prior,
              "no camera-height prior in the bundle adjustments (scale may drift)");
  s->add_flag("--no-odometry", a->no_odometry,
              "front camera only: no ground odometry from the AVM (scale from the floor)");
  s->add_option("--blackout", a->blackout, "frames FIRST LAST replaced by black (tests)")
      ->expected(2);
  s->add_option("--seed", a->seed, "random seed")->capture_default_str();
  s->callback([a]() { run_slam(*a); });

  CLI::App* eval = ensure_eval(app);
  auto e = std::make_shared<EvalTrajArgs>();
  CLI::App* traj =
      eval->add_subcommand("traj", "trajectory errors (ATE, RPE, scale) vs ground truth");
  traj->add_option("--est", e->est, "estimated trajectory, TUM format")->required();
  traj->add_option("--gt", e->gt, "ground-truth trajectory, TUM format")->required();
  traj->add_option("--align", e->align, "se3, sim3 or none")->capture_default_str();
  traj->add_option("--rpe-delta", e->rpe_delta, "RPE segment length, m")->capture_default_str();
  traj->add_option("--max-dt", e->max_dt, "timestamp association tolerance, s")
      ->capture_default_str();
  traj->add_option("--json", e->json, "write the figures as JSON");
  traj->add_option("--errors", e->errors, "write every pose's aligned position and error as CSV");
  traj->callback([e]() { run_eval_traj(*e); });
}

}  // namespace valet::cli
