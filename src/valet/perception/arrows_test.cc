// Arrows: the 10-consecutive-frames rule and its suspension while turning; the classification
// of synthetic left, right and straight arrows, including under a glare blob.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <opencv2/imgproc.hpp>

#include "valet/perception/arrows.h"

namespace valet::perception {
namespace {

TEST(ArrowCommandFilter, TenConsecutiveFramesIssueOneCommand) {
  ArrowCommandFilter f(10);
  for (int i = 0; i < 9; ++i) EXPECT_FALSE(f.update(ArrowDirection::kLeft, false)) << i;
  const auto c = f.update(ArrowDirection::kLeft, false);
  ASSERT_TRUE(c);
  EXPECT_EQ(*c, ArrowDirection::kLeft);
  for (int i = 0; i < 20; ++i) EXPECT_FALSE(f.update(ArrowDirection::kLeft, false));
}

TEST(ArrowCommandFilter, DisagreementOrGapRestartsTheCount) {
  ArrowCommandFilter f(10);
  for (int i = 0; i < 9; ++i) f.update(ArrowDirection::kLeft, false);
  EXPECT_FALSE(f.update(ArrowDirection::kRight, false));
  for (int i = 0; i < 8; ++i) EXPECT_FALSE(f.update(ArrowDirection::kRight, false));
  EXPECT_FALSE(f.update(std::nullopt, false));
  for (int i = 0; i < 9; ++i) EXPECT_FALSE(f.update(ArrowDirection::kRight, false));
  EXPECT_TRUE(f.update(ArrowDirection::kRight, false));
}

TEST(ArrowCommandFilter, SuspendedWhileTurning) {
  ArrowCommandFilter f(10);
  for (int i = 0; i < 30; ++i) EXPECT_FALSE(f.update(ArrowDirection::kRight, true));
  EXPECT_EQ(f.streak(), 0);
  for (int i = 0; i < 9; ++i) EXPECT_FALSE(f.update(ArrowDirection::kRight, false));
  EXPECT_TRUE(f.update(ArrowDirection::kRight, false));
}

// An arrow polygon (shaft + head) pointing along `dir` (unit, image frame) around `c`.
std::vector<cv::Point> arrow_polygon(cv::Point2d c, cv::Point2d dir, double len, double shaft,
                                     double head_w, double head_len) {
  const cv::Point2d n(-dir.y, dir.x);
  const cv::Point2d tail = c - 0.5 * len * dir, tip = c + 0.5 * len * dir;
  const cv::Point2d base = tip - head_len * dir;
  std::vector<cv::Point2d> p = {
      tail + 0.5 * shaft * n,  base + 0.5 * shaft * n, base + 0.5 * head_w * n, tip,
      base - 0.5 * head_w * n, base - 0.5 * shaft * n, tail - 0.5 * shaft * n};
  std::vector<cv::Point> out;
  for (const auto& q : p) out.emplace_back(cvRound(q.x), cvRound(q.y));
  return out;
}

cv::Mat floor_with_arrow(cv::Point2d dir, bool glare, uint32_t seed) {
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar::all(90));
  const double l = std::hypot(dir.x, dir.y);
  dir *= 1.0 / l;
  const auto poly = arrow_polygon({320, 340}, dir, 220, 34, 100, 80);
  cv::fillPoly(img, std::vector<std::vector<cv::Point>>{poly}, cv::Scalar::all(200), cv::LINE_AA);
  // Noise, and glare as reflected light added to paint and floor alike (saturating).
  std::mt19937 rng(seed);
  std::normal_distribution<double> nd(0, 4);
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      double v = img.at<cv::Vec3b>(y, x)[0] + nd(rng);
      if (glare)
        v += 110 *
             std::exp(-((x - 360.0) * (x - 360.0) + (y - 320.0) * (y - 320.0)) / (2 * 55.0 * 55.0));
      img.at<cv::Vec3b>(y, x) = cv::Vec3b::all(cv::saturate_cast<unsigned char>(v));
    }
  }
  return img;
}

TEST(ArrowDetector, ClassifiesLeftRightStraight) {
  const ArrowDetector det;
  struct Case {
    cv::Point2d dir;
    ArrowDirection want;
  };
  const std::vector<Case> cases = {{{-1, 0}, ArrowDirection::kLeft},
                                   {{1, 0}, ArrowDirection::kRight},
                                   {{-1, 0.25}, ArrowDirection::kLeft},
                                   {{1, -0.3}, ArrowDirection::kRight},
                                   {{0, -1}, ArrowDirection::kStraight}};
  uint32_t seed = 1;
  for (bool glare : {false, true}) {
    for (const auto& c : cases) {
      const auto arrows = det.detect(floor_with_arrow(c.dir, glare, seed++));
      ASSERT_FALSE(arrows.empty()) << c.dir << " glare " << glare;
      EXPECT_EQ(arrows[0].direction, c.want) << c.dir << " glare " << glare;
    }
  }
}

TEST(ArrowDetector, PaperEdgeRuleOnLeftArrow) {
  const auto arrows = ArrowDetector().detect(floor_with_arrow({-1, 0}, false, 9));
  ASSERT_FALSE(arrows.empty());
  // Left: the positive-gradient edge's centre is above (smaller image y).
  EXPECT_LT(arrows[0].pos_edge_y, arrows[0].neg_edge_y);
}

TEST(ArrowDetector, PlainRectangleIsNotAnArrow) {
  cv::Mat img(480, 640, CV_8UC3, cv::Scalar::all(90));
  cv::rectangle(img, cv::Rect(200, 300, 240, 40), cv::Scalar::all(220), cv::FILLED);
  EXPECT_TRUE(ArrowDetector().detect(img).empty());
}

}  // namespace
}  // namespace valet::perception
