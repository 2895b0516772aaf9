// Surround view speed: the LUT against (i) projecting every AVM pixel through the camera models
// each frame and (ii) the OpenCV chain public surround-view code uses (fisheye undistortion remap
// and warpPerspective per camera, then a weighted blend). One core unless the name says threads.
// Rig: data/rigs/passenger.yaml (four 1280x960 fisheyes), AVM 600x600 (10 m at 60 px/m).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <memory>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "valet/camera/models.h"
#include "valet/camera/rig.h"
#include "valet/surround/ground_odometry.h"
#include "valet/surround/lut.h"
#include "valet/surround/views.h"

namespace {

using namespace valet;
using surround::Lut;

struct Fixture {
  camera::Rig rig;
  surround::AvmOptions opt;
  Lut avm, roi, cube_gray;
  std::vector<cv::Mat> bgr, gray;

  Fixture() {
    cv::setNumThreads(1);
    rig = camera::load_rig(std::string(VALET_SOURCE_DIR) + "/data/rigs/passenger.yaml");
    opt.geometry = surround::default_avm_geometry(rig);
    avm = surround::build_avm_lut(rig, opt);
    roi = surround::build_roi_lut(rig, opt, surround::side_strip_rois(rig, opt.geometry));
    cube_gray = surround::build_cubemap_lut(rig, "front", 320);
    cv::RNG rng(1);
    for (const auto& s : avm.header().sources) {
      cv::Mat m(s.height, s.width, CV_8UC3);
      rng.fill(m, cv::RNG::UNIFORM, 0, 256);
      cv::GaussianBlur(m, m, cv::Size(5, 5), 2.0);  // image-like, not pure noise
      bgr.push_back(m);
      cv::Mat g;
      cv::cvtColor(m, g, cv::COLOR_BGR2GRAY);
      gray.push_back(g);
    }
  }
};

// On a shared machine the fastest of several repetitions is the figure least disturbed by
// other processes; run with --benchmark_repetitions=N to get it as "_min".
double min_of(const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); }

Fixture& fixture() {
  static Fixture f;  // built once per process, shared by the benchmarks
  return f;
}

void BM_LutApply(benchmark::State& state) {
  Fixture& f = fixture();
  cv::Mat out;
  for (auto _ : state) {
    f.avm.apply(f.bgr, &out);
    benchmark::DoNotOptimize(out.data);
  }
  state.counters["entries"] = double(f.avm.size());
}
BENCHMARK(BM_LutApply)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

void BM_LutApplyGray(benchmark::State& state) {
  Fixture& f = fixture();
  cv::Mat out;
  for (auto _ : state) {
    f.avm.apply(f.gray, &out);
    benchmark::DoNotOptimize(out.data);
  }
}
BENCHMARK(BM_LutApplyGray)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

void BM_LutApplyGains(benchmark::State& state) {
  Fixture& f = fixture();
  surround::ApplyOptions o;
  o.gains = surround::estimate_gains(f.avm, f.bgr);
  o.gains[0] *= 1.1;
  cv::Mat out;
  for (auto _ : state) {
    f.avm.apply(f.bgr, &out, o);
    benchmark::DoNotOptimize(out.data);
  }
}
BENCHMARK(BM_LutApplyGains)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

void BM_LutApplyThreads(benchmark::State& state) {
  Fixture& f = fixture();
  surround::ApplyOptions o;
  o.parallel = true;
  cv::Mat out;
  for (auto _ : state) {
    f.avm.apply(f.bgr, &out, o);
    benchmark::DoNotOptimize(out.data);
  }
}
BENCHMARK(BM_LutApplyThreads)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

void BM_RoiSideStrips(benchmark::State& state) {
  Fixture& f = fixture();
  surround::ApplyOptions o;
  o.clear = false;  // a detector reads only the strips
  cv::Mat out;
  for (auto _ : state) {
    f.roi.apply(f.gray, &out, o);
    benchmark::DoNotOptimize(out.data);
  }
  state.counters["entries"] = double(f.roi.size());
}
BENCHMARK(BM_RoiSideStrips)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

void BM_CubemapFrontGray(benchmark::State& state) {
  Fixture& f = fixture();
  const std::vector<cv::Mat> src{f.gray[0]};
  cv::Mat out;
  for (auto _ : state) {
    f.cube_gray.apply(src, &out);
    benchmark::DoNotOptimize(out.data);
  }
  state.counters["face"] = 320;
}
BENCHMARK(BM_CubemapFrontGray)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

void BM_CubemapFrontBgr(benchmark::State& state) {
  Fixture& f = fixture();
  const std::vector<cv::Mat> src{f.bgr[0]};
  cv::Mat out;
  for (auto _ : state) {
    f.cube_gray.apply(src, &out);
    benchmark::DoNotOptimize(out.data);
  }
}
BENCHMARK(BM_CubemapFrontBgr)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

// (i) No table: every AVM pixel through the camera models (the same geometry and weights the
// table stores), float bilinear, blend.
void BM_ProjectEveryPixel(benchmark::State& state) {
  Fixture& f = fixture();
  const surround::AvmSampler sampler(f.rig, f.opt);
  const surround::AvmGeometry& g = f.opt.geometry;
  cv::Mat out(g.height(), g.width(), CV_8UC3);
  std::array<surround::AvmSample, surround::kMaxContributors> s;
  for (auto _ : state) {
    out.setTo(cv::Scalar::all(0));
    for (int y = 0; y < g.height(); ++y) {
      cv::Vec3b* row = out.ptr<cv::Vec3b>(y);
      for (int x = 0; x < g.width(); ++x) {
        const int n = sampler.sample(g.to_ground(Eigen::Vector2d(x, y)), &s);
        float acc[3] = {0, 0, 0};
        for (int k = 0; k < n; ++k) {
          const cv::Mat& img = f.bgr[std::size_t(s[k].camera)];
          const int x0 = std::min(int(s[k].pixel.x()), img.cols - 2);
          const int y0 = std::min(int(s[k].pixel.y()), img.rows - 2);
          const float ax = float(s[k].pixel.x()) - x0, ay = float(s[k].pixel.y()) - y0;
          const cv::Vec3b* r0 = img.ptr<cv::Vec3b>(y0) + x0;
          const cv::Vec3b* r1 = img.ptr<cv::Vec3b>(y0 + 1) + x0;
          for (int c = 0; c < 3; ++c) {
            const float v = (1 - ay) * ((1 - ax) * r0[0][c] + ax * r0[1][c]) +
                            ay * ((1 - ax) * r1[0][c] + ax * r1[1][c]);
            acc[c] += float(s[k].weight) * v;
          }
        }
        for (int c = 0; c < 3; ++c) row[x][c] = cv::saturate_cast<std::uint8_t>(acc[c]);
      }
    }
    benchmark::DoNotOptimize(out.data);
  }
}
BENCHMARK(BM_ProjectEveryPixel)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

// (ii) The OpenCV chain of public surround-view code: per camera a precomputed fisheye
// undistortion map (cv::fisheye::initUndistortRectifyMap, fixed-point CV_16SC2) applied with
// remap, warpPerspective of the undistorted image onto the AVM, then a weighted blend with
// per-camera float weight masks.
struct OpenCvChain {
  std::vector<cv::Mat> map1, map2, H, weight3;
  cv::Size avm_size;

  explicit OpenCvChain(const Fixture& f) {
    const surround::AvmGeometry& g = f.opt.geometry;
    avm_size = cv::Size(g.width(), g.height());
    // AVM pixel ← vehicle ground (x, y, 1).
    Eigen::Matrix3d B;
    B << 0, -g.ppm, 0.5 * g.width() + g.ppm * g.center.y(), -g.ppm, 0,
        0.5 * g.height() + g.ppm * g.center.x(), 0, 0, 1;
    const surround::AvmSampler sampler(f.rig, f.opt);
    std::vector<cv::Mat> w(f.avm.header().sources.size());
    for (auto& m : w) m = cv::Mat::zeros(avm_size, CV_32F);
    std::array<surround::AvmSample, surround::kMaxContributors> s;
    for (int y = 0; y < g.height(); ++y) {
      for (int x = 0; x < g.width(); ++x) {
        const int n = sampler.sample(g.to_ground(Eigen::Vector2d(x, y)), &s);
        for (int k = 0; k < n; ++k)
          w[std::size_t(s[k].camera)].at<float>(y, x) = float(s[k].weight);
      }
    }
    for (std::size_t c = 0; c < f.avm.header().sources.size(); ++c) {
      const camera::RigCamera& rc = f.rig.camera(f.avm.header().sources[c].name);
      const auto& kb = dynamic_cast<const camera::KannalaBrandtCamera&>(*rc.model).params();
      const cv::Matx33d K(kb.fx, 0, kb.cx, 0, kb.fy, kb.cy, 0, 0, 1);
      const cv::Vec4d D(kb.k1, kb.k2, kb.k3, kb.k4);
      // The undistorted view keeps about ±65° at half the focal length, as such code does.
      const cv::Matx33d Kn(kb.fx * 0.5, 0, kb.cx, 0, kb.fy * 0.5, kb.cy, 0, 0, 1);
      cv::Mat m1, m2;
      cv::fisheye::initUndistortRectifyMap(K, D, cv::Matx33d::eye(), Kn,
                                           cv::Size(rc.model->width(), rc.model->height()),
                                           CV_16SC2, m1, m2);
      map1.push_back(m1);
      map2.push_back(m2);
      // Undistorted pixel → normalized → ground → AVM pixel.
      const valet::geometry::SE3 T = rc.T_vehicle_camera.inverse();
      Eigen::Matrix3d Hg;
      Hg << T.rotation().col(0), T.rotation().col(1), T.translation();
      Eigen::Matrix3d Kne;
      Kne << Kn(0, 0), 0, Kn(0, 2), 0, Kn(1, 1), Kn(1, 2), 0, 0, 1;
      const Eigen::Matrix3d Ha = B * Hg.inverse() * Kne.inverse();
      cv::Mat Hm(3, 3, CV_64F);
      for (int i = 0; i < 9; ++i) Hm.at<double>(i / 3, i % 3) = Ha(i / 3, i % 3);
      H.push_back(Hm);
      cv::Mat w3;
      cv::merge(std::vector<cv::Mat>{w[c], w[c], w[c]}, w3);
      weight3.push_back(w3);
    }
  }

  void run(const std::vector<cv::Mat>& src, cv::Mat* out, cv::Mat* und, cv::Mat* warped,
           cv::Mat* wf, cv::Mat* acc) const {
    acc->create(avm_size, CV_32FC3);
    acc->setTo(cv::Scalar::all(0));
    for (std::size_t c = 0; c < src.size(); ++c) {
      cv::remap(src[c], *und, map1[c], map2[c], cv::INTER_LINEAR);
      cv::warpPerspective(*und, *warped, H[c], avm_size, cv::INTER_LINEAR);
      warped->convertTo(*wf, CV_32FC3);
      cv::accumulateProduct(*wf, weight3[c], *acc);
    }
    acc->convertTo(*out, CV_8UC3);
  }
};

void BM_OpenCvChain(benchmark::State& state) {
  Fixture& f = fixture();
  const OpenCvChain chain(f);
  cv::Mat out, und, warped, wf, acc;
  for (auto _ : state) {
    chain.run(f.bgr, &out, &und, &warped, &wf, &acc);
    benchmark::DoNotOptimize(out.data);
  }
}
BENCHMARK(BM_OpenCvChain)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->ComputeStatistics("min", min_of);

void BM_BuildAvmLut(benchmark::State& state) {
  Fixture& f = fixture();
  for (auto _ : state) {
    Lut l = surround::build_avm_lut(f.rig, f.opt);
    benchmark::DoNotOptimize(l.size());
  }
}
BENCHMARK(BM_BuildAvmLut)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

// Ground odometry on the passenger AVM (600x600, its real coverage mask): one frame's corners,
// flow both ways and RANSAC. The frames are a textured floor slid 8 cm and 0.5° per frame.
void BM_GroundOdometry(benchmark::State& state) {
  Fixture& f = fixture();
  const cv::Mat coverage = surround::ground_coverage(f.avm);
  cv::Mat floor(1400, 1400, CV_8U);
  cv::RNG(3).fill(floor, cv::RNG::NORMAL, 128, 40);
  cv::GaussianBlur(floor, floor, cv::Size(0, 0), 1.5);
  std::vector<cv::Mat> frames;
  for (int i = 0; i < 32; ++i) {
    cv::Mat rot = cv::getRotationMatrix2D(cv::Point2f(700, 700 + 4.8f * i), 0.5 * i, 1.0);
    rot.at<double>(1, 2) -= 4.8 * i + 400;  // 8 cm per frame at 60 px/m, up the image
    rot.at<double>(0, 2) -= 400;
    cv::Mat a;
    cv::warpAffine(floor, a, rot, cv::Size(600, 600));
    frames.push_back(a);
  }
  surround::GroundOdometry odo(f.opt.geometry, coverage);
  std::size_t i = 0;
  for (auto _ : state) {
    const surround::GroundMotion m = odo.add(frames[i++ % frames.size()]);
    benchmark::DoNotOptimize(m.inliers);
  }
}
BENCHMARK(BM_GroundOdometry)->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);

}  // namespace

BENCHMARK_MAIN();
