#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <functional>
#include <iostream>
#include <memory>
#include <opencv2/calib3d.hpp>
#include <random>
#include <string>
#include <vector>

#include "valet/camera/models.h"

namespace valet::camera {
namespace {

constexpr int kW = 640, kH = 480;
constexpr double kDeg = M_PI / 180.0;

// ~190° fisheye whose image circle (radius ~220 px) lies inside the sensor; the distortion
// coefficients are a real camera's (the surround-view sample's front camera).
KannalaBrandtParams kb_params() {
  KannalaBrandtParams p;
  p.fx = 135.0;
  p.fy = 134.6;
  p.cx = 321.3;
  p.cy = 238.2;
  p.k1 = -4.3735601598704078e-02;
  p.k2 = 2.1692522970939803e-02;
  p.k3 = -2.6388839028513571e-02;
  p.k4 = 8.4123126605702321e-03;
  return p;
}

// ~185° fisheye in OCamCalib's conventions, with a slight affine stretch.
OCamParams ocam_params() {
  OCamParams p;
  p.poly = {-172.3, 0.0, 3.1e-3, 2.2e-6, -2.9e-9};
  p.c = 1.0004;
  p.d = 3e-4;
  p.e = -2e-4;
  p.cx = 322.4;
  p.cy = 237.6;
  return p;
}

// ~90° horizontal field of view with strong barrel distortion.
PinholeRadTanParams pinhole_params() {
  PinholeRadTanParams p;
  p.fx = 400.0;
  p.fy = 399.2;
  p.cx = 318.9;
  p.cy = 241.7;
  p.k1 = -0.28;
  p.k2 = 0.09;
  p.p1 = 8e-4;
  p.p2 = -5e-4;
  p.k3 = -0.012;
  return p;
}

// ~195° fisheye, parameters of the kind Usenko et al. report for such lenses.
DoubleSphereParams ds_params() {
  DoubleSphereParams p;
  p.fx = 112.4;
  p.fy = 112.1;
  p.cx = 320.8;
  p.cy = 239.1;
  p.xi = -0.2;
  p.alpha = 0.6;
  return p;
}

std::unique_ptr<CameraModel> make_kb() {
  return std::make_unique<KannalaBrandtCamera>(kW, kH, kb_params(), 190.0);
}
std::unique_ptr<CameraModel> make_ocam() {
  return std::make_unique<OCamCamera>(kW, kH, fit_ocam_inverse_poly(ocam_params(), kW, kH, 185.0),
                                      185.0);
}
std::unique_ptr<CameraModel> make_pinhole() {
  return std::make_unique<PinholeRadTanCamera>(kW, kH, pinhole_params(), 0.0);
}
std::unique_ptr<CameraModel> make_ds() {
  return std::make_unique<DoubleSphereCamera>(kW, kH, ds_params(), 195.0);
}

struct Case {
  std::string name;
  std::function<std::unique_ptr<CameraModel>()> make;
  double fov_deg;         // the field of view the model must end up with
  double pixel_tol;       // pixel → bearing → pixel
  double bearing_tol;     // bearing → pixel → bearing, rad
  bool circle_in_sensor;  // the image circle is smaller than the sensor
};

std::ostream& operator<<(std::ostream& os, const Case& c) { return os << c.name; }

const std::vector<Case>& cases() {
  static const std::vector<Case> all{
      {"kannala_brandt", make_kb, 190.0, 1e-6, 1e-9, true},
      {"ocam", make_ocam, 185.0, 1e-3, 1e-5, true},
      {"pinhole_radtan", make_pinhole, 120.0, 1e-6, 1e-9, false},
      {"double_sphere", make_ds, 195.0, 1e-6, 1e-9, true},
  };
  return all;
}

// Uniform on the sphere cap within `max_angle` of +z (at least `min_angle` from it).
Eigen::Vector3d random_bearing(std::mt19937& rng, double max_angle, double min_angle = 0) {
  std::uniform_real_distribution<double> cz(std::cos(max_angle), std::cos(min_angle));
  std::uniform_real_distribution<double> az(-M_PI, M_PI);
  const double z = cz(rng), s = std::sqrt(std::max(0.0, 1 - z * z)), a = az(rng);
  return Eigen::Vector3d(s * std::cos(a), s * std::sin(a), z);
}

Eigen::Vector3d bearing_at(double angle, double azimuth) {
  return Eigen::Vector3d(std::sin(angle) * std::cos(azimuth), std::sin(angle) * std::sin(azimuth),
                         std::cos(angle));
}

double angle_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

class ModelTest : public ::testing::TestWithParam<Case> {
 protected:
  void SetUp() override { cam_ = GetParam().make(); }
  std::unique_ptr<CameraModel> cam_;
};

TEST_P(ModelTest, FieldOfViewAsConfigured) {
  EXPECT_NEAR(cam_->fov_deg(), GetParam().fov_deg, 1e-3);
  EXPECT_EQ(cam_->model_name(), GetParam().name);
}

TEST_P(ModelTest, PixelBearingPixelRoundTrip) {
  double worst = 0;
  int valid = 0;
  for (int v = 0; v < kH; v += 2) {
    for (int u = 0; u < kW; u += 2) {
      const Eigen::Vector2d px(u, v);
      Eigen::Vector3d b;
      if (!cam_->unproject(px, &b)) continue;
      ++valid;
      ASSERT_NEAR(b.norm(), 1.0, 1e-12) << px.transpose();
      Eigen::Vector2d back;
      ASSERT_TRUE(cam_->project(b, &back)) << "pixel " << px.transpose();
      worst = std::max(worst, (back - px).norm());
    }
  }
  std::cout << GetParam().name << ": worst pixel round trip " << worst << " px over " << valid
            << " pixels\n";
  EXPECT_GT(valid, kW * kH / 4 / 3);  // more than a third of the sampled grid
  EXPECT_LE(worst, GetParam().pixel_tol);
}

TEST_P(ModelTest, BearingPixelBearingRoundTrip) {
  std::mt19937 rng(7);
  double worst = 0;
  int in_image = 0;
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d b = random_bearing(rng, cam_->max_angle());
    Eigen::Vector2d px;
    if (!cam_->project(b * 3.7, &px)) continue;
    ++in_image;
    Eigen::Vector3d back;
    ASSERT_TRUE(cam_->unproject(px, &back)) << b.transpose();
    worst = std::max(worst, angle_between(b, back));
  }
  std::cout << GetParam().name << ": worst bearing round trip " << worst << " rad\n";
  EXPECT_GT(in_image, 5000);
  EXPECT_LE(worst, GetParam().bearing_tol);
}

TEST_P(ModelTest, JacobianMatchesCentralDifferences) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> depth(0.3, 30.0);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < 2000; ++i) {
    points.push_back(random_bearing(rng, cam_->max_angle()) * depth(rng));
  }
  // On and near the axis, which the fisheye formulas treat specially.
  for (double a : {1e-9, 1e-6, 1e-4, 5e-3, 2e-2}) points.push_back(bearing_at(a, 0.7) * 2.0);
  points.push_back(Eigen::Vector3d(0, 0, 1.5));
  double worst = 0;
  for (const Eigen::Vector3d& p : points) {
    Eigen::Vector2d px;
    Jacobian23 J;
    cam_->project(p, &px, &J);
    ASSERT_TRUE(px.allFinite() && J.allFinite()) << p.transpose();
    Jacobian23 Jn;
    const double h = 1e-6 * p.norm();
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d dp = Eigen::Vector3d::Zero();
      dp(k) = h;
      Eigen::Vector2d plus, minus;
      cam_->project(p + dp, &plus);
      cam_->project(p - dp, &minus);
      Jn.col(k) = (plus - minus) / (2 * h);
    }
    const double rel = (J - Jn).norm() / J.norm();
    worst = std::max(worst, rel);
    ASSERT_LE(rel, 1e-5) << "at " << p.transpose() << "\nJ\n" << J << "\nnumeric\n" << Jn;
  }
  std::cout << GetParam().name << ": worst relative Jacobian error " << worst << "\n";
}

TEST_P(ModelTest, ProjectFailsBeyondMaxAngle) {
  for (double extra : {1e-4, 1e-2, 0.2}) {
    for (double az = 0; az < 2 * M_PI; az += 0.3) {
      const double a = cam_->max_angle() + extra;
      if (a >= M_PI) continue;
      Eigen::Vector2d px(-1, -1);
      EXPECT_FALSE(cam_->project(bearing_at(a, az), &px)) << "angle " << a << " az " << az;
    }
  }
}

TEST_P(ModelTest, UnprojectFailsJustOutsideTheRim) {
  // Step 1 px outwards from the rim's pixel: that pixel must be outside the field of view.
  int tested = 0;
  for (double az = 0; az < 2 * M_PI; az += 0.25) {
    Eigen::Vector2d rim, centre;
    cam_->project(bearing_at(cam_->max_angle(), az), &rim);
    cam_->project(Eigen::Vector3d::UnitZ(), &centre);
    const Eigen::Vector2d outside = rim + (rim - centre).normalized();
    Eigen::Vector3d b;
    EXPECT_FALSE(cam_->unproject(outside, &b)) << "az " << az;
    const Eigen::Vector2d inside = rim - (rim - centre).normalized();
    EXPECT_TRUE(cam_->unproject(inside, &b)) << "az " << az;
    ++tested;
  }
  EXPECT_GT(tested, 20);
}

TEST_P(ModelTest, AxesPointTheRightWay) {
  Eigen::Vector2d c, right, down;
  cam_->project(Eigen::Vector3d(0, 0, 1), &c);
  cam_->project(Eigen::Vector3d(0.2, 0, 1), &right);
  cam_->project(Eigen::Vector3d(0, 0.2, 1), &down);
  EXPECT_GT(right.x() - c.x(), 20);
  EXPECT_LT(std::abs(right.y() - c.y()), 1);
  EXPECT_GT(down.y() - c.y(), 20);
  EXPECT_LT(std::abs(down.x() - c.x()), 1);
}

TEST_P(ModelTest, CloneProjectsTheSame) {
  const std::unique_ptr<CameraModel> copy = cam_->clone();
  EXPECT_EQ(copy->model_name(), cam_->model_name());
  EXPECT_EQ(copy->max_angle(), cam_->max_angle());
  EXPECT_EQ(copy->parameters(), cam_->parameters());
  const Eigen::Vector3d p(0.3, -0.2, 1.1);
  Eigen::Vector2d a, b;
  cam_->project(p, &a);
  copy->project(p, &b);
  EXPECT_EQ(a, b);
}

TEST_P(ModelTest, ValidMaskShape) {
  const cv::Mat mask = cam_->valid_mask();
  ASSERT_EQ(mask.type(), CV_8U);
  ASSERT_EQ(mask.rows, kH);
  ASSERT_EQ(mask.cols, kW);
  int count = 0;
  for (int v = 0; v < kH; ++v) {
    for (int u = 0; u < kW; ++u) {
      const uchar m = mask.at<uchar>(v, u);
      ASSERT_TRUE(m == 0 || m == 255);
      count += m == 255;
    }
  }
  Eigen::Vector2d centre;
  cam_->project(Eigen::Vector3d::UnitZ(), &centre);
  EXPECT_EQ(mask.at<uchar>(std::lround(centre.y()), std::lround(centre.x())), 255);
  if (!GetParam().circle_in_sensor) {
    EXPECT_EQ(count, kW * kH);
    return;
  }
  for (auto [u, v] : {std::pair{0, 0}, {kW - 1, 0}, {0, kH - 1}, {kW - 1, kH - 1}}) {
    EXPECT_EQ(mask.at<uchar>(v, u), 0) << u << "," << v;
  }
  // The rim projected at many azimuths encloses the valid region: compare areas (shoelace).
  double area = 0;
  Eigen::Vector2d prev;
  constexpr int kN = 3600;
  for (int i = 0; i <= kN; ++i) {
    Eigen::Vector2d rim;
    cam_->project(bearing_at(cam_->max_angle(), 2 * M_PI * i / kN), &rim);
    ASSERT_TRUE(cam_->in_image(rim));
    if (i > 0) area += prev.x() * rim.y() - rim.x() * prev.y();
    prev = rim;
  }
  area = std::abs(area) / 2;
  std::cout << GetParam().name << ": " << count << " valid pixels, rim encloses " << area << "\n";
  EXPECT_NEAR(count, area, 0.01 * area);
}

std::string case_name(const ::testing::TestParamInfo<Case>& param_info) {
  return param_info.param.name;
}

INSTANTIATE_TEST_SUITE_P(Models, ModelTest, ::testing::ValuesIn(cases()), case_name);

// Models wider than 180°: bearings behind the camera's plane (z < 0) project and come back, up
// to 200°.
TEST(WideModels, BearingsBehindTheImagePlane) {
  KannalaBrandtParams kb = kb_params();
  kb.fx = kb.fy = 120;
  DoubleSphereParams ds = ds_params();
  ds.fx = ds.fy = 100;
  std::vector<std::unique_ptr<CameraModel>> cams;
  cams.push_back(make_kb());
  cams.push_back(make_ocam());
  cams.push_back(make_ds());
  cams.push_back(std::make_unique<KannalaBrandtCamera>(kW, kH, kb, 200.0));
  cams.push_back(std::make_unique<OCamCamera>(kW, kH, ocam_params(), 200.0));
  cams.push_back(std::make_unique<DoubleSphereCamera>(kW, kH, ds, 200.0));
  std::mt19937 rng(3);
  for (size_t k = 0; k < cams.size(); ++k) {
    const CameraModel& cam = *cams[k];
    if (k >= 3) {
      EXPECT_NEAR(cam.fov_deg(), 200.0, 1e-9) << cam.model_name();
    }
    const double tol = cam.model_name() == "ocam" ? 1e-5 : 1e-9;
    int in_image = 0;
    for (int i = 0; i < 500; ++i) {
      const Eigen::Vector3d b = random_bearing(rng, cam.max_angle() - 1e-4, M_PI / 2 + 1e-3);
      ASSERT_LT(b.z(), 0);
      Eigen::Vector2d px(-1e9, -1e9);
      const bool ok = cam.project(b, &px);
      if (!cam.in_image(px)) continue;  // the 200° circles overflow the sensor's height
      ++in_image;
      ASSERT_TRUE(ok) << cam.model_name() << " " << b.transpose();
      Eigen::Vector3d back;
      ASSERT_TRUE(cam.unproject(px, &back)) << cam.model_name();
      EXPECT_LT(back.z(), 0);
      EXPECT_LT(angle_between(b, back), tol) << cam.model_name();
    }
    EXPECT_GT(in_image, 200) << cam.model_name();
  }
}

TEST(KannalaBrandt, MatchesOpenCvFisheye) {
  const KannalaBrandtParams p = kb_params();
  const KannalaBrandtCamera cam(kW, kH, p, 190.0);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> depth(0.2, 50.0);
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 5000; ++i) {
    const Eigen::Vector3d b = random_bearing(rng, 89.9 * kDeg) * depth(rng);
    pts.emplace_back(b.x(), b.y(), b.z());
  }
  pts.emplace_back(0, 0, 2);  // the axis itself
  const cv::Matx33d K(p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1);
  const cv::Vec4d D(p.k1, p.k2, p.k3, p.k4);
  std::vector<cv::Point2d> ref;
  cv::fisheye::projectPoints(pts, ref, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D);
  double worst = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    Eigen::Vector2d px;
    cam.project(Eigen::Vector3d(pts[i].x, pts[i].y, pts[i].z), &px);
    worst = std::max(worst, (px - Eigen::Vector2d(ref[i].x, ref[i].y)).norm());
  }
  std::cout << "kannala_brandt vs cv::fisheye: worst " << worst << " px\n";
  EXPECT_LE(worst, 1e-6);
}

TEST(KannalaBrandt, MaxAngleStopsWhereThePolynomialFolds) {
  KannalaBrandtParams p = kb_params();
  p.k1 = -0.3;  // θd' = 1 - 0.9 θ² vanishes at θ = 1/√0.9
  p.k2 = p.k3 = p.k4 = 0;
  const KannalaBrandtCamera cam(kW, kH, p, 190.0);
  const double fold = 1 / std::sqrt(0.9);
  EXPECT_LT(cam.max_angle(), fold);
  EXPECT_GT(cam.max_angle(), fold - 1e-4);
  // The default field of view is 180°.
  EXPECT_NEAR(KannalaBrandtCamera(kW, kH, kb_params(), 0).fov_deg(), 180.0, 1e-9);
}

TEST(PinholeRadTan, MatchesOpenCvProjectPoints) {
  const PinholeRadTanParams p = pinhole_params();
  const PinholeRadTanCamera cam(kW, kH, p, 0.0);
  EXPECT_NEAR(cam.max_angle(), 60 * kDeg, 1e-12);  // default 120°
  std::mt19937 rng(9);
  std::vector<cv::Point3d> pts;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d b = random_bearing(rng, cam.max_angle());
    pts.emplace_back(b.x(), b.y(), b.z());
  }
  const cv::Matx33d K(p.fx, 0, p.cx, 0, p.fy, p.cy, 0, 0, 1);
  const std::vector<double> D{p.k1, p.k2, p.p1, p.p2, p.k3};
  std::vector<cv::Point2d> ref;
  cv::projectPoints(pts, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, D, ref);
  double worst = 0;
  for (size_t i = 0; i < pts.size(); ++i) {
    Eigen::Vector2d px;
    cam.project(Eigen::Vector3d(pts[i].x, pts[i].y, pts[i].z), &px);
    worst = std::max(worst, (px - Eigen::Vector2d(ref[i].x, ref[i].y)).norm());
  }
  EXPECT_LE(worst, 1e-6);
  Eigen::Vector2d px;
  EXPECT_FALSE(cam.project(Eigen::Vector3d(0.1, 0, -1), &px));
  EXPECT_FALSE(cam.project(Eigen::Vector3d(1, 0, 0), &px));
}

TEST(DoubleSphere, DefaultFieldOfViewIsWhatTheParametersAllow) {
  const DoubleSphereParams p = ds_params();
  const DoubleSphereCamera cam(kW, kH, p, 0.0);
  const double w1 = (1 - p.alpha) / p.alpha;
  const double w2 = (w1 + p.xi) / std::sqrt(2 * w1 * p.xi + p.xi * p.xi + 1);
  EXPECT_NEAR(cam.max_angle(), std::acos(-w2), 1e-5);
  EXPECT_GT(cam.fov_deg(), 195.0);
  // A field of view beyond the model's is cut to it.
  EXPECT_NEAR(DoubleSphereCamera(kW, kH, p, 359.0).max_angle(), cam.max_angle(), 1e-12);
}

// The documented mapping from OCamCalib's (row, column) conventions, written the way OCamCalib's
// own cam2world reads: centre (xc, yc) = (row, column), A on (row, column), z = ss(ρ).
TEST(OCam, FollowsOCamCalibConventions) {
  const OCamParams p = ocam_params();
  const OCamCamera cam(kW, kH, p, 185.0);
  const double xc = p.cy, yc = p.cx;  // as calib_results.txt would hold them
  for (auto [row, col] : {std::pair{237.6, 322.4}, {100.0, 200.0}, {350.0, 450.0}, {50.5, 330.0}}) {
    const double det = p.c - p.d * p.e;
    const double xp = ((row - xc) - p.d * (col - yc)) / det;
    const double yp = (-p.e * (row - xc) + p.c * (col - yc)) / det;
    const double rho = std::hypot(xp, yp);
    double zp = 0;
    for (size_t i = p.poly.size(); i-- > 0;) zp = zp * rho + p.poly[i];
    const Eigen::Vector3d ocam_point = Eigen::Vector3d(xp, yp, zp).normalized();
    Eigen::Vector3d b;
    ASSERT_TRUE(cam.unproject(Eigen::Vector2d(col, row), &b));
    // OCamCalib x is down (Valet y), y is right (Valet x), z points away from the scene.
    EXPECT_NEAR(b.x(), ocam_point.y(), 1e-12);
    EXPECT_NEAR(b.y(), ocam_point.x(), 1e-12);
    EXPECT_NEAR(b.z(), -ocam_point.z(), 1e-12);
    Eigen::Vector2d px;
    ASSERT_TRUE(cam.project(b, &px));
    EXPECT_NEAR(px.x(), col, 1e-3);
    EXPECT_NEAR(px.y(), row, 1e-3);
  }
  Eigen::Vector3d b;
  ASSERT_TRUE(cam.unproject(Eigen::Vector2d(p.cx, p.cy), &b));
  EXPECT_NEAR(angle_between(b, Eigen::Vector3d::UnitZ()), 0, 1e-12);
}

TEST(OCam, InversePolynomialFit) {
  const OCamParams p = ocam_params();
  const OCamParams fitted = fit_ocam_inverse_poly(p, kW, kH, 185.0);
  ASSERT_FALSE(fitted.inv_poly.empty());
  EXPECT_LE(fitted.inv_poly.size(), 21u);
  EXPECT_EQ(fitted.inv_poly[0], 0.0);
  EXPECT_EQ(fitted.poly, p.poly);
  std::cout << "ocam: inverse polynomial degree " << fitted.inv_poly.size() - 1 << "\n";

  // Worst pixel error of the projection (inv_poly) against exact inversion of the forward poly.
  auto worst_error = [&](const OCamParams& q) {
    const OCamCamera cam(kW, kH, q, 185.0);
    double worst = 0;
    for (double rho = 0; rho <= 240; rho += 0.37) {
      const Eigen::Vector2d px(p.cx + rho, p.cy);
      Eigen::Vector3d b;
      if (!cam.unproject(px, &b)) break;
      Eigen::Vector2d back;
      cam.project(b, &back);
      worst = std::max(worst, (back - px).norm());
    }
    return worst;
  };
  EXPECT_LE(worst_error(fitted), 1e-4);
  // A fixed low degree gives that many coefficients and a visibly worse fit.
  const OCamParams low = fit_ocam_inverse_poly(p, kW, kH, 185.0, 4);
  EXPECT_EQ(low.inv_poly.size(), 5u);
  EXPECT_GT(worst_error(low), 10 * worst_error(fitted));
  // Without inv_poly the constructor fits it.
  const OCamCamera auto_fit(kW, kH, p, 185.0);
  EXPECT_EQ(auto_fit.params().inv_poly, fitted.inv_poly);
}

TEST(OCam, MaxAngleStopsWhereThePolynomialFolds) {
  OCamParams p;
  // ρ f' - f = 100 - 3e-8 ρ⁴ vanishes at ρ = (100 / 3e-8)^¼.
  p.poly = {-100.0, 0.0, 0.0, 0.0, -1e-8};
  p.cx = 320;
  p.cy = 240;
  const OCamCamera cam(kW, kH, p, 185.0);
  const double rho = std::pow(100 / 3e-8, 0.25);
  const double fold = std::atan2(rho, 100 + 1e-8 * std::pow(rho, 4));
  EXPECT_LT(cam.max_angle(), fold);
  EXPECT_GT(cam.max_angle(), fold - 1e-4);
}

}  // namespace
}  // namespace valet::camera
