// `valet odometry`: the vehicle's planar motion from consecutive AVM images (ground odometry,
// docs/surround.md), written as a trajectory and evaluated against the recording's truth.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "avm_source.h"
#include "commands.h"
#include "cpu_time.h"
#include "valet/common/error.h"
#include "valet/common/progress.h"
#include "valet/io/recording.h"
#include "valet/slam/trajectory_eval.h"
#include "valet/surround/ground_odometry.h"

namespace valet::cli {
namespace {

namespace fs = std::filesystem;
using geometry::SE3;

struct OdometryArgs {
  std::string recording, out;
  int max_frames = 0;
  double avm_scale = 1.0;
};

void run_odometry(const OdometryArgs& a) {
  if (!(a.avm_scale >= 0.5 && a.avm_scale <= 3.0)) {
    throw InputError("--avm-scale: " + std::to_string(a.avm_scale) + " out of range [0.5, 3]");
  }
  io::RecordingReader rec(a.recording);
  cv::setNumThreads(1);
  AvmSource avm = make_avm(rec.rig(), a.avm_scale);
  surround::AvmOdometry odo(avm.geometry, std::move(avm.lut));
  fs::create_directories(a.out);
  const int n = a.max_frames > 0 ? std::min(a.max_frames, rec.frame_count()) : rec.frame_count();
  std::vector<slam::StampedPose> est;
  std::ostringstream csv;
  csv << "# index,timestamp,ok,tracked,inliers,rms_m,dx_m,dy_m,dtheta_deg,cpu_ms\n";
  std::vector<double> ms;
  int failed = 0;
  Progress progress("odometry", n);
  for (int i = 0; i < n; ++i) {
    const io::FrameSet f = rec.frame(i);
    const double t0 = thread_cpu_ms();
    if (!odo.add(f.images, f.index)) ++failed;
    ms.push_back(thread_cpu_ms() - t0);
    const surround::GroundMotion& m = odo.last_motion();
    est.push_back({f.timestamp, geometry::se3_from_se2(odo.odometry().pose())});
    csv << fmt::format("{},{:.6f},{},{},{},{:.4f},{:.4f},{:.4f},{:.3f},{:.2f}\n", f.index,
                       f.timestamp, int(m.ok), m.tracked, m.inliers, m.rms_m, m.T_prev_cur.x(),
                       m.T_prev_cur.y(), m.T_prev_cur.theta() * 180 / M_PI, ms.back());
    progress.tick();
  }
  progress.done();
  const fs::path out(a.out);
  slam::write_tum(est, (out / "odometry.tum").string());
  {
    std::ofstream c(out / "odometry.csv");
    if (!c) throw InputError((out / "odometry.csv").string() + ": cannot write");
    c << csv.str();
  }
  std::sort(ms.begin(), ms.end());
  nlohmann::json summary;
  summary["frames"] = n;
  summary["failed"] = failed;
  summary["avm"] = avm.geometry.describe();
  summary["cpu_ms_per_frame_median"] = ms.empty() ? 0.0 : ms[ms.size() / 2];
  std::printf(
      "odometry: %d frames, %d without a motion, median %.1f ms per frame (AVM + odometry)\n", n,
      failed, ms.empty() ? 0.0 : ms[ms.size() / 2]);
  if (rec.has_ground_truth() && est.size() >= 3) {
    std::vector<slam::StampedPose> gt;
    for (const auto& p : rec.trajectory()) gt.push_back({p.t, p.pose});
    const auto e = slam::evaluate_trajectory(est, gt, slam::Alignment::kSE3);
    summary["eval_se3"] = {
        {"path_length_m", e.path_length},     {"ate_rmse", e.ate_rmse},
        {"ate_percent", e.ate_percent},       {"ate_max", e.ate_max},
        {"rpe_trans_rmse", e.rpe_trans_rmse}, {"rpe_rot_rmse_deg", e.rpe_rot_rmse_deg}};
    // Dead-reckoning drift at the end: what a loop closure has to take out.
    const SE3 g0 = gt.front().T_world_body, g1 = gt[est.size() - 1].T_world_body;
    const SE3 truth = g0.inverse() * g1;
    const double end_err = (truth.translation() - est.back().T_world_body.translation()).norm();
    summary["end_error_m"] = end_err;
    std::printf("odometry: ATE %.3f m (%.2f %% of %.1f m, se3-aligned), end point off by %.3f m\n",
                e.ate_rmse, e.ate_percent, e.path_length, end_err);
  }
  std::ofstream(out / "summary.json") << summary.dump(1) << '\n';
}

}  // namespace

void register_odometry(CLI::App& app) {
  auto a = std::make_shared<OdometryArgs>();
  CLI::App* s =
      app.add_subcommand("odometry", "the vehicle's motion from the AVM's ground texture");
  s->add_option("--recording", a->recording, "recording folder")->required();
  s->add_option("--out", a->out, "output folder")->required();
  s->add_option("--max-frames", a->max_frames, "stop after this many frames (0: all)");
  s->add_option("--avm-scale", a->avm_scale, "widen the rig's default AVM by this factor")
      ->capture_default_str();
  s->callback([a]() { run_odometry(*a); });
}

}  // namespace valet::cli
