// Unit tests of the SLAM core on synthetic scenes: 3-D points seen along bearings by a moving
// camera, no images. Tolerances are tight where the solver is exact on noise-free data.
#include <cmath>
#include <memory>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "valet/slam/features.h"
#include "valet/slam/image_geometry.h"
#include "valet/slam/matcher.h"
#include "valet/slam/optimizer.h"
#include "valet/slam/place_recognition.h"
#include "valet/slam/solvers.h"

namespace valet::slam {
namespace {

using geometry::SE3;
using geometry::Sim3;

double rad2deg(double r) { return r * 180.0 / M_PI; }

// Points in a box around the origin, in front of and around a camera at the origin.
std::vector<Eigen::Vector3d> random_points(int n, std::mt19937& rng, double spread = 4.0) {
  std::uniform_real_distribution<double> u(-spread, spread);
  std::vector<Eigen::Vector3d> pts;
  while (static_cast<int>(pts.size()) < n) {
    Eigen::Vector3d p(u(rng), u(rng), u(rng) + 5.0);
    if (p.norm() > 1.5) pts.push_back(p);
  }
  return pts;
}

// Bearing of a point seen from T_cw with angular noise of `sigma` rad.
Eigen::Vector3d observe(const SE3& T_cw, const Eigen::Vector3d& X, double sigma,
                        std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, sigma);
  Eigen::Vector3d b = (T_cw * X).normalized();
  const Eigen::Vector3d u = b.unitOrthogonal(), v = b.cross(u);
  return (b + n(rng) * u + n(rng) * v).normalized();
}

double rotation_error_deg(const SE3& a, const SE3& b) {
  return rad2deg(Eigen::AngleAxisd(a.quaternion().conjugate() * b.quaternion()).angle());
}

TEST(CubemapGeometry, PixelBearingRoundTripOnEveryFace) {
  const CubemapGeometry g(128);
  int checked = 0;
  for (int y = 0; y < g.height(); y += 7) {
    for (int x = 0; x < g.width(); x += 7) {
      Eigen::Vector3d b;
      if (!g.pixel_to_bearing({double(x), double(y)}, &b)) continue;
      EXPECT_NEAR(b.norm(), 1.0, 1e-12);
      Eigen::Vector2d px;
      ASSERT_TRUE(g.bearing_to_pixel(b, &px)) << x << "," << y;
      EXPECT_NEAR((px - Eigen::Vector2d(x, y)).norm(), 0.0, 1e-9);
      ++checked;
    }
  }
  EXPECT_GT(checked, 5 * 18 * 18 - 100);
  // The face centres look along +z, -x, +x, -y, +y of the camera.
  const Eigen::Vector3d dirs[5] = {{0, 0, 1}, {-1, 0, 0}, {1, 0, 0}, {0, -1, 0}, {0, 1, 0}};
  for (int f = 0; f < 5; ++f) {
    const cv::Rect r = g.regions()[f];
    Eigen::Vector3d b;
    ASSERT_TRUE(g.pixel_to_bearing({r.x + 63.5, r.y + 63.5}, &b));
    EXPECT_NEAR((b - dirs[f]).norm(), 0.0, 1e-12) << f;
  }
  // Neighbouring faces meet without a seam: one pixel across the front/left border is one
  // pixel's angle away.
  Eigen::Vector3d a, b;
  ASSERT_TRUE(g.pixel_to_bearing({128.0, 200.0}, &a));
  ASSERT_TRUE(g.pixel_to_bearing({127.0, 200.0}, &b));
  EXPECT_LT(angle_between(a, b), 1.5 * g.pixel_angle());
  // Straight back has no face.
  Eigen::Vector2d px;
  EXPECT_FALSE(g.bearing_to_pixel({0.1, 0.0, -1.0}, &px));
}

TEST(Triangulate, ExactOnNoiseFreeRays) {
  std::mt19937 rng(1);
  const SE3 T1;
  const SE3 T2(Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitY())),
               Eigen::Vector3d(-1.0, 0.1, 0.2));
  for (const Eigen::Vector3d& X : random_points(50, rng)) {
    auto Y = triangulate(T1, (T1 * X).normalized(), T2, (T2 * X).normalized());
    if (!Y) continue;
    EXPECT_NEAR((*Y - X).norm(), 0.0, 1e-8);
  }
  // Parallel rays are refused.
  const Eigen::Vector3d X(0, 0, 1000);
  EXPECT_FALSE(triangulate(T1, X.normalized(),
                           SE3(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.001, 0, 0)),
                           (X + Eigen::Vector3d(0.001, 0, 0)).normalized()));
}

TEST(TwoView, RecoversRelativePoseUpToScaleWithOutliers) {
  std::mt19937 rng(2);
  const auto pts = random_points(300, rng);
  const SE3 T1;
  // A wide-angle scene: include points beside and behind the optical axis.
  const SE3 T2(Eigen::Quaterniond(Eigen::AngleAxisd(0.15, Eigen::Vector3d(0.2, 1, 0).normalized())),
               Eigen::Vector3d(0.4, -0.05, -0.3));
  Bearings b1, b2;
  for (const auto& X : pts) {
    b1.push_back(observe(T1, X, 0.0005, rng));
    b2.push_back(observe(T2, X, 0.0005, rng));
  }
  // 20 % outliers.
  std::uniform_int_distribution<int> pick(0, static_cast<int>(pts.size()) - 1);
  for (int k = 0; k < 60; ++k) std::swap(b2[pick(rng)], b2[pick(rng)]);
  auto res = two_view(b1, b2);
  ASSERT_TRUE(res.has_value());
  EXPECT_LT(rotation_error_deg(res->T_21, T2), 0.1);
  const double dir_err = rad2deg(angle_between(res->T_21.translation(), T2.translation()));
  EXPECT_LT(dir_err, 0.5);
  EXPECT_NEAR(res->T_21.translation().norm(), 1.0, 1e-9);
  EXPECT_GT(res->num_triangulated, 180);
  // Triangulated points match the truth up to the scale of the baseline.
  const double s = T2.translation().norm();
  int good = 0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (res->inlier[i] && (res->points[i] * s - pts[i]).norm() < 0.05 * pts[i].norm()) ++good;
  }
  EXPECT_GT(good, 0.9 * res->num_triangulated);
}

TEST(TwoView, RefusesPureRotation) {
  std::mt19937 rng(3);
  const auto pts = random_points(200, rng);
  const SE3 T2(Eigen::Quaterniond(Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitY())),
               Eigen::Vector3d::Zero());
  Bearings b1, b2;
  for (const auto& X : pts) {
    b1.push_back(observe(SE3(), X, 0.0005, rng));
    b2.push_back(observe(T2, X, 0.0005, rng));
  }
  std::string why;
  EXPECT_FALSE(two_view(b1, b2, {}, &why).has_value());
  EXPECT_FALSE(why.empty());  // the reason is logged
}

// Initialization matching follows each reference keypoint from where it was last seen: a point
// that has moved 100 px since the reference (a near floor point) is still found with a 60 px
// window, and without the last-seen centres it is not.
TEST(MatchInWindow, FollowsKeypointsFromWhereTheyWereLastSeen) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> byte(0, 255);
  auto make = [](const std::vector<cv::Point2f>& px, const cv::Mat& desc) {
    Features f;
    f.width = 640;
    f.height = 480;
    for (const auto& p : px) f.keypoints.emplace_back(p, 8.f, -1.f, 0.f, 0);
    f.bearings.assign(px.size(), Eigen::Vector3d::UnitZ());
    f.descriptors = desc.clone();
    f.build_grid();
    return f;
  };
  cv::Mat desc(40, 32, CV_8U);
  for (int r = 0; r < desc.rows; ++r) {
    for (int c = 0; c < 32; ++c) desc.at<uint8_t>(r, c) = static_cast<uint8_t>(byte(rng));
  }
  std::vector<cv::Point2f> ref, seen, now;
  for (int i = 0; i < desc.rows; ++i) {
    ref.emplace_back(100.f + 10.f * static_cast<float>(i), 100.f);
    seen.emplace_back(ref.back().x, 180.f);  // last matched 80 px lower
    now.emplace_back(ref.back().x, 200.f);   // and now 20 px further
  }
  const Features a = make(ref, desc), b = make(now, desc);
  EXPECT_TRUE(match_in_window(a, b, 60).empty());
  const auto m = match_in_window(a, b, 60, 0.9, kMatchLow, &seen);
  ASSERT_EQ(m.size(), ref.size());
  for (const Match& x : m) EXPECT_EQ(x.a, x.b);
}

// The outdoor lot's first frames: a forward-looking camera 0.4 m above an open floor, most
// matches on buildings tens of metres away, the car just starting to move. With pixel-level
// noise (1-pixel angle of a 256 px cubemap face) a baseline of a couple of centimetres is below
// the noise: the five-point solution then trades translation for a wrong rotation and invents
// parallax (rideon-outdoor initialized on such a pair and drifted by 17 %). The pair must be
// refused; once the car has moved enough it must be accepted with the right motion.
TEST(TwoView, RefusesABaselineBelowTheNoiseOutdoorsAndAcceptsAGoodOne) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double pitch = 0.45;  // camera looks down a little
  const Eigen::Matrix3d R_cw =
      Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()).toRotationMatrix();  // OpenCV axes
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 400; ++i) {  // far: skyline 20-60 m ahead and to the sides
    const double d = 40 + 20 * u(rng);
    pts.push_back(Eigen::Vector3d(d * u(rng), -2.0 - 3.0 * (u(rng) + 1.0), d));
  }
  for (int i = 0; i < 150; ++i) {  // the floor 0.4 m below, 0.5-2.5 m ahead and around
    pts.push_back(Eigen::Vector3d(1.5 * u(rng), 0.4, 1.5 + 1.0 * u(rng)));
  }
  const double sigma = 0.35 * M_PI / 180.0 / 3.0;  // bearing noise, rad (a third of a pixel)
  auto run = [&](double baseline) {
    const SE3 T1(Eigen::Quaterniond(R_cw), Eigen::Vector3d::Zero());
    const SE3 T2(Eigen::Quaterniond(R_cw), -R_cw * Eigen::Vector3d(0, 0, baseline));
    Bearings b1, b2;
    for (const auto& X : pts) {
      b1.push_back(observe(T1, X, sigma, rng));
      b2.push_back(observe(T2, X, sigma, rng));
    }
    TwoViewOptions tv;
    tv.max_angle_error = 3.0 * 0.35 * 1.2 * M_PI / 180.0;  // as tracking sets it (3 sigma, level 1)
    return std::make_pair(two_view(b1, b2, tv), T2 * T1.inverse());
  };
  // 3 cm: the version without the checks accepted this pair with a 3 degree rotation error.
  const auto [tiny, T_tiny] = run(0.03);
  EXPECT_FALSE(tiny.has_value()) << "rotation error "
                                 << (tiny ? rotation_error_deg(tiny->T_21, T_tiny) : 0.0);
  const auto [good, T_good] = run(0.5);
  ASSERT_TRUE(good.has_value());
  EXPECT_LT(rotation_error_deg(good->T_21, T_good), 0.3);
  EXPECT_LT(rad2deg(angle_between(good->T_21.translation(), T_good.translation())), 3.0);
  EXPECT_GE(good->parallax_inliers, 50);
}

TEST(AbsolutePose, RecoversPoseFromBearings) {
  std::mt19937 rng(4);
  const auto pts = random_points(150, rng);
  const SE3 T(Eigen::Quaterniond(Eigen::AngleAxisd(0.7, Eigen::Vector3d(0.3, 1, 0.1).normalized())),
              Eigen::Vector3d(0.5, -0.2, 1.0));
  Bearings b;
  for (const auto& X : pts) b.push_back(observe(T, X, 0.0005, rng));
  for (int k = 0; k < 30; ++k) b[k] = -b[k];  // outliers
  auto res = absolute_pose(b, pts);
  ASSERT_TRUE(res.has_value());
  EXPECT_LT(rotation_error_deg(res->T_cw, T), 0.1);
  EXPECT_LT((res->T_cw.translation() - T.translation()).norm(), 0.02);
  EXPECT_GE(res->num_inliers, 115);
}

TEST(OptimizePose, RecoversPerturbedPoseAndFlagsOutliers) {
  std::mt19937 rng(5);
  const auto pts = random_points(200, rng);
  const SE3 T(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY())),
              Eigen::Vector3d(0.2, 0.0, -0.5));
  std::vector<PoseObservation> obs;
  for (const auto& X : pts) obs.push_back({X, observe(T, X, 0.001, rng), 0.001});
  for (int k = 0; k < 20; ++k)
    obs[k].bearing = observe(T, pts[k] + Eigen::Vector3d(1, 1, 0), 0, rng);
  Eigen::Matrix<double, 6, 1> d;
  d << 0.1, -0.05, 0.08, 0.03, -0.02, 0.04;
  SE3 est = T * SE3::exp(d);
  std::vector<bool> inlier;
  const int n = optimize_pose(obs, &est, &inlier);
  EXPECT_LT(rotation_error_deg(est, T), 0.05);
  EXPECT_LT((est.translation() - T.translation()).norm(), 0.005);
  EXPECT_GE(n, 170);
  for (int k = 0; k < 20; ++k) EXPECT_FALSE(inlier[k]) << k;
}

// A map of `n_kf` keyframes moving along x, each seeing the points with noise-free bearings;
// keypoints are given octave 0.
struct SyntheticMap {
  Map map;
  std::vector<SE3> true_poses;
  std::vector<Eigen::Vector3d> true_points;
};

SyntheticMap make_map(int n_kf, int n_pts, std::mt19937& rng) {
  SyntheticMap s;
  s.true_points = random_points(n_pts, rng, 5.0);
  for (int k = 0; k < n_kf; ++k) {
    s.true_poses.emplace_back(
        Eigen::Quaterniond(Eigen::AngleAxisd(0.02 * k, Eigen::Vector3d::UnitY())),
        Eigen::Vector3d(-0.3 * k, 0.0, 0.0));
  }
  for (int k = 0; k < n_kf; ++k) {
    auto kf = std::make_unique<KeyFrame>();
    kf->T_cw = s.true_poses[k];
    kf->fixed = (k == 0);
    for (const auto& X : s.true_points) {
      kf->features.keypoints.emplace_back(cv::Point2f(0, 0), 31.f, -1.f, 0.f, 0);
      kf->features.bearings.push_back((s.true_poses[k] * X).normalized());
    }
    kf->features.descriptors = cv::Mat::zeros(n_pts, 32, CV_8U);
    s.map.add_keyframe(std::move(kf));
  }
  for (int i = 0; i < n_pts; ++i) {
    MapPoint* p = s.map.add_point(s.true_points[i], cv::Mat::zeros(1, 32, CV_8U), 0);
    for (int k = 0; k < n_kf; ++k) s.map.add_observation(k, i, p->id);
  }
  for (int k = 0; k < n_kf; ++k) s.map.update_connections(k);
  return s;
}

TEST(Map, ObservationsAndCovisibility) {
  std::mt19937 rng(6);
  auto s = make_map(4, 50, rng);
  EXPECT_EQ(s.map.num_keyframes(), 4u);
  EXPECT_EQ(s.map.keyframe(2)->covisibility.at(1), 50);
  EXPECT_EQ(s.map.keyframe(3)->parent, 0);  // strongest older neighbour, ties to the oldest
  s.map.erase_keyframe(1);
  EXPECT_EQ(s.map.keyframe(2)->covisibility.count(1), 0u);
  EXPECT_EQ(s.map.point(0)->observations.size(), 3u);
  // Removing observations until one remains removes the point.
  s.map.erase_observation(0, 0);
  s.map.erase_observation(2, 0);
  EXPECT_EQ(s.map.point(0), nullptr);
  EXPECT_EQ(s.map.keyframe(3)->points[0], kNone);
  EXPECT_EQ(s.map.next_keyframe_id(), 4);
}

TEST(LocalBundleAdjustment, ReducesErrorOfPerturbedMap) {
  std::mt19937 rng(7);
  auto s = make_map(6, 300, rng);
  std::normal_distribution<double> n(0.0, 0.03);
  for (auto& [id, p] : s.map.points()) p->position += Eigen::Vector3d(n(rng), n(rng), n(rng));
  for (auto& [id, kf] : s.map.keyframes()) {
    if (id < 2) continue;  // keep two poses to hold the gauge (and the scale)
    Eigen::Matrix<double, 6, 1> d;
    d << n(rng), n(rng), n(rng), n(rng) * 0.2, n(rng) * 0.2, n(rng) * 0.2;
    kf->T_cw = kf->T_cw * SE3::exp(d);
  }
  BaOptions opt;
  opt.sigma_pixel_angle = 0.002;
  const double before = map_cost(s.map, opt);
  auto point_error = [&]() {
    double e = 0;
    for (const auto& [id, p] : s.map.points()) e += (p->position - s.true_points[id]).norm();
    return e / double(s.map.num_points());
  };
  const double err_before = point_error();
  // Keyframe 1 is the fixed neighbour of the local window around 5 (0 is fixed by flag).
  s.map.keyframe(1)->fixed = true;
  local_bundle_adjustment(s.map, 5, opt);
  const double after = map_cost(s.map, opt);
  EXPECT_LT(after, 1e-3 * before);
  EXPECT_LT(point_error(), 0.05 * err_before);
  for (int k = 2; k < 6; ++k) {
    EXPECT_LT((s.map.keyframe(k)->T_cw.translation() - s.true_poses[k].translation()).norm(), 1e-3);
  }
}

TEST(Sim3Ransac, RecoversSimilarityWithOutliers) {
  std::mt19937 rng(8);
  const auto p2 = random_points(100, rng);
  const Sim3 S(1.7, Eigen::Quaterniond(Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ())),
               Eigen::Vector3d(0.3, -1.0, 2.0));
  std::vector<Eigen::Vector3d> p1;
  Bearings b1, b2;
  for (const auto& X : p2) {
    p1.push_back(S * X);
    b1.push_back(p1.back().normalized());
    b2.push_back(X.normalized());
  }
  for (int k = 0; k < 30; ++k) p1[k] += Eigen::Vector3d(2, 0, 0);
  auto res = sim3_ransac(p1, p2, b1, b2, 0.01, 200, 20, 1);
  ASSERT_TRUE(res.has_value());
  EXPECT_NEAR(res->S_12.scale(), 1.7, 1e-6);
  EXPECT_NEAR((res->S_12.translation() - S.translation()).norm(), 0.0, 1e-6);
  EXPECT_EQ(res->num_inliers, 70);
}

TEST(EssentialGraph, SimilarityLoopCorrectionClosesDriftingLoop) {
  // A ring of keyframes on a circle; odometry drifts in scale and heading so that the last
  // keyframe's estimate ends far from the first, although it sees the same place.
  const int n = 40;
  const double R = 10.0;
  std::vector<SE3> truth;
  for (int k = 0; k < n; ++k) {
    const double a = 2 * M_PI * k / n;
    // Camera at (R sin a, 0, R - R cos a) in the map, looking along the tangent.
    const Eigen::Quaterniond q_wc(Eigen::AngleAxisd(a, -Eigen::Vector3d::UnitY()));
    const Eigen::Vector3d c(R * std::sin(a), 0, R - R * std::cos(a));
    truth.push_back(SE3(q_wc, c).inverse());
  }
  // Drifting estimate: every relative motion scaled by 0.99 more and rotated by a small error.
  Map map;
  std::vector<Sim3> est;  // S_cw
  Sim3 S_wc;
  for (int k = 0; k < n; ++k) {
    if (k > 0) {
      const SE3 rel = truth[k - 1] * truth[k].inverse();  // T_{k-1,k}
      const double s = std::pow(0.99, k);
      const Eigen::Quaterniond dq(Eigen::AngleAxisd(0.004, Eigen::Vector3d::UnitY()));
      S_wc = S_wc * Sim3(1.0, dq * rel.quaternion(), rel.translation() * s);
    }
    auto kf = std::make_unique<KeyFrame>();
    const Sim3 S_cw = S_wc.inverse();
    kf->T_cw = SE3(S_cw.quaternion(), S_cw.translation() / S_cw.scale());
    kf->fixed = (k == 0);
    est.push_back(Sim3(kf->T_cw));
    KeyFrame* raw = map.add_keyframe(std::move(kf));
    if (k > 0) {
      raw->parent = k - 1;
      map.keyframe(k - 1)->children.insert(k);
    }
  }
  const double gap_before =
      (map.keyframe(n - 1)->center() - truth[n - 1].inverse().translation()).norm();
  ASSERT_GT(gap_before, 1.0);
  // The loop: keyframe n-1 is found to sit where the truth puts it relative to keyframe 0.
  const SE3 rel_true = truth[n - 1] * truth[0].inverse();  // T_{n-1,0}
  std::map<int64_t, Sim3> non_corrected{{n - 1, est[n - 1]}};
  // As a Sim(3) between the two local maps it carries the drifted scale of the current one.
  const double s_local = std::pow(0.99, n - 1);
  const Sim3 S_meas(s_local, rel_true.quaternion(), s_local * rel_true.translation());
  std::map<int64_t, Sim3> corrected{{n - 1, S_meas * est[0]}};
  optimize_essential_graph(map, 0, non_corrected, corrected, {{n - 1, 0}}, 100, 50);
  // Every keyframe is now close to the truth (up to the scale drift spread along the loop).
  double worst = 0;
  for (int k = 0; k < n; ++k) {
    worst = std::max(worst, (map.keyframe(k)->center() - truth[k].inverse().translation()).norm());
  }
  EXPECT_LT((map.keyframe(n - 1)->center() - truth[n - 1].inverse().translation()).norm(), 0.05);
  EXPECT_LT(worst, 0.25 * gap_before);
}

TEST(PlaceRecognizer, FindsTheRevisitAmongDistractors) {
  std::mt19937 rng(9);
  std::uniform_int_distribution<int> byte(0, 255);
  auto random_desc = [&](int n) {
    cv::Mat d(n, 32, CV_8U);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < 32; ++j) d.at<uint8_t>(i, j) = static_cast<uint8_t>(byte(rng));
    }
    return d;
  };
  // The revisit sees 60 % of the same features, each with ~8 % of bits flipped, plus new ones.
  auto revisit = [&](const cv::Mat& d) {
    std::bernoulli_distribution flip(0.08), keep(0.6);
    cv::Mat out = random_desc(d.rows);
    for (int i = 0; i < d.rows; ++i) {
      if (!keep(rng)) continue;
      for (int j = 0; j < 32; ++j) {
        uint8_t v = d.at<uint8_t>(i, j);
        for (int b = 0; b < 8; ++b) {
          if (flip(rng)) v ^= static_cast<uint8_t>(1u << b);
        }
        out.at<uint8_t>(i, j) = v;
      }
    }
    return out;
  };
  PlaceRecognizer pr;
  const cv::Mat place = random_desc(800);
  pr.add(0, pr.bow(place));
  for (int k = 1; k <= 200; ++k) pr.add(k, pr.bow(random_desc(800)));
  const auto res = pr.query(pr.bow(revisit(place)), 5);
  ASSERT_FALSE(res.empty());
  EXPECT_EQ(res[0].first, 0);
  EXPECT_GT(res[0].second, 2.0 * res[1].second);
  // Skipping the true place leaves only weak candidates.
  const auto res2 = pr.query(pr.bow(revisit(place)), 5, [](int64_t id) { return id == 0; });
  ASSERT_FALSE(res2.empty());
  EXPECT_NE(res2[0].first, 0);
  pr.remove(0);
  EXPECT_EQ(pr.size(), 200u);
}

}  // namespace
}  // namespace valet::slam
