#include "valet/perception/perturb.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

namespace valet::perception {
namespace {

using Kind = Perturbation::Kind;

// A grey image with one bright dot at `dot` and a black box (unseen) in the middle.
cv::Mat dot_image(const Eigen::Vector2d& dot) {
  cv::Mat img(300, 400, CV_8UC3, cv::Scalar::all(100));
  cv::rectangle(img, cv::Rect(180, 120, 40, 60), cv::Scalar::all(0), cv::FILLED);
  cv::circle(img, cv::Point(static_cast<int>(dot.x()), static_cast<int>(dot.y())), 2,
             cv::Scalar::all(255), cv::FILLED);
  return img;
}

Eigen::Vector2d brightest(const cv::Mat& bgr) {
  cv::Mat g;
  cv::cvtColor(bgr, g, cv::COLOR_BGR2GRAY);
  cv::GaussianBlur(g, g, cv::Size(5, 5), 1.5);
  cv::Point mx;
  cv::minMaxLoc(g, nullptr, nullptr, nullptr, &mx);
  return {mx.x, mx.y};
}

TEST(Perturb, LabelsMoveWithTheImage) {
  const Eigen::Vector2d dot(310, 70);
  const cv::Mat img = dot_image(dot);
  for (const Perturbation p : {Perturbation{Kind::kRotate, 30}, Perturbation{Kind::kRotate, -15},
                               Perturbation{Kind::kFlip, 0}, Perturbation{Kind::kGain, 1.3}}) {
    const cv::Mat out = perturb_image(img, p, 1);
    const Eigen::Vector2d moved = perturb_point(dot, p, img.size());
    EXPECT_LT((brightest(out) - moved).norm(), 1.5) << p.name();
    if (p.kind == Kind::kRotate) {
      EXPECT_GT((moved - dot).norm(), 20.0) << p.name();
    }
  }
}

TEST(Perturb, UnseenPixelsStayBlackAndNoiseFollowsItsSeed) {
  const cv::Mat img = dot_image({50, 50});
  for (const Perturbation& p : standard_perturbations()) {
    if (p.kind == Kind::kRotate || p.kind == Kind::kFlip) continue;
    const cv::Mat out = perturb_image(img, p, 3);
    // Inside the box (one pixel in from its edge) nothing changes; the floor does, except for
    // the image itself.
    const cv::Mat box = out(cv::Rect(181, 121, 38, 58));
    EXPECT_EQ(cv::countNonZero(box.reshape(1)), 0) << p.name();
    const double floor = cv::mean(out(cv::Rect(20, 200, 100, 80)))[0];
    if (p.kind == Kind::kGain || p.kind == Kind::kGamma) {
      EXPECT_GT(std::abs(floor - 100), 5) << p.name();
    }
  }
  const Perturbation noise{Kind::kNoise, 8};
  const cv::Mat a = perturb_image(img, noise, 5), b = perturb_image(img, noise, 5),
                c = perturb_image(img, noise, 6);
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0);
  EXPECT_GT(cv::norm(a, c, cv::NORM_L1), 0);
}

TEST(Perturb, BaysTurnedOutOfTheImageAreDropped) {
  SlotLabels l;
  l.points = {{10, 10}, {200, 150}, {220, 150}};
  l.entrances = {{l.points[0], l.points[1]}, {l.points[1], l.points[2]}};
  l.occupied = {false, true};
  const cv::Size size(400, 300);
  // 45 degrees about the centre takes the corner point (10, 10) out of the image.
  const SlotLabels r = perturb_labels(l, {Kind::kRotate, 45}, size);
  ASSERT_EQ(r.points.size(), 2u);
  ASSERT_EQ(r.entrances.size(), 1u);
  EXPECT_TRUE(r.occupied[0]);
  // A mirror keeps everything, mirrored.
  const SlotLabels m = perturb_labels(l, {Kind::kFlip, 0}, size);
  ASSERT_EQ(m.entrances.size(), 2u);
  EXPECT_DOUBLE_EQ(m.entrances[0][0].x(), 389.0);
}

}  // namespace
}  // namespace valet::perception
