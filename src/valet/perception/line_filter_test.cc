// The line filter on synthetic stripes: the centre of a peak-valley pair must land within
// 0.5 px of the true line centre for several widths and sub-pixel positions, with noise, glare
// ramps and shadows; plain edges must give no line points.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include <opencv2/imgproc.hpp>

#include "valet/perception/line_filter.h"
#include "valet/perception/lines.h"

namespace valet::perception {
namespace {

// A bright line [c - w/2, c + w/2] on a floor, sampled by pixel-area coverage, plus a ramp.
std::vector<float> stripe(int n, double c, double w, double floor, double line, double ramp,
                          std::mt19937& rng, double noise) {
  std::normal_distribution<double> nd(0.0, noise);
  std::vector<float> s(n);
  for (int i = 0; i < n; ++i) {
    const double lo = std::max(i - 0.5, c - w / 2), hi = std::min(i + 0.5, c + w / 2);
    const double cover = std::max(0.0, hi - lo);
    s[i] = static_cast<float>(floor + ramp * i + (line - floor) * cover + nd(rng));
  }
  return s;
}

TEST(LineFilter, CentreWithinHalfPixelForSeveralWidths) {
  std::mt19937 rng(7);
  LineFilterOptions opt;
  opt.window = 8;
  for (double w : {3.0, 4.5, 6.0, 8.0, 11.0, 15.0}) {
    for (double frac : {0.0, 0.25, 0.5, 0.8}) {
      const double c = 60.0 + frac;
      const auto s = stripe(128, c, w, 90, 170, 0.3, rng, 2.0);
      const auto r = line_filter_response(s.data(), nullptr, 128, opt.window);
      const auto hits = find_line_centers(r, 15.0, opt);
      ASSERT_EQ(hits.size(), 1u) << "width " << w << " offset " << frac;
      EXPECT_NEAR(hits[0].center, c, 0.5) << "width " << w;
      EXPECT_NEAR(hits[0].width, std::max(w, 1.0 * opt.window), 0.5 * w + 2.0);
    }
  }
}

TEST(LineFilter, EdgesAndDarkLinesGiveNoPoints) {
  std::mt19937 rng(3);
  LineFilterOptions opt;
  std::vector<float> step(128);
  for (int i = 0; i < 128; ++i) step[i] = i < 64 ? 60.f : 180.f;
  EXPECT_TRUE(
      find_line_centers(line_filter_response(step.data(), nullptr, 128, 8), 10, opt).empty());
  const auto dark = stripe(128, 64, 8, 170, 60, 0, rng, 1.0);
  EXPECT_TRUE(
      find_line_centers(line_filter_response(dark.data(), nullptr, 128, 8), 10, opt).empty());
}

TEST(LineFilter, MaskedSamplesPoisonTheirWindows) {
  std::vector<float> s(100, 50.f);
  std::vector<unsigned char> valid(100, 1);
  for (int i = 40; i < 60; ++i) {
    s[i] = 0.f;  // a black vehicle mask next to bright floor
    valid[i] = 0;
  }
  const auto r = line_filter_response(s.data(), valid.data(), 100, 8);
  for (int i = 32; i < 68; ++i) EXPECT_EQ(r[i], 0.f) << i;
}

TEST(LineFilter, ImageWithGlareAndShadowFindsBothLines) {
  // A vertical and a horizontal line across a strong glare blob and a shadow band.
  cv::Mat img(240, 240, CV_8U);
  std::mt19937 rng(11);
  std::normal_distribution<double> nd(0, 3);
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      double v = 80 + 120 * std::exp(-((x - 170.0) * (x - 170.0) + (y - 60.0) * (y - 60.0)) /
                                     (2 * 40.0 * 40.0));
      if (x < 70) v *= 0.45;  // shadow
      img.at<unsigned char>(y, x) = cv::saturate_cast<unsigned char>(v + nd(rng));
    }
  }
  cv::Mat lines = img.clone();
  cv::rectangle(lines, cv::Rect(118, 0, 9, 240), cv::Scalar(255), cv::FILLED);  // centre 122
  cv::Mat paint(img.size(), CV_8U, cv::Scalar(0));
  cv::rectangle(paint, cv::Rect(0, 178, 240, 9), cv::Scalar(1), cv::FILLED);  // centre 182
  for (int y = 0; y < img.rows; ++y) {
    for (int x = 0; x < img.cols; ++x) {
      if (paint.at<unsigned char>(y, x)) {
        lines.at<unsigned char>(y, x) =
            cv::saturate_cast<unsigned char>(img.at<unsigned char>(y, x) * 1.6 + 25);
      }
    }
  }
  LineFilterOptions opt;
  opt.window = 9;
  const auto res = detect_line_points(lines, cv::Mat(), opt);
  int vert = 0, horiz = 0, stray = 0;
  for (const auto& p : res.points) {
    if (p.axis == ScanAxis::kRows && std::abs(p.x - 122.0) < 1.0) {
      ++vert;
    } else if (p.axis == ScanAxis::kCols && std::abs(p.y - 182.0) < 1.0) {
      ++horiz;
    } else {
      ++stray;
    }
  }
  EXPECT_GT(vert, 200);   // almost every row, shadow and glare included
  EXPECT_GT(horiz, 200);  // across the shadow boundary too
  EXPECT_LT(stray, 20);
  const auto segs = fit_line_segments(res.points, LineFitOptions());
  ASSERT_GE(segs.size(), 2u);
  EXPECT_GT(segs[0].length, 200);
  EXPECT_GT(segs[1].length, 200);
}

TEST(LineEnds, TrimmedToThePaintAndExtendedToIt) {
  // A horizontal painted line from x = 40 to 139 on a noisy floor; segment a overshoots it by
  // 14 px (a merged bit of texture), segment b stops 3 px short (scan-line quantization).
  cv::Mat img(100, 200, CV_8U);
  cv::randn(img, 90, 4);
  cv::rectangle(img, cv::Rect(40, 46, 100, 8), cv::Scalar(200), cv::FILLED);
  LineSegment a, b;
  for (LineSegment* s : {&a, &b}) {
    s->dir = {1, 0};
    s->width = 8;
    s->contrast = 100;
  }
  a.p0 = {40, 49.5};
  a.p1 = {153, 49.5};
  b.p0 = {43, 49.5};
  b.p1 = {139, 49.5};
  a.length = 113;
  b.length = 96;
  std::vector<LineSegment> segs = {a, b};
  refine_segment_ends(segs, img, cv::Mat(), 30, 6);
  EXPECT_NEAR(segs[0].p1.x(), 139, 1.5);
  EXPECT_NEAR(segs[0].p0.x(), 40, 1.5);
  EXPECT_NEAR(segs[1].p0.x(), 40, 1.5);
  EXPECT_NEAR(segs[1].length, 99, 2.5);
}

// A noisy floor with paint pieces [x0, x1) 8 px tall on row y..y+7, and the fitted segment
// along row y + 3.5 from x0 to x1 (the fit of the solid piece).
cv::Mat paint_pieces(std::initializer_list<std::pair<int, int>> pieces, int y) {
  cv::Mat img(100, 200, CV_8U);
  cv::randn(img, 90, 4);
  for (const auto& [x0, x1] : pieces) {
    cv::rectangle(img, cv::Rect(x0, y, x1 - x0, 8), cv::Scalar(200), cv::FILLED);
  }
  return img;
}

LineSegment horizontal_segment(double x0, double x1, double y) {
  LineSegment s;
  s.dir = {1, 0};
  s.width = 8;
  s.contrast = 100;
  s.p0 = {x0, y};
  s.p1 = {x1, y};
  s.length = x1 - x0;
  return s;
}

TEST(LineEnds, WornPaintBridgedAcrossShortGapsOnly) {
  // Solid paint from x = 80 to 179; before it worn pieces [62, 72) and [40, 55) with 7-8 px of
  // floor between, and a last piece [10, 20) 20 px farther on.
  const cv::Mat img = paint_pieces({{80, 180}, {62, 72}, {40, 55}, {10, 20}}, 46);
  const LineSegment s = horizontal_segment(80, 179, 49.5);
  std::vector<LineSegment> plain = {s}, bridged = {s};
  refine_segment_ends(plain, img, cv::Mat(), 30, 6);
  EXPECT_NEAR(plain[0].p0.x(), 80, 1.5);  // without bridging the end stays at the solid paint
  refine_segment_ends(bridged, img, cv::Mat(), 30, 6, 70, 12);
  EXPECT_NEAR(bridged[0].p0.x(), 40, 1.5);  // across both short gaps, not the 20 px one
  EXPECT_NEAR(bridged[0].p1.x(), 179, 1.5);
  // The same pieces past a longer floor gap than allowed: not joined.
  std::vector<LineSegment> strict = {s};
  refine_segment_ends(strict, img, cv::Mat(), 30, 6, 70, 5);
  EXPECT_NEAR(strict[0].p0.x(), 80, 1.5);
}

TEST(LineEnds, AWornLineBridgesFartherThanASolidOne) {
  // Two lines from x = 80 to 179, one solid (row 30), one worn (row 70: floor at 100-105,
  // 130-135 and 160-165); before both, paint at [50, 70) and [20, 40) with 10 px of floor
  // between. Bridging reaches 40 px: the solid line's end gets to 50, the worn one's to 20.
  cv::Mat img(100, 200, CV_8U);
  cv::randn(img, 90, 4);
  for (const auto& [x0, x1] : {std::pair{80, 180}, {50, 70}, {20, 40}}) {
    cv::rectangle(img, cv::Rect(x0, 26, x1 - x0, 8), cv::Scalar(200), cv::FILLED);
  }
  for (const auto& [x0, x1] :
       {std::pair{80, 100}, {106, 130}, {136, 160}, {166, 180}, {50, 70}, {20, 40}}) {
    cv::rectangle(img, cv::Rect(x0, 66, x1 - x0, 8), cv::Scalar(200), cv::FILLED);
  }
  std::vector<LineSegment> segs(2);
  for (int k = 0; k < 2; ++k) {
    segs[k].dir = {1, 0};
    segs[k].width = 8;
    segs[k].contrast = 100;
    segs[k].p0 = {80, k == 0 ? 29.5 : 69.5};
    segs[k].p1 = {179, k == 0 ? 29.5 : 69.5};
    segs[k].length = 99;
  }
  refine_segment_ends(segs, img, cv::Mat(), 30, 6, 40, 12);
  EXPECT_NEAR(segs[0].p0.x(), 50, 1.5);
  EXPECT_NEAR(segs[1].p0.x(), 20, 1.5);
}

TEST(LineEnds, PaintShareCountedUpToTheNewEndOnly) {
  // Solid paint from x = 80 to 179; before it worn pieces [70, 74), [62, 66), [54, 58): half
  // paint up to x = 54, then floor. Bridging 40 px with gaps of at most 12 px: the end moves to
  // 54. (Counted over the floor beyond too, until the gap ends the search at 42, the share
  // would be 12 of 38 px, under the third asked, and the end would stay at 80.)
  const cv::Mat img = paint_pieces({{80, 180}, {70, 74}, {62, 66}, {54, 58}}, 46);
  std::vector<LineSegment> segs = {horizontal_segment(80, 179, 49.5)};
  refine_segment_ends(segs, img, cv::Mat(), 30, 6, 40, 12);
  EXPECT_NEAR(segs[0].p0.x(), 54, 1.5);
}

// A segment from a to b with the given width and contrast.
LineSegment segment(const Eigen::Vector2d& a, const Eigen::Vector2d& b, double width = 8) {
  LineSegment s;
  s.p0 = a;
  s.p1 = b;
  s.length = (b - a).norm();
  s.dir = (b - a) / s.length;
  s.width = width;
  s.contrast = 100;
  return s;
}

TEST(LineFamilies, WornPieceFittedOffTurnedToItsLotsLinesAndBridgedToTheEnd) {
  // A long line (row 16-23) and, below it, a worn one (rows 66-73): solid from x = 100 to 139,
  // then pieces [80, 90) and [60, 70) before it. The solid part was fitted 5 degrees off, as a
  // short fit over noisy points of worn paint can be; along that direction the bridging search
  // leaves the paint before the pieces. Turned, it runs down the paint's middle.
  cv::Mat img(100, 200, CV_8U);
  cv::randn(img, 90, 4);
  for (const auto& [x0, x1] : {std::pair{100, 140}, {80, 90}, {60, 70}}) {
    cv::rectangle(img, cv::Rect(x0, 66, x1 - x0, 8), cv::Scalar(200), cv::FILLED);
  }
  cv::rectangle(img, cv::Rect(10, 16, 180, 8), cv::Scalar(200), cv::FILLED);
  cv::GaussianBlur(img, img, {0, 0}, 2.0);  // paint in an AVM is brightest down its middle
  const double t = std::tan(5.0 * M_PI / 180.0) * 20;
  const std::vector<LineSegment> fitted = {segment({10, 19.5}, {189, 19.5}),
                                           segment({100, 69.5 + t}, {139, 69.5 - t})};
  std::vector<LineSegment> as_fitted = fitted, turned = fitted;
  refine_segment_ends(as_fitted, img, cv::Mat(), 30, 6, 70, 12);
  EXPECT_GT(as_fitted[1].p0.x(), 75) << "the test no longer builds the case it guards";
  EXPECT_EQ(align_to_line_families(turned, img, cv::Mat(), 60, 6), 1);
  ASSERT_EQ(turned.size(), 2u);
  EXPECT_NEAR(turned[1].dir.y(), 0, 1e-9);
  EXPECT_NEAR(turned[1].mid().y(), 69.5, 1e-9);  // about its centre
  refine_segment_ends(turned, img, cv::Mat(), 30, 6, 70, 12);
  EXPECT_NEAR(turned[1].p0.x(), 60, 1.5);
  // Farther off than max_deg, or long itself: left as fitted.
  std::vector<LineSegment> strict = fitted;
  EXPECT_EQ(align_to_line_families(strict, img, cv::Mat(), 60, 4), 0);
  EXPECT_EQ(align_to_line_families(strict, img, cv::Mat(), 30, 6), 0);
}

TEST(LineFamilies, MarkAtItsOwnAngleKeepsItAndASecondFitOfALineGoes) {
  // A bar painted 5 degrees off the lot's long line is read brighter along its own direction
  // than along the family's: it keeps its direction. A second, shorter fit of the long line
  // (1 px off it, 3 degrees turned, overlapping it) is dropped; the long one spans both.
  cv::Mat img(100, 200, CV_8U);
  cv::randn(img, 90, 4);
  cv::rectangle(img, cv::Rect(10, 16, 150, 8), cv::Scalar(200), cv::FILLED);
  const double t = std::tan(5.0 * M_PI / 180.0) * 30;
  cv::line(img, cv::Point2d(70, 70 + t), cv::Point2d(130, 70 - t), cv::Scalar(200), 8);
  cv::GaussianBlur(img, img, {0, 0}, 2.0);
  const double u = std::tan(3.0 * M_PI / 180.0) * 40;
  std::vector<LineSegment> segs = {segment({10, 19.5}, {159, 19.5}),
                                   segment({70, 70 + t}, {130, 70 - t}),
                                   segment({110, 20.5 + u}, {190, 20.5 - u})};
  align_to_line_families(segs, img, cv::Mat(), 100, 6);
  ASSERT_EQ(segs.size(), 2u);
  EXPECT_NEAR(segs[0].p0.x(), 10, 1e-9);
  EXPECT_NEAR(segs[0].p1.x(), 190, 0.5);  // (the second fit may have been turned first)
  EXPECT_NEAR(segs[1].dir.y(), -std::sin(5.0 * M_PI / 180.0), 1e-3);
}

TEST(LineFilter, LeavesASquareImageAndItsMaskUntouched) {
  // The vertical filter scans a transposed copy; with a square image the copy must not be the
  // caller's own buffer (later steps read the image and mask as they were).
  cv::Mat img(64, 64, CV_8U);
  cv::randu(img, 0, 255);
  cv::Mat mask(64, 64, CV_8U, cv::Scalar(255));
  mask(cv::Rect(0, 0, 40, 10)).setTo(0);
  const cv::Mat img0 = img.clone(), mask0 = mask.clone();
  LineFilterOptions opt;
  opt.window = 5;
  detect_line_points(img, mask, opt);
  EXPECT_EQ(cv::norm(img, img0, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(mask, mask0, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace valet::perception
