#pragma once
// From definite line points to straight painted-line segments, without Hough or RANSAC: points
// are chained scan line by scan line (each filter's own axis), chains are split where a
// total-least-squares fit stops explaining them (curves, corners), and collinear pieces (dashed
// or broken lines, and 45-degree lines seen by both filters) are merged and refitted.
#include <Eigen/Core>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/perception/line_filter.h"

namespace valet::perception {

struct LineSegment {
  Eigen::Vector2d p0, p1;  // end points, px (projections of the extreme points on the fit)
  Eigen::Vector2d dir;     // unit, p0 -> p1
  double length = 0;       // px
  double width = 0;        // painted width across the line, px (median)
  double contrast = 0;     // median filter contrast, grey levels
  double rms = 0;          // TLS residual, px
  int support = 0;         // number of line points
  // Paint contrast read on the image near each end (p0, p1), grey levels: centre over the
  // brighter side, median over the last metre or so; -1 when not measured
  // (refine_segment_ends fills it).
  float end_contrast[2] = {-1.f, -1.f};
  Eigen::Vector2d normal() const { return {-dir.y(), dir.x()}; }
  // Signed distance of p from the infinite line.
  double offset(const Eigen::Vector2d& p) const { return normal().dot(p - p0); }
  // Position of p along the line, 0 at p0.
  double along(const Eigen::Vector2d& p) const { return dir.dot(p - p0); }
  Eigen::Vector2d mid() const { return 0.5 * (p0 + p1); }
};

struct LineFitOptions {
  double link_tolerance = 2.0;  // px, lateral step accepted between consecutive scan lines
  int max_gap = 3;              // scan lines a chain may skip
  int min_points = 12;          // chains shorter than this are noise
  double max_deviation = 2.0;   // px, split a chain where the fit is worse than this
  double min_length = 24.0;     // px, shortest segment kept
  double merge_angle_deg = 4.0;
  double merge_offset = 3.0;   // px, lateral distance for collinear merging
  double merge_gap = 40.0;     // px, longest gap bridged along the line
  double min_coverage = 0.55;  // a merged line's pieces cover at least this share of it
};

std::vector<LineSegment> fit_line_segments(const std::vector<LinePoint>& points,
                                           const LineFitOptions& opt);

// Painted lines of a lot run in a few directions, and a long line's fitted direction is good
// to a fraction of a degree; a short piece of worn paint, fitted over few noisy points, can be
// several degrees off, and then a search along it for the rest of its line (the bridging of
// refine_segment_ends) leaves the paint. Each segment shorter than long_px is turned about its
// centre to the direction of the long segment nearest its own, if that is within max_deg and
// the paint of `gray` (CV_8U; empty: not checked) is as bright along the turned line. A
// turned piece lying along a longer segment (overlapping it, offset within half a line width)
// is a second fit of the same paint: it is dropped, the longer one spanning both. Returns the
// number of segments turned.
int align_to_line_families(std::vector<LineSegment>& segs, const cv::Mat& gray, const cv::Mat& roi,
                           double long_px, double max_deg);

// Moves each segment's ends to where the paint ends in `gray` (CV_8U), read along the fitted
// centre line: the fit's extreme points sit on every scanned line only (every 2nd row or
// column), and a line merged with a collinear bit of floor texture (paver joints) overshoots.
// An end is trimmed inward (at most max_trim px) past samples that are not brighter than the
// floor on both sides, or extended outward (at most max_extend px, inside `roi`) while they
// are. A sample is paint when its centre beats both sides by 0.4 x the segment's contrast.
// With max_bridge > 0 an end then goes on outward across gaps of floor of at most max_gap_px
// (worn paint), to the last run of paint within max_bridge (twice that for a line that is
// itself worn: floor along a tenth of its length or more), if a third of the way is paint.
void refine_segment_ends(std::vector<LineSegment>& segs, const cv::Mat& gray, const cv::Mat& roi,
                         double max_trim, double max_extend, double max_bridge = 0,
                         double max_gap_px = 0);

}  // namespace valet::perception
