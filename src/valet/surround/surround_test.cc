// Tests of the surround-view tables on synthetic rigs: geometry, fixed point, files, gains.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include <unistd.h>

#include <opencv2/imgproc.hpp>

#include "valet/camera/models.h"
#include "valet/camera/rig.h"
#include "valet/common/error.h"
#include "valet/surround/lut.h"
#include "valet/surround/views.h"
#include "valet/surround/visibility.h"

namespace valet::surround {
namespace {

namespace fs = std::filesystem;
using camera::Rig;

// Camera → vehicle rotation of a camera looking along `yaw` (rad, from +x towards +y) pitched
// down by `pitch` (rad).
Eigen::Matrix3d look(double yaw, double pitch) {
  const Eigen::Vector3d d(std::cos(yaw), std::sin(yaw), 0.0);
  const Eigen::Vector3d z = std::cos(pitch) * d - std::sin(pitch) * Eigen::Vector3d::UnitZ();
  const Eigen::Vector3d x = d.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R << x, y, z;
  return R;
}

// A passenger-car-like rig built directly (no YAML): four 190° Kannala-Brandt fisheyes.
Rig synthetic_rig(int w = 1280, int h = 960) {
  Rig rig;
  rig.name = "synthetic";
  rig.vehicle.length = 4.7;
  rig.vehicle.width = 1.85;
  rig.vehicle.wheelbase = 2.8;
  rig.vehicle.front_overhang = 0.95;
  rig.vehicle.rear_overhang = 0.95;
  rig.vehicle.track = 1.6;
  rig.vehicle.max_steer = 0.6;
  struct Mount {
    const char* name;
    Eigen::Vector3d t;
    double yaw_deg, pitch_deg;
  };
  const Mount mounts[] = {{"front", {3.7, 0.0, 0.6}, 0, 20},
                          {"rear", {-0.9, 0.0, 0.9}, 180, 30},
                          {"left", {2.0, 0.95, 1.0}, 90, 55},
                          {"right", {2.0, -0.95, 1.0}, -90, 55}};
  for (const Mount& m : mounts) {
    camera::KannalaBrandtParams p;
    p.fx = p.fy = 310.0 * w / 1280.0;
    p.cx = (w - 1) / 2.0 + 2.0;
    p.cy = (h - 1) / 2.0 - 1.5;
    p.k1 = -0.02;
    p.k2 = 0.002;
    camera::RigCamera c;
    c.name = m.name;
    c.model = std::make_shared<camera::KannalaBrandtCamera>(w, h, p, 190.0);
    c.T_vehicle_camera = geometry::SE3(look(m.yaw_deg * M_PI / 180, m.pitch_deg * M_PI / 180), m.t);
    rig.cameras.push_back(c);
  }
  return rig;
}

// Renders what a camera sees of a ground texture tex(x, y) (a smooth function, so point samples
// at pixel centres are what a real pixel would average).
template <typename Tex>
cv::Mat render_ground(const camera::RigCamera& c, Tex tex, int channels = 1) {
  const camera::CameraModel& m = *c.model;
  cv::Mat img(m.height(), m.width(), CV_8UC(channels), cv::Scalar::all(0));
  const Eigen::Matrix3d R = c.T_vehicle_camera.rotation();
  const Eigen::Vector3d t = c.T_vehicle_camera.translation();
  for (int v = 0; v < m.height(); ++v) {
    for (int u = 0; u < m.width(); ++u) {
      Eigen::Vector3d b;
      if (!m.unproject(Eigen::Vector2d(u, v), &b)) continue;
      const Eigen::Vector3d r = R * b;
      if (r.z() > -1e-6) continue;
      const Eigen::Vector3d g = t - t.z() / r.z() * r;
      const double val = std::clamp(tex(g.x(), g.y()), 0.0, 255.0);
      for (int ch = 0; ch < channels; ++ch) {
        img.ptr<std::uint8_t>(v)[u * channels + ch] =
            std::uint8_t(std::lround(val * (1.0 - 0.2 * ch)));
      }
    }
  }
  return img;
}

std::vector<cv::Mat> render_all(const Rig& rig, const Lut& lut, auto tex, int channels = 1) {
  std::vector<cv::Mat> imgs;
  for (const LutSource& s : lut.header().sources) {
    imgs.push_back(render_ground(rig.camera(s.name), tex, channels));
  }
  return imgs;
}

TEST(AvmGeometry, PixelGroundRoundTripAndOrientation) {
  AvmGeometry g;
  g.center = {1.4, 0.0};
  EXPECT_EQ(g.width(), 600);
  EXPECT_EQ(g.height(), 600);
  EXPECT_NEAR((g.to_pixel({1.4, 0.0}) - Eigen::Vector2d(300, 300)).norm(), 0.0, 1e-12);
  // Forward is up, left is image left.
  EXPECT_LT(g.to_pixel({2.4, 0.0}).y(), 300.0);
  EXPECT_LT(g.to_pixel({1.4, 1.0}).x(), 300.0);
  EXPECT_NEAR(g.to_pixel({2.4, 0.0}).y(), 240.0, 1e-12);
  const Eigen::Vector2d p(123.25, 456.5);
  EXPECT_NEAR((g.to_pixel(g.to_ground(p)) - p).norm(), 0.0, 1e-9);
}

// `car` with the ride-on's body and steering.
Rig rideon_sized(Rig car) {
  car.vehicle.length = 1.2;
  car.vehicle.wheelbase = 0.8;
  car.vehicle.front_overhang = 0.22;
  car.vehicle.rear_overhang = 0.18;
  car.vehicle.width = 0.75;
  car.vehicle.max_steer = 25.0 * M_PI / 180.0;
  return car;
}

TEST(AvmGeometry, Defaults) {
  Rig car = synthetic_rig();
  const AvmGeometry g = default_avm_geometry(car);
  EXPECT_EQ(g.width(), 600);
  EXPECT_EQ(g.height(), 600);
  EXPECT_DOUBLE_EQ(g.ppm, 60.0);
  EXPECT_NEAR(g.center.x(), 1.4, 1e-12);  // footprint centre
  const Rig small = rideon_sized(car);
  const AvmGeometry s = default_avm_geometry(small);
  EXPECT_EQ(s.width(), 600);
  EXPECT_EQ(s.height(), 600);
  // Lot scale 0.75 / 1.85; half an aisle of 2 r_min + width plus half a 2.03 m bay: 3.1 m.
  EXPECT_NEAR(s.extent_width, 6.5, 1e-12);
  EXPECT_NEAR(s.center.x(), 0.42, 1e-12);
}

TEST(AvmGeometry, BaySearchReachesIntoTheBaysBesideATurningCircleAisle) {
  Rig car = synthetic_rig();
  car.vehicle.length = 4.7;
  car.vehicle.width = 1.85;
  car.vehicle.wheelbase = 2.8;
  car.vehicle.max_steer = 35.0 * M_PI / 180.0;
  // r_min 4.0 m: half an aisle of 2 r_min + width (4.93 m) plus half a 5 m bay is 7.43 m, so a
  // 15 m view at 40 px/m, where PS2.0's 10 m view ends just past the entrance.
  const AvmGeometry g = lot_avm_geometry(car);
  EXPECT_EQ(g.width(), 600);
  EXPECT_NEAR(g.extent_width, 15.0, 1e-12);
  EXPECT_NEAR(g.ppm, 40.0, 1e-12);
  EXPECT_NEAR(g.center.x(), default_avm_geometry(car).center.x(), 1e-12);
  EXPECT_NEAR(default_avm_geometry(car).extent_width, 10.0, 1e-12);
  const Rig small = rideon_sized(car);
  EXPECT_NEAR(lot_avm_geometry(small).extent_width, default_avm_geometry(small).extent_width,
              1e-12);
  EXPECT_NEAR(lot_avm_geometry(small).ppm, default_avm_geometry(small).ppm, 1e-12);
}

TEST(Lut, QuantizesAndNormalizes) {
  LutHeader h;
  h.width = 4;
  h.height = 1;
  h.sources = {{"a", 10, 10}, {"b", 10, 10}};
  std::vector<LutSample> s = {{0, 0, 1.25f, 2.5f, 1.0f},
                              {1, 1, 3.0f, 4.0f, 3.0f},
                              {1, 0, 5.0f, 6.0f, 1.0f},
                              {2, 0, 9.0f, 9.0f, 1.0f},   // last pixel: still sampled
                              {3, 0, 9.5f, 1.0f, 1.0f}};  // outside: dropped
  const Lut lut = Lut::build(h, s);
  ASSERT_EQ(lut.size(), 4u);
  EXPECT_EQ(lut.covered_pixels(), 3u);
  EXPECT_NEAR(lut.source_x(0), 1.25, 1e-9);
  EXPECT_NEAR(lut.source_y(0), 2.5, 1e-9);
  EXPECT_EQ(lut.camera(1), 0);  // camera order within a pixel
  EXPECT_NEAR(lut.weight(1), 0.25, 1e-3);
  EXPECT_NEAR(lut.weight(2), 0.75, 1e-3);
  EXPECT_EQ(std::lround(lut.weight(1) * kWeightOne) + std::lround(lut.weight(2) * kWeightOne),
            kWeightOne);
  EXPECT_NEAR(lut.source_x(3), 9.0, 1.0 / kSubpixelOne);
}

TEST(Lut, BilinearMatchesOpenCvRemap) {
  // A smooth random image sampled at random positions: the fixed-point result agrees with
  // OpenCV's float bilinear to within rounding.
  std::mt19937 rng(7);
  cv::Mat src(60, 80, CV_8UC3);
  cv::randu(src, 0, 255);
  cv::GaussianBlur(src, src, cv::Size(5, 5), 1.5);
  LutHeader h;
  h.width = 50;
  h.height = 40;
  h.sources = {{"cam", src.cols, src.rows}};
  std::vector<LutSample> s;
  cv::Mat mx(h.height, h.width, CV_32F), my(h.height, h.width, CV_32F);
  std::uniform_real_distribution<float> ux(0.0f, 79.0f), uy(0.0f, 59.0f);
  for (int y = 0; y < h.height; ++y) {
    for (int x = 0; x < h.width; ++x) {
      const float fx = std::round(ux(rng) * 256) / 256, fy = std::round(uy(rng) * 256) / 256;
      mx.at<float>(y, x) = fx;
      my.at<float>(y, x) = fy;
      s.push_back({std::uint32_t(y * h.width + x), 0, fx, fy, 1.0f});
    }
  }
  const Lut lut = Lut::build(h, s);
  const std::vector<cv::Mat> srcs{src};
  const cv::Mat out = lut.apply(srcs);
  cv::Mat ref;
  cv::remap(src, ref, mx, my, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::Mat diff;
  cv::absdiff(out, ref, diff);
  double mx_diff;
  cv::minMaxLoc(diff.reshape(1), nullptr, &mx_diff);
  EXPECT_LE(mx_diff, 1.0);
}

TEST(Avm, BuildsFromSyntheticRigWithMaskAndSeams) {
  const Rig rig = synthetic_rig();
  AvmOptions opt;
  opt.geometry = default_avm_geometry(rig);
  const Lut lut = build_avm_lut(rig, opt);
  EXPECT_EQ(lut.width(), 600);
  EXPECT_EQ(lut.height(), 600);
  ASSERT_EQ(lut.header().sources.size(), 4u);
  // Everything outside the footprint is covered; some pixels blend two cameras.
  const std::size_t footprint_px = std::size_t((4.7 + 0.2) * 60) * std::size_t((1.85 + 0.2) * 60);
  EXPECT_NEAR(double(lut.covered_pixels()), 600.0 * 600.0 - double(footprint_px), 600.0 * 4);
  EXPECT_GT(lut.size(), lut.covered_pixels() + 10000);
  // The footprint centre is empty.
  const std::uint32_t centre = 300u * 600u + 300u;
  for (std::size_t i = 0; i < lut.size(); ++i) ASSERT_NE(lut.target(i), centre);
  // A point straight ahead comes only from the front camera, one behind only from the rear.
  auto cams_at = [&](std::uint32_t t) {
    std::vector<std::string> names;
    for (std::size_t i = 0; i < lut.size(); ++i) {
      if (lut.target(i) == t) names.push_back(lut.header().sources[lut.camera(i)].name);
    }
    return names;
  };
  EXPECT_EQ(cams_at(20u * 600u + 300u), std::vector<std::string>{"front"});
  EXPECT_EQ(cams_at(580u * 600u + 300u), std::vector<std::string>{"rear"});
  EXPECT_EQ(cams_at(300u * 600u + 20u), std::vector<std::string>{"left"});
  EXPECT_EQ(cams_at(300u * 600u + 580u), std::vector<std::string>{"right"});
  // The front-left corner diagonal blends front and left.
  EXPECT_EQ(cams_at(10u * 600u + 10u).size(), 2u);
}

TEST(Avm, BodyHidesGroundBehindIt) {
  const Rig rig = synthetic_rig(640, 480);
  AvmOptions opt;
  opt.geometry = default_avm_geometry(rig);
  opt.cameras = {"front"};
  std::array<AvmSample, kMaxContributors> s;
  // Beside the front wheel, 0.7 m out: inside the front camera's field of view (86° off axis),
  // but the camera (at the bumper, 0.6 m up) would look across the car's front corner.
  const Eigen::Vector2d flank(3.6, 1.6);
  EXPECT_EQ(AvmSampler(rig, opt).sample(flank, &s), 0);
  opt.body_occlusion = false;
  EXPECT_EQ(AvmSampler(rig, opt).sample(flank, &s), 1);
  // Straight ahead is never hidden.
  opt.body_occlusion = true;
  EXPECT_EQ(AvmSampler(rig, opt).sample({5.0, 0.5}, &s), 1);
}

// The accuracy test: ground points of known position land within 0.5 px of their expected AVM
// pixel, (a) in the table's stored mapping and (b) end to end, in an AVM image made from rendered
// camera images.
TEST(Avm, GroundPointsLandWithinHalfPixel) {
  const Rig rig = synthetic_rig();
  AvmOptions opt;
  opt.geometry = default_avm_geometry(rig);
  const Lut lut = build_avm_lut(rig, opt);

  // (a) Every table entry against the camera model directly.
  double worst_src = 0.0;
  for (std::size_t i = 0; i < lut.size(); i += 7) {
    const std::uint32_t t = lut.target(i);
    const Eigen::Vector2d g = opt.geometry.to_ground(
        Eigen::Vector2d(t % std::uint32_t(lut.width()), t / std::uint32_t(lut.width())));
    const camera::RigCamera& c = rig.camera(lut.header().sources[lut.camera(i)].name);
    Eigen::Vector2d px;
    c.model->project(c.T_vehicle_camera.inverse() * Eigen::Vector3d(g.x(), g.y(), 0), &px);
    worst_src =
        std::max(worst_src, (px - Eigen::Vector2d(lut.source_x(i), lut.source_y(i))).norm());
  }
  EXPECT_LT(worst_src, 1.0 / kSubpixelOne);

  // (b) Blobs at known ground points, rendered into each fisheye and re-found in the AVM.
  std::mt19937 rng(42);
  std::vector<Eigen::Vector2d> pts;
  // Inside the 10 m x 10 m view (centre x = 1.4) with the blob's window, outside the mask.
  std::uniform_real_distribution<double> ux(-3.3, 6.1), uy(-4.5, 4.5);
  while (pts.size() < 60) {
    const Eigen::Vector2d p(ux(rng), uy(rng));
    const bool near_car = p.x() > -1.45 && p.x() < 4.15 && std::abs(p.y()) < 1.45;
    bool far = true;
    for (const auto& q : pts) far &= (q - p).norm() > 0.7;
    if (!near_car && far) pts.push_back(p);
  }
  constexpr double kSigma = 0.06;  // m
  auto tex = [&](double x, double y) {
    double v = 10.0;
    for (const auto& p : pts) {
      const double d2 = (x - p.x()) * (x - p.x()) + (y - p.y()) * (y - p.y());
      if (d2 < 16 * kSigma * kSigma) v += 230.0 * std::exp(-d2 / (2 * kSigma * kSigma));
    }
    return v;
  };
  const std::vector<cv::Mat> imgs = render_all(rig, lut, tex);
  const cv::Mat avm = lut.apply(imgs);
  std::vector<double> errs;
  const int r = int(std::ceil(3 * kSigma * opt.geometry.ppm));
  for (const auto& p : pts) {
    const Eigen::Vector2d e = opt.geometry.to_pixel(p);
    const int cx = int(std::lround(e.x())), cy = int(std::lround(e.y()));
    double sw = 0, sx = 0, sy = 0;
    for (int y = cy - r; y <= cy + r; ++y) {
      for (int x = cx - r; x <= cx + r; ++x) {
        if (x < 0 || y < 0 || x >= avm.cols || y >= avm.rows) continue;
        const double w = std::max(0.0, avm.at<std::uint8_t>(y, x) - 10.0);
        sw += w;
        sx += w * x;
        sy += w * y;
      }
    }
    ASSERT_GT(sw, 0.0) << "blob at " << p.transpose() << " missing";
    errs.push_back((Eigen::Vector2d(sx / sw, sy / sw) - e).norm());
    if (errs.back() > 0.1) std::printf("blob at %.2f %.2f: %.3f px\n", p.x(), p.y(), errs.back());
  }
  std::sort(errs.begin(), errs.end());
  std::printf("synthetic AVM blob error: median %.3f px, max %.3f px (%zu points)\n",
              errs[errs.size() / 2], errs.back(), errs.size());
  EXPECT_LT(errs.back(), 0.5);
}

TEST(Avm, ApplyThreadsGrayColorAndConstantImages) {
  const Rig rig = synthetic_rig(640, 480);
  AvmOptions opt;
  opt.geometry = default_avm_geometry(rig);
  const Lut lut = build_avm_lut(rig, opt);
  // Constant images stay exactly constant through bilinear and blending.
  std::vector<cv::Mat> flat(4, cv::Mat(480, 640, CV_8UC3, cv::Scalar(10, 128, 255)));
  const cv::Mat a = lut.apply(flat);
  for (std::size_t i = 0; i < lut.size(); ++i) {
    const std::uint32_t t = lut.target(i);
    const cv::Vec3b v = a.at<cv::Vec3b>(int(t) / a.cols, int(t) % a.cols);
    ASSERT_EQ(v, cv::Vec3b(10, 128, 255));
  }
  std::mt19937 rng(3);
  std::vector<cv::Mat> noise;
  for (int c = 0; c < 4; ++c) {
    cv::Mat m(480, 640, CV_8UC3);
    cv::randu(m, 0, 255);
    noise.push_back(m);
  }
  ApplyOptions par;
  par.parallel = true;
  const cv::Mat s1 = lut.apply(noise), s2 = lut.apply(noise, par);
  EXPECT_EQ(cv::norm(s1, s2, cv::NORM_INF), 0.0);
  // Non-continuous inputs (views into larger images) and outputs give the same result.
  std::vector<cv::Mat> views;
  for (const auto& m : noise) {
    cv::Mat big(m.rows + 4, m.cols + 8, m.type(), cv::Scalar::all(7));
    m.copyTo(big(cv::Rect(3, 2, m.cols, m.rows)));
    views.push_back(big(cv::Rect(3, 2, m.cols, m.rows)));
  }
  cv::Mat canvas(s1.rows + 2, s1.cols + 2, s1.type(), cv::Scalar::all(0));
  cv::Mat s3 = canvas(cv::Rect(1, 1, s1.cols, s1.rows));
  lut.apply(views, &s3);
  EXPECT_EQ(cv::norm(s1, s3, cv::NORM_INF), 0.0);
  std::vector<cv::Mat> gray(4);
  for (int c = 0; c < 4; ++c) cv::extractChannel(noise[std::size_t(c)], gray[std::size_t(c)], 1);
  cv::Mat g1 = lut.apply(gray), s1g;
  cv::extractChannel(s1, s1g, 1);
  EXPECT_EQ(cv::norm(g1, s1g, cv::NORM_INF), 0.0);
}

TEST(Avm, GainCompensationEqualizesOverlaps) {
  const Rig rig = synthetic_rig(640, 480);
  AvmOptions opt;
  opt.geometry = default_avm_geometry(rig);
  const Lut lut = build_avm_lut(rig, opt);
  auto tex = [](double x, double y) {
    return 120.0 + 40.0 * std::sin(x * 3.0) * std::cos(y * 2.0);
  };
  std::vector<cv::Mat> imgs = render_all(rig, lut, tex);
  // The left camera is 30 % darker.
  int left = -1;
  for (std::size_t i = 0; i < lut.header().sources.size(); ++i) {
    if (lut.header().sources[i].name == "left") left = int(i);
  }
  ASSERT_GE(left, 0);
  imgs[std::size_t(left)].convertTo(imgs[std::size_t(left)], -1, 0.7);
  const std::vector<double> g = estimate_gains(lut, imgs);
  ASSERT_EQ(g.size(), 4u);
  // Relative gain of left vs the others recovers the 1/0.7 ratio within a few percent.
  const double others = (g[0] + g[1] + g[2] + g[3] - g[std::size_t(left)]) / 3.0;
  EXPECT_NEAR(g[std::size_t(left)] / others, 1.0 / 0.7, 0.06);
  ApplyOptions o;
  o.gains = g;
  const cv::Mat fixed = lut.apply(imgs, o);
  EXPECT_FALSE(fixed.empty());

  // Uniform gains scale the whole image: exactly for 1, within rounding otherwise, for the SIMD
  // (gain < 2) and the scalar (gain >= 2) paths alike, colour and gray.
  std::vector<cv::Mat> bgr;
  for (const auto& m : imgs) {
    cv::Mat c;
    cv::cvtColor(m, c, cv::COLOR_GRAY2BGR);
    c.convertTo(c, -1, 0.8);
    bgr.push_back(c);
  }
  for (const auto* src : {&imgs, &bgr}) {
    const cv::Mat plain = lut.apply(*src);
    for (double gain : {1.0, 1.5, 2.5}) {
      ApplyOptions u;
      u.gains.assign(4, gain);
      const cv::Mat out = lut.apply(*src, u);
      cv::Mat expect;
      plain.convertTo(expect, -1, gain);
      cv::Mat diff;
      cv::absdiff(out, expect, diff);
      double worst;
      cv::minMaxLoc(diff.reshape(1), nullptr, &worst);
      EXPECT_LE(worst, gain == 1.0 ? 0.0 : gain)
          << "gain " << gain << " channels " << src->front().channels();
    }
  }
}

TEST(Roi, SideStripsHoldOnlyTheirPixels) {
  const Rig rig = synthetic_rig(640, 480);
  AvmOptions opt;
  opt.geometry = default_avm_geometry(rig);
  const Lut full = build_avm_lut(rig, opt);
  const auto rois = side_strip_rois(rig, opt.geometry, 3.0);
  ASSERT_EQ(rois.size(), 2u);
  EXPECT_EQ(rois[0].height, 600);
  EXPECT_NEAR(rois[0].width, 180, 1);
  EXPECT_LT(rois[0].x + rois[0].width, 300);  // left strip on image left
  EXPECT_GT(rois[1].x, 300);
  const Lut roi = build_roi_lut(rig, opt, rois);
  EXPECT_EQ(roi.header().kind, ViewKind::kRoi);
  EXPECT_LT(roi.size(), full.size() * 0.7);
  std::vector<cv::Mat> noise;
  for (int c = 0; c < 4; ++c) {
    cv::Mat m(480, 640, CV_8UC1);
    cv::randu(m, 0, 255);
    noise.push_back(m);
  }
  const cv::Mat a = full.apply(noise), b = roi.apply(noise);
  cv::Mat mask = cv::Mat::zeros(a.size(), CV_8U);
  for (const auto& r : rois) mask(r).setTo(255);
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  EXPECT_EQ(cv::norm(diff, cv::NORM_INF, mask), 0.0);  // same pixels inside
  cv::Mat outside = b.clone();
  outside.setTo(0, mask);
  EXPECT_EQ(cv::countNonZero(outside), 0);  // nothing outside
}

TEST(Cubemap, FacesAreRotationsAndUnfoldContinuously) {
  const Cubemap cube(100);
  EXPECT_EQ(cube.width(), 300);
  for (int f = 0; f < 5; ++f) {
    const Eigen::Matrix3d& R = cube.R_camera_face(CubeFace(f));
    EXPECT_NEAR((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 0.0, 1e-12);
    EXPECT_NEAR(R.determinant(), 1.0, 1e-12);
  }
  // Pixel → bearing → pixel on every face.
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.49, 299.49);
  int n = 0;
  while (n < 500) {
    const Eigen::Vector2d px(u(rng), u(rng));
    Eigen::Vector3d b;
    if (!cube.pixel_to_bearing(px, &b)) continue;
    Eigen::Vector2d back;
    ASSERT_TRUE(cube.bearing_to_pixel(b, &back));
    EXPECT_NEAR((back - px).norm(), 0.0, 1e-9);
    ++n;
  }
  // Neighbouring pixels across the front/right seam have neighbouring bearings.
  Eigen::Vector3d b1, b2;
  ASSERT_TRUE(cube.pixel_to_bearing({199, 150}, &b1));
  ASSERT_TRUE(cube.pixel_to_bearing({200, 150}, &b2));
  EXPECT_NEAR(std::acos(b1.dot(b2)), 1.0 / 100, 1e-4);  // a face-edge pixel spans 1/face rad
  ASSERT_TRUE(cube.pixel_to_bearing({150, 99}, &b1));   // up / front seam
  ASSERT_TRUE(cube.pixel_to_bearing({150, 100}, &b2));
  EXPECT_NEAR(std::acos(b1.dot(b2)), 1.0 / 100, 1e-4);  // a face-edge pixel spans 1/face rad
  EXPECT_FALSE(cube.pixel_to_bearing({10, 10}, &b1));   // empty corner
  Eigen::Vector2d px;
  EXPECT_FALSE(cube.bearing_to_pixel({0, 0, -1}, &px));  // no back face
}

TEST(Cubemap, TableSamplesTheCamera) {
  const Rig rig = synthetic_rig(640, 480);
  const Lut lut = build_cubemap_lut(rig, "front", 200);
  EXPECT_EQ(lut.width(), 600);
  EXPECT_EQ(lut.header().kind, ViewKind::kCubemap);
  const Cubemap cube(200);
  const camera::CameraModel& m = *rig.camera("front").model;
  double worst = 0;
  for (std::size_t i = 0; i < lut.size(); i += 13) {
    const std::uint32_t t = lut.target(i);
    Eigen::Vector3d b;
    ASSERT_TRUE(cube.pixel_to_bearing(Eigen::Vector2d(t % 600, t / 600), &b));
    Eigen::Vector2d px;
    m.project(b, &px);
    worst = std::max(worst, (px - Eigen::Vector2d(lut.source_x(i), lut.source_y(i))).norm());
  }
  EXPECT_LT(worst, 1.0 / kSubpixelOne);
  // A 190° lens fills the front face and reaches into every side face.
  const std::size_t front = std::size_t(200) * 200;
  EXPECT_GT(lut.size(), front + 4 * front / 3);
}

TEST(Perspective, MatchesPinholeProjection) {
  const Rig rig = synthetic_rig(640, 480);
  const PerspectiveView view = PerspectiveView::from_fov(400, 300, 90.0);
  const Lut lut = build_perspective_lut(rig, "left", view);
  EXPECT_EQ(lut.covered_pixels(), 400u * 300u);
  const camera::CameraModel& m = *rig.camera("left").model;
  // The view's centre pixel samples the camera's optical axis.
  std::size_t i = 0;
  const std::uint32_t centre = 150u * 400u + 200u;
  while (lut.target(i) != centre) ++i;
  Eigen::Vector2d px;
  m.project(Eigen::Vector3d(0.5 / view.K(0, 0), 0.5 / view.K(0, 0), 1.0), &px);
  EXPECT_NEAR(lut.source_x(i), px.x(), 0.01);
  EXPECT_NEAR(lut.source_y(i), px.y(), 0.01);
  EXPECT_THROW(PerspectiveView::from_fov(400, 300, 200.0), InputError);
}

TEST(LutFile, RoundTripAndRefusals) {
  const Rig rig = synthetic_rig(640, 480);
  AvmOptions opt;
  opt.geometry = default_avm_geometry(rig);
  opt.geometry.ppm = 30;
  opt.geometry.extent_width = opt.geometry.extent_height = 8;
  const Lut lut = build_avm_lut(rig, opt);
  const fs::path dir =
      fs::temp_directory_path() / ("valet_surround_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path file = dir / "avm.lut";
  lut.save(file);
  const Lut back = Lut::load(file);
  ASSERT_EQ(back.size(), lut.size());
  EXPECT_EQ(back.header().rig_name, "synthetic");
  EXPECT_EQ(back.header().rig_hash, rig_hash(rig));
  EXPECT_EQ(back.header().description, lut.header().description);
  for (std::size_t i = 0; i < lut.size(); i += 97) {
    EXPECT_EQ(back.target(i), lut.target(i));
    EXPECT_EQ(back.source_index(i), lut.source_index(i));
    EXPECT_EQ(back.weight(i), lut.weight(i));
  }
  EXPECT_NO_THROW(back.check_rig(rig, "avm.lut"));

  // A different rig (one camera moved by 1 cm) is refused with one line naming both.
  Rig moved = rig;
  moved.cameras[0].T_vehicle_camera =
      geometry::SE3(moved.cameras[0].T_vehicle_camera.rotation(),
                    moved.cameras[0].T_vehicle_camera.translation() + Eigen::Vector3d(0.01, 0, 0));
  try {
    back.check_rig(moved, "avm.lut");
    FAIL() << "moved rig accepted";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("avm.lut"), std::string::npos);
    EXPECT_NE(msg.find("rebuild"), std::string::npos);
    EXPECT_EQ(msg.find('\n'), std::string::npos);
  }
  // Images of the wrong size.
  std::vector<cv::Mat> wrong(4, cv::Mat(960, 1280, CV_8UC3, cv::Scalar::all(0)));
  EXPECT_THROW(back.apply(wrong), InputError);
  std::vector<cv::Mat> three(3, cv::Mat(480, 640, CV_8UC3, cv::Scalar::all(0)));
  EXPECT_THROW(back.apply(three), InputError);

  // Damaged files: truncated, flipped byte, wrong magic, missing.
  std::string bytes;
  {
    std::ifstream is(file, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(is), std::istreambuf_iterator<char>());
  }
  auto write = [&](const std::string& b) {
    std::ofstream os(dir / "bad.lut", std::ios::binary | std::ios::trunc);
    os.write(b.data(), std::streamsize(b.size()));
  };
  write(bytes.substr(0, bytes.size() / 2));
  EXPECT_THROW(Lut::load(dir / "bad.lut"), InputError);
  std::string flipped = bytes;
  flipped[flipped.size() / 2] ^= 0x5a;
  write(flipped);
  EXPECT_THROW(Lut::load(dir / "bad.lut"), InputError);
  write("PNG\x89 not a table");
  EXPECT_THROW(Lut::load(dir / "bad.lut"), InputError);
  EXPECT_THROW(Lut::load(dir / "missing.lut"), InputError);
  fs::remove_all(dir);
}

TEST(RigHash, StableAndSensitive) {
  const Rig a = synthetic_rig();
  Rig b = a;
  EXPECT_EQ(rig_hash(a), rig_hash(b));
  b.cameras[2].ground_homography = Eigen::Matrix3d::Identity();
  EXPECT_NE(rig_hash(a), rig_hash(b));
}

TEST(Homography, RigidEquivalentHomographyGivesSameTable) {
  Rig rig = synthetic_rig(640, 480);
  // The homography of a rigid pose, H = [r1 r2 t] of T_camera_vehicle, scaled arbitrarily.
  for (auto& c : rig.cameras) {
    const geometry::SE3 T = c.T_vehicle_camera.inverse();
    Eigen::Matrix3d H;
    H << T.rotation().col(0), T.rotation().col(1), T.translation();
    c.ground_homography = -2.5 * H;
  }
  AvmOptions opt;
  opt.geometry = default_avm_geometry(rig);
  const Lut rigid = build_avm_lut(rig, opt);
  opt.mapping = GroundMapping::kHomography;
  const Lut homog = build_avm_lut(rig, opt);
  ASSERT_EQ(rigid.size(), homog.size());
  for (std::size_t i = 0; i < rigid.size(); ++i) {
    ASSERT_EQ(rigid.target(i), homog.target(i));
    ASSERT_NEAR(rigid.source_x(i), homog.source_x(i), 2.0 / kSubpixelOne);
  }
}

// Every view builds from every shipped rig, and the default AVM covers everything but the
// vehicle.
TEST(ShippedRigs, AllViewsBuild) {
  for (const char* name : {"passenger", "rideon", "surround-sample"}) {
    const fs::path file =
        fs::path(VALET_SOURCE_DIR) / "data" / "rigs" / (std::string(name) + ".yaml");
    if (!fs::exists(file)) continue;
    SCOPED_TRACE(name);
    const Rig rig = camera::load_rig(file);
    AvmOptions opt;
    opt.geometry = default_avm_geometry(rig);
    EXPECT_EQ(opt.geometry.width(), 600);
    EXPECT_EQ(opt.geometry.height(), 600);
    const Lut avm = build_avm_lut(rig, opt);
    // Pixels outside the grown footprint that no camera covers.
    const AvmSampler sampler(rig, opt);
    std::size_t outside = 0;
    for (int y = 0; y < avm.height(); ++y) {
      for (int x = 0; x < avm.width(); ++x) {
        outside += !sampler.masked(opt.geometry.to_ground(Eigen::Vector2d(x, y)));
      }
    }
    const double coverage = double(avm.covered_pixels()) / double(outside);
    std::printf("%s: AVM %s, %zu entries, coverage %.4f of the non-vehicle pixels\n", name,
                opt.geometry.describe().c_str(), avm.size(), coverage);
    EXPECT_GT(coverage, 0.995);  // the sample's front camera cannot see right below its bumper
    const Lut roi = build_roi_lut(
        rig, opt, side_strip_rois(rig, opt.geometry, 0.3 * opt.geometry.extent_width));
    EXPECT_GT(roi.size(), 0u);
    EXPECT_LT(roi.size(), avm.size());
    const Lut cube = build_cubemap_lut(rig, "front", 128);
    EXPECT_GT(cube.covered_pixels(), 128u * 128u);
    const Lut persp = build_perspective_lut(rig, "rear", PerspectiveView::from_fov(320, 240, 100));
    EXPECT_EQ(persp.covered_pixels(), 320u * 240u);
  }
}

TEST(Visibility, SegmentHitsRotatedBox) {
  // A 4 x 1 m box turned by 90 degrees: it spans x in [-0.5, 0.5], y in [-2, 2], z in [0, 1].
  const UprightBox box{{0.0, 0.0}, M_PI / 2, {2.0, 0.5}, 0.0, 1.0};
  EXPECT_TRUE(segment_hits_box({-3, 1.5, 0.5}, {3, 1.5, 0.5}, box));
  // Past its end along the (turned) long side, and over its top.
  EXPECT_FALSE(segment_hits_box({-3, 2.2, 0.5}, {3, 2.2, 0.5}, box));
  EXPECT_FALSE(segment_hits_box({-3, 0.0, 1.2}, {3, 0.0, 1.2}, box));
  // Unturned, the same segment would miss it (the box would span y in [-0.5, 0.5]).
  EXPECT_FALSE(
      segment_hits_box({-3, 1.5, 0.5}, {3, 1.5, 0.5}, {{0.0, 0.0}, 0.0, {2.0, 0.5}, 0, 1}));
  // A segment that stops short of the box.
  EXPECT_FALSE(segment_hits_box({-3, 0.0, 0.5}, {-1, 0.0, 0.5}, box));
}

// The rule behind the visible-bay ground truth: border margin, own-car mask, a parked car's
// footprint and the ground its body hides from the camera that images the point.
TEST(Visibility, BorderOwnCarFootprintAndShadow) {
  const Rig rig = synthetic_rig(640, 480);
  AvmOptions opt;
  opt.geometry.extent_width = opt.geometry.extent_height = 10.0;
  opt.geometry.ppm = 60.0;
  opt.geometry.center = {1.4, 0.0};
  const AvmVisibility vis(rig, opt);  // border 0.5 m, hidden at half the weight
  // The vehicle stands at (10, 5) in the world, facing north: vehicle (x, y) is world
  // (10 - y, 5 + x).
  const geometry::SE3 T_wv(Eigen::Matrix3d(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ())),
                           Eigen::Vector3d(10.0, 5.0, 0.0));
  auto world = [&](double x, double y) {
    const Eigen::Vector3d w = T_wv * Eigen::Vector3d(x, y, 0.0);
    return Eigen::Vector2d(w.x(), w.y());
  };
  std::vector<UprightBox> none;
  // Beside the car on the left, 3 m out: the left camera sees it.
  EXPECT_EQ(vis.classify(world(2.0, 3.0), T_wv, none), GroundVisibility::kVisible);
  // 0.3 m from the left border (y = 5 m is the edge) and 0.7 m from it.
  EXPECT_EQ(vis.classify(world(2.0, 4.7), T_wv, none), GroundVisibility::kOutside);
  EXPECT_EQ(vis.classify(world(2.0, 4.3), T_wv, none), GroundVisibility::kVisible);
  EXPECT_EQ(vis.classify(world(2.0, 5.5), T_wv, none), GroundVisibility::kOutside);
  // Under the own car.
  EXPECT_EQ(vis.classify(world(1.0, 0.0), T_wv, none), GroundVisibility::kOwnCar);
  // A parked car's body (0.25-0.8 m up) between the left camera (y 0.95 m, 1 m up) and the
  // point at y = 3 m: the ray is 0.5 m up at y = 2 m, inside the body.
  const Eigen::Vector2d car_c = world(2.0, 2.0);
  const std::vector<UprightBox> car{{car_c, M_PI / 2, {2.25, 0.8}, 0.25, 0.8}};
  EXPECT_EQ(vis.classify(world(2.0, 3.0), T_wv, car), GroundVisibility::kOccluded);
  // Inside its footprint.
  EXPECT_EQ(vis.classify(world(2.0, 2.2), T_wv, car), GroundVisibility::kOccluded);
  // The ground between the camera and the car is seen (the shadow falls away from the camera).
  EXPECT_EQ(vis.classify(world(2.0, 1.15), T_wv, car), GroundVisibility::kVisible);
  // A low box (a curb, 0.15 m) does not hide the point behind it.
  const std::vector<UprightBox> curb{{car_c, M_PI / 2, {2.25, 0.1}, 0.0, 0.15}};
  EXPECT_EQ(vis.classify(world(2.0, 3.0), T_wv, curb), GroundVisibility::kVisible);
  // A car standing ahead of the vehicle does not hide the point on the left.
  const std::vector<UprightBox> ahead{{world(7.0, 0.0), M_PI / 2, {2.25, 0.9}, 0.25, 1.4}};
  EXPECT_EQ(vis.classify(world(2.0, 3.0), T_wv, ahead), GroundVisibility::kVisible);
  // Stricter options: a wider border.
  const AvmVisibility wide(rig, opt, {1.0, 0.5});
  EXPECT_EQ(wide.classify(world(2.0, 4.3), T_wv, none), GroundVisibility::kOutside);
}

}  // namespace
}  // namespace valet::surround
