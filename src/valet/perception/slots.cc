#include "valet/perception/slots.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "valet/geometry/fit.h"

namespace valet::perception {
namespace {

using Eigen::Vector2d;

double cross2(const Vector2d& a, const Vector2d& b) { return a.x() * b.y() - a.y() * b.x(); }

std::optional<Vector2d> intersect(const LineSegment& a, const LineSegment& b) {
  const double den = cross2(a.dir, b.dir);
  if (std::abs(den) < 1e-6) return std::nullopt;
  const double t = cross2(b.p0 - a.p0, b.dir) / den;
  return a.p0 + t * a.dir;
}

// Metric parameters turned into pixels for one image.
struct Px {
  double tol, min_w, max_w, min_par, max_par, depth_perp, depth_par, ppm;
  double lot_ppm;  // pixels per full-size-lot metre
};

// Whether a pixel (rounded) is inside the image and the ROI.
bool inside(const cv::Mat& roi, const Vector2d& p, int margin) {
  const int x = static_cast<int>(std::lround(p.x())), y = static_cast<int>(std::lround(p.y()));
  if (x < margin || y < margin || x >= roi.cols - margin || y >= roi.rows - margin) return false;
  for (int dy = -margin; dy <= margin; dy += std::max(1, margin)) {
    for (int dx = -margin; dx <= margin; dx += std::max(1, margin)) {
      if (!roi.at<unsigned char>(y + dy, x + dx)) return false;
    }
  }
  return true;
}

double sample(const cv::Mat& gray, const Vector2d& p) {
  const int x = std::clamp(static_cast<int>(std::lround(p.x())), 0, gray.cols - 1);
  const int y = std::clamp(static_cast<int>(std::lround(p.y())), 0, gray.rows - 1);
  return gray.at<unsigned char>(y, x);
}

// Whether paint joins a separating line's end `end` (direction `out`, pointing away from the
// line) to the crossing `x` with an entrance line: a real junction is painted all the way,
// while a split line that merely stops near some other line-like mark (a glare streak, a
// lamp's glare dash in the aisle, a neighbouring marking) leaves floor in between. The
// entrance line's own paint (its near edge `edge` px before x along `out`) is no bridge, except
// where the floor left before it is under `min_gap` px: there the edge is too uncertain, and a
// thin line's last pixels before the junction read dim, so the whole way is read. The paint
// level is read just inside the line's end, the floor level beside it.
bool bridged(const cv::Mat& gray, const LineSegment& split, const Vector2d& end,
             const Vector2d& out, const Vector2d& x, double edge, double min_gap) {
  const double full = out.dot(x - end);
  if (full < 2.0) return true;
  const double hw = 0.5 * std::max(2.0, split.width);
  const Vector2d n = split.normal();
  const Vector2d in = end - out * std::max(2.0, hw);
  const double paint = sample(gray, in);
  const double floor_lvl =
      0.5 * (sample(gray, in + n * (hw + 3.0 + hw)) + sample(gray, in - n * (hw + 3.0 + hw)));
  if (paint - floor_lvl < 6.0) return true;  // no contrast to judge by
  // Half the line's own contrast: a glare blob's fringe next to a line end is brighter than
  // the floor, not as bright as paint.
  const double thr = floor_lvl + 0.5 * (paint - floor_lvl);
  // Samples and bright ones over the whole way, and over the part before the edge.
  const double before = full - edge;
  int n_s = 0, n_bright = 0, n_before = 0, bright_before = 0;
  for (double t = 1.0; t < full; t += 1.0) {
    // Across the line's width: the extrapolated centre line may drift a pixel or two.
    const Vector2d c = end + out * t;
    const double v = std::max(
        {sample(gray, c), sample(gray, c + n * (0.5 * hw)), sample(gray, c - n * (0.5 * hw))});
    const bool bright = v >= thr;
    ++n_s;
    n_bright += bright;
    if (t < before) {
      ++n_before;
      bright_before += bright;
    }
  }
  // Painted over at least 30 % of the way.
  auto painted = [](int k, int all) { return all == 0 || k >= 0.3 * all; };
  return painted(n_bright, n_s) && (before < min_gap || painted(bright_before, n_before));
}

// The paint a line carries: contrast times width, since blur (far from the cameras) spreads a
// line, lowering its peak response, without removing paint.
double line_paint(const LineSegment& l) { return l.contrast * std::max(1.0, l.width); }

// Whether two lines carry about as much paint.
bool painted_alike(const LineSegment& a, const LineSegment& b, double ratio = 0.4) {
  const double pa = line_paint(a), pb = line_paint(b);
  return std::min(pa, pb) >= ratio * std::max(pa, pb);
}

// T or L junctions: a separating line (split) ending on an entrance line.
std::vector<MarkingPoint> find_junctions(const std::vector<LineSegment>& segs, const Px& px,
                                         double min_angle_deg, const cv::Mat& gray) {
  std::vector<MarkingPoint> out;
  const double max_cos = std::cos(min_angle_deg * M_PI / 180.0);
  for (int i = 0; i < static_cast<int>(segs.size()); ++i) {
    const LineSegment& a = segs[i];
    for (int j = 0; j < static_cast<int>(segs.size()); ++j) {
      if (i == j) continue;
      const LineSegment& b = segs[j];
      if (std::abs(a.dir.dot(b.dir)) > max_cos) continue;
      const auto x = intersect(a, b);
      if (!x) continue;
      const double ta = a.along(*x), tb = b.along(*x);
      // The crossing must lie on (or just past the end of) the entrance line...
      if (tb < -1.5 * px.tol || tb > b.length + 1.5 * px.tol) continue;
      // ... and the split line must end there, on one side only.
      // The split line's points stop short of the entrance line (the filters lose it where the
      // two lines meet) and may overshoot it by up to half its width.
      const double short_tol = 1.5 * px.tol + 0.5 * b.width;
      const double over_tol = 0.5 * px.tol + 0.5 * b.width;
      Vector2d split_dir;
      // Along the split line, the entrance line's near edge lies this far before the crossing.
      const double edge = 0.5 * b.width / std::max(0.3, std::abs(cross2(a.dir, b.dir)));
      if (ta > -short_tol && ta < over_tol) {
        split_dir = a.dir;
        if (!bridged(gray, a, a.p0, -a.dir, *x, edge, 0.5 * px.tol)) continue;
      } else if (ta < a.length + short_tol && ta > a.length - over_tol) {
        split_dir = -a.dir;
        if (!bridged(gray, a, a.p1, a.dir, *x, edge, 0.5 * px.tol)) continue;
      } else {
        continue;
      }
      // The split line must reach well away from the entrance line.
      if (a.length < 1.5 * px.tol) continue;
      // Both lines are painted alike: a far fainter "entrance line" is some other mark (a
      // glare streak, a stain's edge, texture).
      if (std::min(a.contrast, b.contrast) < 0.4 * std::max(a.contrast, b.contrast)) continue;

      MarkingPoint m;
      m.px = *x;
      m.split_dir = split_dir;
      m.entrance_dir = b.dir;
      m.split = i;
      m.entrance = j;
      out.push_back(m);
    }
  }
  // Keep one junction per place and split direction: the one with the longest lines.
  std::vector<MarkingPoint> kept;
  std::vector<double> weight;
  for (const auto& m : out) {
    const double w = segs[m.split].length + segs[m.entrance].length;
    bool merged = false;
    for (size_t k = 0; k < kept.size(); ++k) {
      if ((kept[k].px - m.px).norm() < px.tol && kept[k].split_dir.dot(m.split_dir) > 0.9) {
        if (w > weight[k]) {
          kept[k] = m;
          weight[k] = w;
        }
        merged = true;
        break;
      }
    }
    if (!merged) {
      kept.push_back(m);
      weight.push_back(w);
    }
  }
  return kept;
}

// Entrance points from separating lines alone (no entrance line seen): the ends nearer the
// vehicle of two parallel lines at a bay's spacing (across a perpendicular or angled bay, along
// a parallel one), where the line through the two ends meets the split lines steeply enough
// for a bay entrance. Template matching later confirms or rejects the pair.
std::vector<MarkingPoint> split_only_points(const std::vector<LineSegment>& segs,
                                            const std::vector<MarkingPoint>& junctions,
                                            const Px& px, const Vector2d& vehicle,
                                            double min_angle_deg, const cv::Mat& roi) {
  std::vector<MarkingPoint> out;
  const double cos_tol = std::cos(6.0 * M_PI / 180.0);
  const double cos_loose = std::cos(14.0 * M_PI / 180.0);
  const double min_sin = std::sin(min_angle_deg * M_PI / 180.0);
  for (int i = 0; i < static_cast<int>(segs.size()); ++i) {
    for (int j = i + 1; j < static_cast<int>(segs.size()); ++j) {
      const LineSegment& a = segs[i];
      const LineSegment& b = segs[j];
      if (a.length < 2.0 * px.tol || b.length < 2.0 * px.tol) continue;
      if (std::abs(a.dir.dot(b.dir)) < cos_loose) continue;
      // Directions 6-14 degrees apart (short worn pieces) or end contrasts 0.2-0.4 apart make a
      // relaxed pair: its bay must match a template more clearly.
      bool relaxed = std::abs(a.dir.dot(b.dir)) < cos_tol;

      const double gap = std::abs(a.offset(b.mid()));
      if (gap < 0.8 * px.min_w) continue;
      // The entrance end of each: the one nearer the vehicle along the line.
      const Vector2d da =
          (a.p0 - vehicle).squaredNorm() < (a.p1 - vehicle).squaredNorm() ? a.p0 : a.p1;
      const Vector2d db =
          (b.p0 - vehicle).squaredNorm() < (b.p1 - vehicle).squaredNorm() ? b.p0 : b.p1;
      // Two lines that are the only evidence of a bay are painted alike where the entrance
      // is (the image's contrast near those ends; farther on a car's shadow may cover one).
      const float ca = a.end_contrast[da == a.p0 ? 0 : 1], cb = b.end_contrast[db == b.p0 ? 0 : 1];
      if (ca > 0 && cb > 0
              ? std::min(ca, cb) < 0.2f * std::max(ca, cb) || !painted_alike(a, b, 0.25)
              : !painted_alike(a, b)) {
        continue;
      }
      if (ca > 0 && cb > 0 && std::min(ca, cb) < 0.4f * std::max(ca, cb)) relaxed = true;
      const Vector2d sa = ((a.p0 + a.p1) - 2 * da).normalized();
      const Vector2d sb = ((b.p0 + b.p1) - 2 * db).normalized();
      if (sa.dot(sb) < cos_loose) continue;  // the bay lies on the same side for both
      // A line end is an entrance only where it was seen to end: just past it the image and
      // the ROI go on (else the line may run on under the vehicle mask or past the border).
      if (!inside(roi, da - sa * px.tol, 2) || !inside(roi, db - sb * px.tol, 2)) continue;
      const Vector2d e = db - da;
      const double D = e.norm();
      const double sin_t = std::abs(cross2(e / D, sa));
      if (sin_t < min_sin) continue;
      const bool square = sin_t > std::cos(12.0 * M_PI / 180.0);
      const bool across_ok = gap >= px.min_w && gap <= px.max_w;
      const bool parallel_ok = square && D >= px.min_par && D <= px.max_par;
      if (!across_ok && !parallel_ok) continue;
      // A parallel bay's lines are short (the hypotheses ask the same, 0.8 m over its depth);
      // checked here, before the search for a row below, which is costly.
      if (!across_ok && std::max(a.length, b.length) >= px.depth_par + 0.8 * px.lot_ppm) {
        continue;
      }
      // Ends offset along the lines (an angled bay) could be any two unrelated lines: ask for a
      // row, a third parallel line whose end continues the two at the same spacing. So must
      // two short lines a parallel bay apart (the last line of a row and an arrow's shaft in
      // the aisle are), unless a base line joins their far ends. Neither is needed for a bay
      // beside the aisle the vehicle drives, whose entrance runs along the vehicle's heading
      // (the AVM's vertical): such a pair is what a row beside the aisle looks like.
      // Within 5 degrees for a square pair (a parallel bay with one end short, which the lone
      // bay rule moves out), 3 for an angled one: while the vehicle turns, a mark in the aisle
      // (the scale line) and a bay's line can line up along the heading within 5 (lots 118,
      // 122).
      const bool along_heading =
          std::abs(e.x()) / D < std::sin((square ? 5.0 : 3.0) * M_PI / 180.0);
      if ((!square || !across_ok) && !along_heading) {
        bool row = false;
        const Vector2d fa = da == a.p0 ? a.p1 : a.p0, fb = db == b.p0 ? b.p1 : b.p0;
        for (int k = 0; k < static_cast<int>(segs.size()) && !row; ++k) {
          if (k == i || k == j) continue;
          const LineSegment& c = segs[k];
          if (c.length < 2.0 * px.tol) continue;
          if (std::abs(c.dir.dot(a.dir)) >= cos_tol) {
            for (const Vector2d& dc : {c.p0, c.p1}) {
              if ((dc - (db + e)).norm() < px.tol || (dc - (da - e)).norm() < px.tol) row = true;
            }
          } else if (square && std::abs(c.dir.dot(e / D)) >= cos_tol) {
            // A base line: along the row, through both far ends.
            const bool near_a = std::abs(c.offset(fa)) < px.tol && c.along(fa) > -px.tol &&
                                c.along(fa) < c.length + px.tol;
            const bool near_b = std::abs(c.offset(fb)) < px.tol && c.along(fb) > -px.tol &&
                                c.along(fb) < c.length + px.tol;
            row = near_a && near_b;
          }
        }
        if (!row) continue;
      }
      for (int k = 0; k < 2; ++k) {
        // An end that already makes a junction with an entrance line keeps that point.
        const Vector2d& end = k == 0 ? da : db;
        const int seg = k == 0 ? i : j;
        bool covered = false;
        for (const auto& m : junctions) {
          if (m.split == seg && (m.px - end).norm() < 2 * px.tol) covered = true;
        }
        if (covered) continue;
        MarkingPoint m;
        m.px = k == 0 ? da : db;
        m.split_dir = k == 0 ? sa : sb;
        m.entrance_dir = e / D;
        m.has_entrance_line = false;
        m.relaxed = relaxed;
        m.split = k == 0 ? i : j;
        // One point per line end.
        bool dup = false;
        for (auto& q : out) {
          if (q.split == m.split && (q.px - m.px).norm() < 1.0 &&
              std::abs(q.entrance_dir.dot(m.entrance_dir)) > std::cos(8.0 * M_PI / 180)) {
            dup = true;
            q.relaxed = q.relaxed && m.relaxed;  // a strict pairing vouches for it
          }
        }
        if (!dup) out.push_back(m);
      }
    }
  }
  return out;
}

// Takes the patch pixels inside the bay that look like an object rather than floor (colour far
// from the floor's outside the entrance, and no detected line) out of `pmask`; returns the
// share of the bay (beyond its first third) so hidden.
double hide_occluded(const cv::Mat& image, const cv::Mat& M, const cv::Mat& pf, cv::Mat& pmask) {
  cv::Mat col;
  cv::warpAffine(image, col, M, {kPatch, kPatch}, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                 cv::BORDER_CONSTANT, cv::Scalar::all(0));
  const double span = 1.0 + 2.0 * kMargin;
  auto coord = [&](int i) { return -kMargin + (i + 0.5) * span / kPatch; };
  // Floor: the aisle rows before the entrance, between the two entrance points.
  double sum[3] = {0, 0, 0}, sq[3] = {0, 0, 0};
  int n = 0;
  for (int r = 0; r < kPatch && coord(r) < -0.03; ++r) {
    for (int c = 0; c < kPatch; ++c) {
      if (coord(c) < 0.1 || coord(c) > 0.9 || !pmask.at<unsigned char>(r, c)) continue;
      if (pf.at<float>(r, c) > 0.15f) continue;
      const cv::Vec3b v = col.at<cv::Vec3b>(r, c);
      for (int k = 0; k < 3; ++k) {
        sum[k] += v[k];
        sq[k] += v[k] * v[k];
      }
      ++n;
    }
  }
  if (n < 8) return 0.0;  // no floor to compare with: judge on everything
  double mu[3], sd = 0;
  for (int k = 0; k < 3; ++k) {
    mu[k] = sum[k] / n;
    sd = std::max(sd, std::sqrt(std::max(0.0, sq[k] / n - mu[k] * mu[k])));
  }
  const double thr = std::max(30.0, 2.5 * sd);
  int inside = 0, hidden = 0;
  for (int r = 0; r < kPatch; ++r) {
    const double v = coord(r);
    if (v < 0.3 || v > 1.0) continue;
    for (int c = 0; c < kPatch; ++c) {
      if (!pmask.at<unsigned char>(r, c)) continue;
      ++inside;
      if (pf.at<float>(r, c) > 0.15f) continue;
      const cv::Vec3b p = col.at<cv::Vec3b>(r, c);
      double dmax = 0;
      for (int k = 0; k < 3; ++k) dmax = std::max(dmax, std::abs(p[k] - mu[k]));
      if (dmax > thr) {
        pmask.at<unsigned char>(r, c) = 0;
        ++hidden;
      }
    }
  }
  return inside > 0 ? static_cast<double>(hidden) / inside : 0.0;
}

// a[i] = max(a[i], b[i]); restrict pointers let the compiler vectorize the byte loop.
void max_into(unsigned char* __restrict a, const unsigned char* __restrict b, size_t n) {
  for (size_t i = 0; i < n; ++i) a[i] = std::max(a[i], b[i]);
}

// Removes from `roi` the regions no camera saw (black: every pixel <= 2 in a 4 x 4 block, so
// single dark pixels of a shadow stay), grown by 2 px so that their border is never read as a
// painted edge; at the region's border, where blocks are only partly black, the black pixels
// of the neighbouring blocks are taken (and grown) one by one. Blocks instead of a
// morphological opening and dilation over the whole image: a tenth of the time.
void mask_unseen(const cv::Mat& gray, cv::Mat& roi) {
  constexpr int B = 4, G = 2;
  const int bw = gray.cols / B, bh = gray.rows / B;
  std::vector<unsigned char> dark(static_cast<size_t>(bw) * bh, 0);
  std::vector<unsigned char> colmax(static_cast<size_t>(bw) * B);
  bool any = false;
  for (int by = 0; by < bh; ++by) {
    // Column maxima over the block row first (a simple loop the compiler vectorizes).
    std::fill(colmax.begin(), colmax.end(), 0);
    for (int y = by * B; y < by * B + B; ++y) {
      const unsigned char* g = gray.ptr<unsigned char>(y);
      max_into(colmax.data(), g, colmax.size());
    }
    for (int bx = 0; bx < bw; ++bx) {
      const unsigned char* c = &colmax[static_cast<size_t>(bx) * B];
      if (std::max(std::max(c[0], c[1]), std::max(c[2], c[3])) <= 2) {
        dark[static_cast<size_t>(by) * bw + bx] = 1;
        any = true;
      }
    }
  }
  if (!any) return;
  auto is_dark = [&](int bx, int by) {
    return bx >= 0 && by >= 0 && bx < bw && by < bh && dark[static_cast<size_t>(by) * bw + bx];
  };
  // Zeroes a rectangle of the ROI, clipped (plain loops: this runs per block and per pixel).
  auto clear = [&](int x0, int y0, int w, int h) {
    const int xa = std::max(0, x0), xb = std::min(roi.cols, x0 + w);
    const int ya = std::max(0, y0), yb = std::min(roi.rows, y0 + h);
    for (int y = ya; y < yb; ++y) {
      if (xb > xa) std::memset(roi.ptr<unsigned char>(y) + xa, 0, xb - xa);
    }
  };
  for (int by = 0; by < bh; ++by) {
    for (int bx = 0; bx < bw; ++bx) {
      if (is_dark(bx, by)) {
        const bool inner = is_dark(bx - 1, by) && is_dark(bx + 1, by) && is_dark(bx, by - 1) &&
                           is_dark(bx, by + 1);
        const int g = inner ? 0 : G;
        clear(bx * B - g, by * B - g, B + 2 * g, B + 2 * g);
        continue;
      }
      // A block beside the black region: its own black pixels belong to it.
      if (!is_dark(bx - 1, by) && !is_dark(bx + 1, by) && !is_dark(bx, by - 1) &&
          !is_dark(bx, by + 1)) {
        continue;
      }
      for (int y = by * B; y < by * B + B; ++y) {
        const unsigned char* g = gray.ptr<unsigned char>(y);
        for (int x = bx * B; x < bx * B + B; ++x) {
          if (g[x] <= 2) clear(x - G, y - G, 2 * G + 1, 2 * G + 1);
        }
      }
    }
  }
}

// Marking points inferred where a separating line crosses the entrance line of its row: two
// points whose split lines run the same way, up to two bays apart, define that entrance line
// (the line through them, along both points' entrance directions); a third parallel line that
// runs across it from the aisle deep into the bays (its aisle end merged with a mark in line
// with it, or painted on into the aisle) separates two bays, and its point is where it
// crosses the entrance line, 20-80 % of the way. Each new point still needs a neighbour at a
// bay's spacing and template confirmation like any other.
std::vector<MarkingPoint> crossing_points(const std::vector<MarkingPoint>& pts,
                                          const std::vector<LineSegment>& segs, const Px& px,
                                          double min_angle_deg) {
  std::vector<MarkingPoint> out;
  const double cos_par = std::cos(12.0 * M_PI / 180.0);
  const double min_sin = std::sin(min_angle_deg * M_PI / 180.0);
  for (size_t i = 0; i < pts.size(); ++i) {
    for (size_t j = 0; j < pts.size(); ++j) {
      const MarkingPoint& a = pts[i];
      const MarkingPoint& b = pts[j];
      if (i == j || a.split == b.split || a.split_dir.dot(b.split_dir) < cos_par) continue;
      const Vector2d e = b.px - a.px;
      const double D = e.norm();
      if (D < 1.6 * px.min_w || D > 2.2 * std::max(px.max_w, px.max_par)) continue;
      const Vector2d eu = e / D;
      const Vector2d s = (a.split_dir + b.split_dir).normalized();
      const double sin_t = cross2(eu, s);
      if (sin_t < min_sin) continue;  // the bay side convention of the hypotheses: once per pair
      if (std::abs(eu.dot(a.entrance_dir)) < cos_par ||
          std::abs(eu.dot(b.entrance_dir)) < cos_par) {
        continue;
      }
      const Vector2d nn(-eu.y(), eu.x());  // into the bays
      for (int k = 0; k < static_cast<int>(segs.size()); ++k) {
        const LineSegment& sg = segs[k];
        if (k == a.split || k == b.split || std::abs(sg.dir.dot(s)) < cos_par) continue;
        if (sg.length < 4.0 * px.tol) continue;
        const double den = cross2(eu, sg.dir);
        if (std::abs(den) < 1e-6) continue;
        const double tc = cross2(sg.p0 - a.px, sg.dir) / den;
        if (tc < 0.2 * D || tc > 0.8 * D) continue;
        const Vector2d near = nn.dot(sg.p0 - a.px) < nn.dot(sg.p1 - a.px) ? sg.p0 : sg.p1;
        const Vector2d far = near == sg.p0 ? sg.p1 : sg.p0;
        // Across the entrance: from well out in the aisle (not an end just past the entrance
        // line: worn ends stop short of it, and the line through two such ends runs inside
        // the row) deep into the bays.
        if (nn.dot(near - a.px) > -2.0 * px.tol || nn.dot(far - a.px) < 3.0 * px.tol) continue;
        MarkingPoint m;
        m.px = a.px + tc * eu;
        m.split_dir = sg.dir.dot(s) > 0 ? sg.dir : Vector2d(-sg.dir);
        m.entrance_dir = eu;
        m.has_entrance_line = false;
        m.split = k;
        bool dup = false;
        for (const std::vector<MarkingPoint>* set : {&pts, &std::as_const(out)}) {
          for (const auto& q : *set) {
            dup = dup || ((q.px - m.px).norm() < px.tol && q.split_dir.dot(m.split_dir) > cos_par);
          }
        }
        if (!dup) out.push_back(m);
      }
    }
  }
  return out;
}

// Samples every 2 px along a painted line from p, `len` px along the unit `d`: the centre (the
// brightest of it and half the half-width `hw` to either side) beats the brighter of the two
// sides, `side` px out, by c0. Counts all samples, those in view (both sides inside the ROI)
// and those that read as paint.
struct PaintCount {
  int all = 0, seen = 0, paint = 0;
};
PaintCount count_paint(const cv::Mat& gray, const cv::Mat& roi, const Vector2d& p,
                       const Vector2d& d, double len, double hw, double side, double c0) {
  const Vector2d n(-d.y(), d.x());
  PaintCount k;
  for (double t = 0; t <= len; t += 2.0) {
    ++k.all;
    const Vector2d c = p + t * d;
    if (!inside(roi, c + side * n, 0) || !inside(roi, c - side * n, 0)) continue;
    ++k.seen;
    const double v =
        std::max({sample(gray, c), sample(gray, c + 0.5 * hw * n), sample(gray, c - 0.5 * hw * n)});
    if (v - std::max(sample(gray, c + side * n), sample(gray, c - side * n)) > c0) ++k.paint;
  }
  return k;
}

// The share of samples (every 2 px from p to q, along a painted line of width w) where the
// centre beats the brighter side by c0: how much paint a worn stretch of line still shows;
// 0 when under 70 % of it can be read (outside the image or the ROI).
double paint_share(const cv::Mat& gray, const cv::Mat& roi, const Vector2d& p, const Vector2d& q,
                   double w, double c0) {
  const double len = (q - p).norm();
  if (len < 1.0) return 0.0;
  const double hw = 0.5 * std::max(2.0, w), side = hw + std::max(2.0, hw);
  const PaintCount k = count_paint(gray, roi, p, (q - p) / len, len, hw, side, c0);
  return k.seen >= 0.7 * k.all ? k.paint / double(k.seen) : 0.0;
}

// L corners whose separating line shows only as a stub: a painted entrance line that ends
// with a short piece of paint square to it, on one side only, where no junction was found
// (the separating line cut short by an AVM seam or hidden beyond it, too short to fit). The
// stub is read on the image across the line's end (paint_share over `stub_px`, past the entrance
// line's own paint), from a line width inside the fitted end to half a width past it (the fit
// ends on the stub's edge or centre, or short of it: the filters lose a line's points where
// another meets it); the other side and the line's continuation past its end
// must be floor, the stub's paint no other fitted line's, and a junction on the same entrance
// line (or one in line with it), a bay's width or length away, must have its separating line
// going the stub's way: a corner of a row, not a line end beside some mark or floor texture. The
// point is the centre of the corner; it pairs and is confirmed like any junction.
std::vector<MarkingPoint> corner_points(const std::vector<LineSegment>& segs,
                                        const std::vector<MarkingPoint>& pts, const cv::Mat& gray,
                                        const cv::Mat& roi, const Px& px, double stub_px) {
  std::vector<MarkingPoint> out;
  for (int q = 0; q < static_cast<int>(segs.size()); ++q) {
    const LineSegment& e = segs[q];
    if (e.length < 1.5 * px.tol) continue;
    const double w = std::max(2.0, e.width), hw = 0.5 * w;
    const double c0 = std::max(5.0, 0.5 * e.contrast);
    const Vector2d n = e.normal();
    for (int end = 0; end < 2; ++end) {
      const Vector2d p = end == 0 ? e.p0 : e.p1;
      const Vector2d out_dir = end == 0 ? Vector2d(-e.dir) : e.dir;
      bool known = false;
      for (const MarkingPoint& m : pts) known = known || (m.px - p).norm() < px.tol;
      if (known) continue;
      // A corner of a row: a junction on the same entrance line (this one, or one in line with
      // it), a bay's width or length away, has its separating line going the stub's way. Read
      // first: it leaves few ends to look at on the image.
      bool side_ok[2] = {false, false};  // +n, -n
      for (const MarkingPoint& m : pts) {
        if (m.split < 0 || m.entrance < 0 || !m.has_entrance_line) continue;
        const LineSegment& me = segs[m.entrance];
        const double d = (m.px - p).norm();
        if (std::abs(me.dir.dot(e.dir)) > std::cos(4.0 * M_PI / 180.0) &&
            std::abs(me.offset(p)) < 0.5 * px.tol && d > 0.8 * px.min_w && d < px.max_par) {
          side_ok[0] = side_ok[0] || m.split_dir.dot(n) > 0.9;
          side_ok[1] = side_ok[1] || m.split_dir.dot(n) < -0.9;
        }
      }
      if (!side_ok[0] && !side_ok[1]) continue;
      // The line itself stops: floor past its end.
      if (paint_share(gray, roi, p + out_dir * (w + 2.0), p + out_dir * (w + 2.0 + stub_px), w,
                      c0) > 0.3) {
        continue;
      }
      double best = 0;
      Vector2d best_c = p, best_side = n;
      for (double t = -w; t <= hw; t += 1.0) {
        const Vector2d c = p + out_dir * t;
        for (int k = 0; k < 2; ++k) {
          if (!side_ok[k]) continue;
          const Vector2d d = k == 0 ? n : Vector2d(-n);
          const double share =
              paint_share(gray, roi, c + d * (hw + 2.0), c + d * (hw + 2.0 + stub_px), w, c0);
          if (share > best) {
            best = share;
            best_c = c;
            best_side = d;
          }
        }
      }
      if (best < 0.8) continue;
      // The stub's paint is no other fitted line's (a line beside this one's end).
      bool other = false;
      for (int k = 0; k < static_cast<int>(segs.size()) && !other; ++k) {
        if (k == q) continue;
        const LineSegment& o = segs[k];
        for (const double f : {0.5, 1.0}) {
          const Vector2d x = best_c + best_side * (hw + 2.0 + f * stub_px);
          const double t = o.along(x);
          other = other || (t > -2.0 && t < o.length + 2.0 &&
                            std::abs(o.offset(x)) < 0.5 * std::max(2.0, o.width) + 2.0);
        }
      }
      if (other) continue;
      if (paint_share(gray, roi, best_c - best_side * (hw + 2.0),
                      best_c - best_side * (hw + 2.0 + stub_px), w, c0) > 0.3) {
        continue;  // paint on both sides: a crossing, not a corner
      }
      MarkingPoint m;
      m.px = best_c;
      m.split_dir = best_side;
      m.entrance_dir = e.dir;
      m.split = -1;
      m.entrance = q;
      out.push_back(m);
    }
  }
  return out;
}

// Row completion: the separating line next to a confirmed bay, looked for on the image where
// the row's regularity puts it. `c` is the predicted entrance point (one bay on from a kept
// bay's point, along its entrance `eu`), `s` the bay's split direction (into the bay), `W` its
// width along the entrance; `w` the painted width and `c0` the paint contrast asked of a
// sample. Worn paint under glare breaks a line into patches that the line filter and the
// chaining see one by one, too short to fit; read along the expected line they add up. A
// line is found where, for some offset along the entrance (within 0.3 W, at most 0.8 m) and
// direction (within 6 degrees), at least 30 % of the samples across it over the bay's first
// 1.5 m are paint (centre brighter than both sides by c0: worn paint under glare shows 30-60 %,
// bare floor a few) and under a third as many over the 0.15-0.6 m of aisle before it (an
// entrance end, not a line running past). Returns the line from the entrance point to where
// its paint ends; `coverage` gets the best share read.
std::optional<LineSegment> find_row_line(const cv::Mat& gray, const cv::Mat& roi, const Vector2d& c,
                                         const Vector2d& eu, const Vector2d& s, double W, double w,
                                         double c0, double lot_ppm, double max_len,
                                         double* coverage) {
  const double m = lot_ppm;
  const double t_a0 = -0.6 * m, t_a1 = -0.15 * m, t_i0 = 0.15 * m, t_i1 = 1.5 * m;
  const double dt = 2.0;
  const int nt = static_cast<int>(std::ceil((t_i1 - t_a0) / dt)) + 1;
  const double U = std::min(0.3 * W, 0.8 * m);
  struct Best {
    double cov = 0, aisle = 1;
    double u = 0;
    Vector2d dir;
    double wu = 0;
  } best;
  thread_local cv::Mat strip, smask;
  // The split direction first: another direction must read clearly more paint (patches read
  // alike over a few degrees).
  for (int a : {0, 3, -3, 6, -6}) {
    if (best.cov >= 0.85) break;            // a clear line along the split direction
    if (a == -3 && best.cov < 0.15) break;  // no line near the expected one
    const double th = a * M_PI / 180.0;
    const Vector2d sd(std::cos(th) * s.x() - std::sin(th) * s.y(),
                      std::sin(th) * s.x() + std::cos(th) * s.y());
    const double sin_e = std::abs(cross2(eu, sd));
    if (sin_e < 0.3) continue;
    // Along the entrance the line is w / sin wide; the strip's columns step along it.
    const double wu = std::max(2.0, w / sin_e);
    const int half = static_cast<int>(std::ceil(U + 1.5 * wu)) + 1;
    const int nu = 2 * half + 1;
    // Strip pixel (x, y) -> image: c + (x - half) eu + (t_a0 + y dt) sd.
    const Vector2d o = c - half * eu + t_a0 * sd;
    cv::Mat M = (cv::Mat_<double>(2, 3) << eu.x(), dt * sd.x(), o.x(), eu.y(), dt * sd.y(), o.y());
    cv::warpAffine(gray, strip, M, {nu, nt}, cv::INTER_LINEAR | cv::WARP_INVERSE_MAP,
                   cv::BORDER_CONSTANT, 0);
    cv::warpAffine(roi, smask, M, {nu, nt}, cv::INTER_NEAREST | cv::WARP_INVERSE_MAP,
                   cv::BORDER_CONSTANT, 0);
    const int hw = std::max(1, static_cast<int>(std::lround(0.5 * wu)));
    const int fw = std::max(2, static_cast<int>(std::lround(wu)));
    std::vector<int> in_n(nu, 0), in_p(nu, 0), ai_n(nu, 0), ai_p(nu, 0);
    std::vector<int> pre(nu + 1), mpre(nu + 1);
    for (int y = 0; y < nt; ++y) {
      const double t = t_a0 + y * dt;
      const bool in = t >= t_i0 && t <= t_i1, aisle = t >= t_a0 && t <= t_a1;
      if (!in && !aisle) continue;
      const unsigned char* row = strip.ptr<unsigned char>(y);
      const unsigned char* mr = smask.ptr<unsigned char>(y);
      pre[0] = mpre[0] = 0;
      for (int x = 0; x < nu; ++x) {
        pre[x + 1] = pre[x] + row[x];
        mpre[x + 1] = mpre[x] + (mr[x] ? 1 : 0);
      }
      // Centre mean minus the brighter side's mean above c0, in integer sums: centre sum x fw
      // against side sum x nc.
      const int nc = 2 * hw + 1;
      const int need = static_cast<int>(std::ceil(c0 * nc * fw));
      const int x_lo = half - static_cast<int>(std::ceil(U)), x_hi = half + static_cast<int>(U);
      for (int x = std::max(x_lo, hw + fw); x <= std::min(x_hi, nu - 1 - hw - fw); ++x) {
        const int l0 = x - hw - fw, r1 = x + hw + fw + 1;
        if (mpre[r1] - mpre[l0] != r1 - l0) continue;  // outside the image or the ROI
        const int ctr = (pre[x + hw + 1] - pre[x - hw]) * fw;
        const int side = std::max(pre[x - hw] - pre[l0], pre[r1] - pre[x + hw + 1]) * nc;
        const bool paint = ctr - side > need;
        if (in) {
          ++in_n[x];
          in_p[x] += paint;
        } else {
          ++ai_n[x];
          ai_p[x] += paint;
        }
      }
    }
    const int n_in = static_cast<int>(std::floor((t_i1 - t_i0) / dt));
    const int n_ai = static_cast<int>(std::floor((t_a1 - t_a0) / dt));
    std::vector<double> covs(nu, -1.0);
    int bx = -1;
    for (int x = 0; x < nu; ++x) {
      // Seen: most of the bay's first 1.5 m and of the aisle before it.
      if (in_n[x] < 0.7 * n_in || ai_n[x] < 0.5 * n_ai) continue;
      const double cov = in_p[x] / double(in_n[x]);
      const double aisle = ai_p[x] / double(ai_n[x]);
      if (aisle >= 0.3 * cov) continue;
      covs[x] = cov;
      if (cov > best.cov + (a == 0 ? 0.0 : 0.05)) {
        best = {cov, aisle, double(x - half), sd, wu};
        bx = x;
      }
    }
    if (bx >= 0) {
      // The middle of the run of offsets that read about as much paint (the windows are a
      // little wider than the line, so the best reading is a plateau).
      int lo = bx, hi = bx;
      while (lo > 0 && covs[lo - 1] >= best.cov - 0.05) --lo;
      while (hi + 1 < nu && covs[hi + 1] >= best.cov - 0.05) ++hi;
      best.u = 0.5 * (lo + hi) - half;
    }
  }
  *coverage = best.cov;
  if (best.cov < 0.3) return std::nullopt;
  // The line from its entrance end on to where its paint stops (the bay's back, a base line,
  // or the part a parked car hides): 0.4 m steps while a quarter of the samples are paint.
  const Vector2d p0 = c + best.u * eu;
  const Vector2d n(-best.dir.y(), best.dir.x());
  const double hwn = 0.5 * w, fwn = std::max(2.0, w);
  auto paint_at = [&](double t) {
    const Vector2d q = p0 + t * best.dir;
    if (!inside(roi, q + n * (hwn + fwn), 0) || !inside(roi, q - n * (hwn + fwn), 0)) return -1;
    double ctr = 0, l = 0, r = 0;
    int k = 0;
    for (double d = -hwn; d <= hwn; d += 1.0, ++k) ctr += sample(gray, q + n * d);
    ctr /= k;
    k = 0;
    for (double d = hwn + 1.0; d <= hwn + fwn; d += 1.0, ++k) {
      l += sample(gray, q - n * d);
      r += sample(gray, q + n * d);
    }
    return ctr - std::max(l, r) / std::max(1, k) > c0 ? 1 : 0;
  };
  double len = t_i1;
  for (double t0 = t_i1; t0 + 0.4 * m <= max_len; t0 += 0.4 * m) {
    int seen = 0, painted = 0;
    for (double t = t0; t < t0 + 0.4 * m; t += dt) {
      const int p = paint_at(t);
      if (p < 0) continue;
      ++seen;
      painted += p;
    }
    if (seen < 5 || painted < 0.25 * seen) break;
    len = t0 + 0.4 * m;
  }
  LineSegment sg;
  sg.p0 = p0;
  sg.p1 = p0 + len * best.dir;
  sg.dir = best.dir;
  sg.length = len;
  sg.width = w;
  sg.contrast = c0 / 0.35;
  sg.end_contrast[0] = sg.end_contrast[1] = static_cast<float>(sg.contrast);
  sg.support = static_cast<int>(best.cov * (t_i1 - t_i0) / dt);
  return sg;
}

// The entrance corners (of a, of b) at which two bays share a marking point (closer than
// tol px), or {-1, -1}.
std::array<int, 2> shared_corner(const Slot& a, const Slot& b, double tol) {
  std::array<int, 2> at{-1, -1};
  for (int u = 0; u < 2; ++u) {
    for (int w = 0; w < 2; ++w) {
      if ((a.corners[u] - b.corners[w]).norm() < tol) at = {u, w};
    }
  }
  return at;
}

// Entrances in line (within 12 degrees, either way round).
bool entrances_in_line(const Slot& a, const Slot& b) {
  const Vector2d ea = (a.corners[1] - a.corners[0]).normalized();
  const Vector2d eb = (b.corners[1] - b.corners[0]).normalized();
  return std::abs(ea.dot(eb)) >= std::cos(12.0 * M_PI / 180.0);
}

// Two bays of a row whose entrances bend into the bays at their shared point (corner su of
// a, sw of b): that end is short (worn paint), not a bay across another. Their outer ends
// make a line square to the separating lines (within 2 degrees, as row alignment needs it),
// and the shared point lies inside it, at most max_inside px (1 m, the most row alignment
// moves a point); row alignment then moves it out.
bool short_shared_end(const Slot& a, int su, const Slot& b, int sw, double max_inside) {
  if (a.type == SlotType::kAngled || b.type == SlotType::kAngled) return false;
  const Vector2d A = a.corners[1 - su], B = b.corners[1 - sw], S = a.corners[su];
  const Vector2d u = (B - A).normalized();
  const Vector2d d = (a.corners[su == 0 ? 3 : 2] - a.corners[su]).normalized();
  const Vector2d db = (b.corners[sw == 0 ? 3 : 2] - b.corners[sw]).normalized();
  if (d.dot(db) < std::cos(12.0 * M_PI / 180.0)) return false;
  const Vector2d dm = (d + db).normalized();
  if (std::abs(u.dot(dm)) > std::sin(2.0 * M_PI / 180.0)) return false;
  const double den = cross2(u, dm);
  if (std::abs(den) < 0.5) return false;
  const double t = cross2(u, S - A) / den;  // along the bays' depth, + inside
  return t > 0 && t <= max_inside;
}

// The entrance points of a row of bays lie on one line. A point off the line its row agrees
// on (more than `inlier` px along its separating line, at most `max_move`) sits at a worn end
// or one merged with a mark in the aisle: it is moved along its separating line onto the row's
// entrance line, with the corners of its bays. Rows are the kept slots joined through shared
// points (closer than `tol`), entrances in line. The line is the one through two of the row's
// points that most of the others lie on: three or more of them, and more than half (two of
// three). In a row of perpendicular or parallel bays the line must also be square to the
// separating lines, within 2 degrees: points can agree on a tilted line when their ends are
// short by amounts that grow along the row. Angled rows need four points. A point on a painted
// entrance line (a junction) moves only when a majority of its row says so: a junction is
// placed well unless its "entrance line" was something else (a lamp's glare dash just past a
// line end). A lone bay (a row of two points) has its short end moved out to the square line
// through the other end, by at most `max_lone`, when one of its separating lines is `long_px`
// long and it is empty. Returns the points moved.
int align_rows(std::vector<Slot>& slots, const std::vector<int>& keep,
               const std::vector<std::array<int, 2>>& slot_pts, std::vector<MarkingPoint>& pts,
               const std::vector<LineSegment>& segs, double tol, double inlier, double max_move,
               double max_lone, double long_px, double ppm) {
  const int n = static_cast<int>(keep.size());
  // Clusters of marking points (a point found twice is one point).
  std::vector<int> cid(pts.size(), -1);
  std::vector<Vector2d> cpx, cdir;
  std::vector<char> cfixed, clong;
  std::vector<std::array<int, 2>> sc(n);
  for (int u = 0; u < n; ++u) {
    for (int e = 0; e < 2; ++e) {
      const int i = slot_pts[keep[u]][e];
      if (cid[i] < 0) {
        for (size_t c = 0; c < cpx.size() && cid[i] < 0; ++c) {
          if ((cpx[c] - pts[i].px).norm() < tol) cid[i] = static_cast<int>(c);
        }
      }
      if (cid[i] < 0) {
        cid[i] = static_cast<int>(cpx.size());
        cpx.push_back(pts[i].px);
        cdir.push_back(pts[i].split_dir);
        cfixed.push_back(0);
        clong.push_back(0);
      }
      if (pts[i].has_entrance_line) cfixed[cid[i]] = 1;
      const int sg = pts[i].split;
      if (sg >= 0 && sg < static_cast<int>(segs.size()) && segs[sg].length >= long_px) {
        clong[cid[i]] = 1;
      }
      sc[u][e] = cid[i];
    }
  }
  std::vector<int> root(n);
  for (int u = 0; u < n; ++u) root[u] = u;
  auto find = [&](int u) {
    while (root[u] != u) u = root[u] = root[root[u]];
    return u;
  };
  const double cos12 = std::cos(12.0 * M_PI / 180.0);
  for (int u = 0; u < n; ++u) {
    const Slot& a = slots[keep[u]];
    const Vector2d ea = (a.corners[1] - a.corners[0]).normalized();
    for (int w = u + 1; w < n; ++w) {
      const Slot& b = slots[keep[w]];
      const Vector2d eb = (b.corners[1] - b.corners[0]).normalized();
      int shared = -1;
      for (int x = 0; x < 2; ++x) {
        for (int y = 0; y < 2; ++y) {
          if (sc[u][x] == sc[w][y]) shared = sc[u][x];
        }
      }
      // The corners at the shared point (slot_pts is not in corner order).
      auto corner_at = [&](const Slot& sl) {
        return (sl.corners[0] - cpx[shared]).squaredNorm() <=
                       (sl.corners[1] - cpx[shared]).squaredNorm()
                   ? 0
                   : 1;
      };
      if (shared >= 0 && (std::abs(ea.dot(eb)) >= cos12 ||
                          short_shared_end(a, corner_at(a), b, corner_at(b), max_move))) {
        root[find(u)] = find(w);
      }
    }
  }
  int moved = 0;
  for (int r = 0; r < n; ++r) {
    if (find(r) != r) continue;
    std::vector<int> members, cl;
    bool square = true;
    for (int u = 0; u < n; ++u) {
      if (find(u) != r) continue;
      members.push_back(u);
      square = square && slots[keep[u]].type != SlotType::kAngled;
      for (int c : sc[u]) {
        if (std::find(cl.begin(), cl.end(), c) == cl.end()) cl.push_back(c);
      }
    }
    const int m = static_cast<int>(cl.size());
    if (m < 2 || (m == 3 && !square) || (m == 2 && (!square || max_lone <= 0))) continue;
    Vector2d sbar = Vector2d::Zero();
    for (int c : cl) sbar += cdir[c].dot(cdir[cl[0]]) >= 0 ? cdir[c] : Vector2d(-cdir[c]);
    sbar.normalize();
    // The step along point c's separating line onto the line (o, d) (+: the point lies out in
    // the aisle beyond the line, -: short of it, inside the bay).
    auto offset = [&](int c, const Vector2d& o, const Vector2d& d) {
      const double den = cross2(d, cdir[c]);
      if (std::abs(den) < 0.3) return std::numeric_limits<double>::infinity();
      return -cross2(d, cpx[c] - o) / den;
    };
    // Moves point c by t along its separating line, with the corners of its bays.
    auto move = [&](int c, double t) {
      const Vector2d old = cpx[c];
      cpx[c] = old + t * cdir[c];
      for (size_t i = 0; i < pts.size(); ++i) {
        if (cid[i] == c) pts[i].px = cpx[c];
      }
      for (int u : members) {
        Slot& sl = slots[keep[u]];
        for (int e = 0; e < 2; ++e) {
          if ((sl.corners[e] - old).norm() >= tol) continue;
          const Vector2d delta = cpx[c] - sl.corners[e];
          sl.corners[e] = cpx[c];
          // A back that was seen stays where it was seen.
          if (!sl.depth_measured) sl.corners[e == 0 ? 3 : 2] += delta;
        }
        const Vector2d en = sl.corners[1] - sl.corners[0];
        sl.width_m = en.norm() / ppm;
        sl.depth_m = std::abs(cross2(en.normalized(), sl.corners[3] - sl.corners[0])) / ppm;
      }
      ++moved;
    };
    // A lone bay, perpendicular or parallel: its entrance is square to its separating lines,
    // and paint wears from the entrance inward, so of two ends that disagree the outer one is
    // the entrance. The inner one (not a junction) is moved out to it.
    if (m == 2) {
      const Vector2d d(-sbar.y(), sbar.x());
      // t0: point 0 onto the square line through point 1 (< 0: point 0 is the inner one).
      // At most 8 degrees off square: an angled bay's separating lines, fitted a few degrees
      // off, can make it read as perpendicular by 12 degrees or less.
      const double t0 = offset(cl[0], cpx[cl[1]], d);
      const double skew_max = std::tan(8.0 * M_PI / 180.0) * (cpx[cl[1]] - cpx[cl[0]]).norm();
      // And the square line needs a separating line long enough (1.5 m) for its direction to
      // be good to a degree, in an empty bay: a parked car's side, read as a separating line 6
      // degrees off, would move a right end.
      bool empty = true;
      for (int u : members) empty = empty && !slots[keep[u]].occupied;
      if (!std::isfinite(t0) || std::abs(t0) <= inlier || std::abs(t0) > max_lone ||
          std::abs(t0) > skew_max || !(clong[cl[0]] || clong[cl[1]]) || !empty) {
        continue;
      }
      const int inner = t0 < 0 ? cl[0] : cl[1];
      if (cfixed[inner]) continue;
      // Not past a painted line on the way (an entrance line the end was read just short of,
      // on a bay a degree or two off square): the end stops on it.
      double t = offset(inner, cpx[inner == cl[0] ? cl[1] : cl[0]], d);
      for (const LineSegment& sg : segs) {
        if (std::abs(sg.dir.dot(d)) < cos12) continue;
        const double tl = offset(inner, sg.p0, sg.dir);
        if (!std::isfinite(tl) || tl * t <= 0 || std::abs(tl) >= std::abs(t) - inlier) continue;
        const Vector2d q = cpx[inner] + tl * cdir[inner];
        const double along = sg.dir.dot(q - sg.p0);
        if (along < -0.5 * sg.width || along > sg.length + 0.5 * sg.width) continue;
        t = tl;
      }
      move(inner, t);
      continue;
    }
    struct Candidate {
      Vector2d o, d;
      int in = 0;
      double sum = 0;
      int beyond = 0;  // points out in the aisle past it (offset > inlier)
    };
    std::vector<Candidate> cands;
    for (int x = 0; x < m; ++x) {
      for (int y = x + 1; y < m; ++y) {
        Candidate cd;
        cd.o = cpx[cl[x]];
        cd.d = (cpx[cl[y]] - cd.o).normalized();
        if (square && std::abs(cd.d.dot(sbar)) > std::sin(2.0 * M_PI / 180.0)) continue;
        for (int c : cl) {
          const double t = offset(c, cd.o, cd.d);
          if (std::abs(t) <= inlier) {
            ++cd.in;
            cd.sum += std::abs(t);
          } else if (t > inlier) {
            ++cd.beyond;
          }
        }
        cands.push_back(cd);
      }
    }
    auto better = [](const Candidate* a, const Candidate& b) {
      return !a || b.in > a->in || (b.in == a->in && b.sum < a->sum);
    };
    const Candidate* best = nullptr;
    for (const Candidate& cd : cands) {
      if (better(best, cd)) best = &cd;
    }
    // Without a majority (two of four, say) a row of perpendicular or parallel bays still
    // has its line where the outermost ends agree: paint wears from the entrance inward, so
    // ends stop short of the row and seldom run past it. Then points are only moved out. So
    // does a row of four or more angled points (parked cars hide the ends between them).
    bool outward_only = false;
    if (best && (best->in < (m == 3 ? 2 : 3) || 2 * best->in <= m)) {
      best = nullptr;
      if (square || m >= 4) {
        for (const Candidate& cd : cands) {
          if (cd.in >= 2 && cd.beyond == 0 && better(best, cd)) best = &cd;
        }
        outward_only = true;
      }
    }
    if (!best || best->in == m) continue;
    Vector2d bo = best->o, bd = best->d;
    // The line fitted to the points on it.
    {
      std::vector<Vector2d> on;
      for (int c : cl) {
        if (std::abs(offset(c, bo, bd)) <= inlier) on.push_back(cpx[c]);
      }
      if (const auto line = geometry::fit_line(on)) {
        bo = line->point;
        bd = line->direction;
      }
    }
    for (int c : cl) {
      const double t = offset(c, bo, bd);
      if ((cfixed[c] && outward_only) || std::abs(t) <= inlier || std::abs(t) > max_move) continue;
      if (outward_only && t > 0) continue;
      move(c, t);
    }
  }
  return moved;
}

struct Hypothesis {
  int i, j;  // marking points
  SlotType type;
  double D;      // entrance spacing, px
  double theta;  // angle between entrance (i -> j) and split, rad
};

// The stains among the blobs of `blobs` inside `inside` (CV_8U, one region): the 8-connected
// blobs at most `max_px` across their bounding box and max_px^2 / 2 in area that come within
// 2 px of nothing unseen (`seen` 0, or an image border where `cut` = {left, top, right, bottom}
// says the region meets one) and within `far_tol` px of nothing on the line f0-f1. Returns them
// as a mask. A plain flood fill: OpenCV's labelling runs threads, whose start-up costs more
// than this small image does.
cv::Mat stain_mask(const cv::Mat& blobs, const cv::Mat& inside, const cv::Mat& seen,
                   const std::array<bool, 4>& cut, const cv::Point2d& f0, const cv::Point2d& f1,
                   double far_tol, double max_px) {
  const int w = blobs.cols, h = blobs.rows;
  cv::Mat out(h, w, CV_8U, cv::Scalar(0));
  if (w == 0 || h == 0) return out;
  // A one-pixel frame of zeros round the set: neighbours need no bounds test. A pixel is
  // cleared once it is on the stack, so the set doubles as the visited mark.
  const int pw = w + 2;
  std::vector<uchar> todo(size_t(pw) * (h + 2), 0);
  for (int y = 0; y < h; ++y) {
    const uchar* bp = blobs.ptr<uchar>(y);
    const uchar* ip = inside.ptr<uchar>(y);
    uchar* tp = &todo[size_t(y + 1) * pw + 1];
    for (int x = 0; x < w; ++x) tp[x] = (bp[x] & ip[x]) != 0;
  }
  const Vector2d a(f0.x, f0.y), d = Vector2d(f1.x - f0.x, f1.y - f0.y).normalized();
  auto at_limit = [&](int x, int y) {
    if ((cut[0] && x < 2) || (cut[1] && y < 2) || (cut[2] && x >= w - 2) ||
        (cut[3] && y >= h - 2)) {
      return true;
    }
    for (int v = std::max(0, y - 2); v <= std::min(h - 1, y + 2); ++v) {
      const uchar* sp = seen.ptr<uchar>(v);
      for (int u = std::max(0, x - 2); u <= std::min(w - 1, x + 2); ++u) {
        if (!sp[u]) return true;
      }
    }
    return std::abs(cross2(d, Vector2d(x, y) - a)) < far_tol;
  };
  const double max_area = 0.5 * max_px * max_px, max_diag2 = max_px * max_px;
  const int step[8] = {-pw - 1, -pw, -pw + 1, -1, 1, pw - 1, pw, pw + 1};
  std::vector<int> stack, members;
  for (int sy = 0; sy < h; ++sy) {
    for (int sx = 0; sx < w; ++sx) {
      const int s0 = (sy + 1) * pw + sx + 1;
      if (!todo[s0]) continue;
      int x0 = sx, x1 = sx, y0 = sy, y1 = sy;
      // Members and extent only grow, so a blob small at the end was small throughout and
      // every member of it was tested against the limits.
      auto small = [&] {
        const double dx = x1 - x0 + 1.0, dy = y1 - y0 + 1.0;
        return members.size() <= max_area && dx * dx + dy * dy <= max_diag2;
      };
      bool cut_off = false;
      members.clear();
      stack.assign(1, s0);
      todo[s0] = 0;
      while (!stack.empty()) {
        const int q = stack.back();
        stack.pop_back();
        members.push_back(q);
        const int qx = q % pw - 1, qy = q / pw - 1;
        x0 = std::min(x0, qx), x1 = std::max(x1, qx);
        y0 = std::min(y0, qy), y1 = std::max(y1, qy);
        if (!cut_off && small()) cut_off = at_limit(qx, qy);  // only while it may be a stain
        for (int k : step) {
          if (todo[q + k]) {
            todo[q + k] = 0;
            stack.push_back(q + k);
          }
        }
      }
      if (!cut_off && small()) {
        for (int q : members) out.at<uchar>(q / pw - 1, q % pw - 1) = 255;
      }
    }
  }
  return out;
}

// The occupancy test of one bay: strong-gradient density and deviation from the floor's colour
// inside the bay against the aisle just outside it. Anything not clearly empty, including bays
// the cameras cannot see (vehicle mask, image border), is occupied. `back`: the depth (px) of
// a back band short of the bay's depth, where the bay ends.
struct BayShape {
  Vector2d a, eu, s;  // entrance point, unit along the entrance and along the split lines
  double D, theta, depth, nominal;  // entrance length, angle, depth and nominal depth (px)
};
struct Occupancy {
  bool occupied = true;
  std::optional<double> back;
};
Occupancy judge_occupancy(const cv::Mat& image, const cv::Mat& gray, const cv::Mat& roi,
                          const BayShape& bay, const SlotDetectorOptions& opt, double lot_ppm) {
  const double vis = std::min(bay.depth, 3.0 * lot_ppm);
  auto bay_pt = [&](double u, double v) {
    return bay.a + u * bay.D * bay.eu + v * bay.s * vis / std::sin(bay.theta);
  };
  std::vector<cv::Point> inner = {cv::Point2d(bay_pt(0.15, 0.1).x(), bay_pt(0.15, 0.1).y()),
                                  cv::Point2d(bay_pt(0.85, 0.1).x(), bay_pt(0.85, 0.1).y()),
                                  cv::Point2d(bay_pt(0.85, 0.95).x(), bay_pt(0.85, 0.95).y()),
                                  cv::Point2d(bay_pt(0.15, 0.95).x(), bay_pt(0.15, 0.95).y())};
  const double fl = 0.6 * lot_ppm / vis;
  std::vector<cv::Point> floor = {
      cv::Point2d(bay_pt(0.1, -fl).x(), bay_pt(0.1, -fl).y()),
      cv::Point2d(bay_pt(0.9, -fl).x(), bay_pt(0.9, -fl).y()),
      cv::Point2d(bay_pt(0.9, -0.25 * fl).x(), bay_pt(0.9, -0.25 * fl).y()),
      cv::Point2d(bay_pt(0.1, -0.25 * fl).x(), bay_pt(0.1, -0.25 * fl).y())};
  // Work in the bounding box of both regions only.
  std::vector<cv::Point> all = inner;
  all.insert(all.end(), floor.begin(), floor.end());
  const bool sees_back = bay.depth <= vis + 0.5;  // the colour test sees to the back
  const cv::Rect box = cv::boundingRect(all) & cv::Rect(0, 0, gray.cols, gray.rows);
  // The whole inner part, also where it runs past the image border: the share seen is of
  // all of it (a bay mostly outside the image is not seen, so not empty).
  const double inner_area = std::abs(cv::contourArea(inner));
  bool occ = true;
  std::optional<double> back;
  if (box.area() > 0) {
    for (auto& p : inner) p -= box.tl();
    for (auto& p : floor) p -= box.tl();
    cv::Mat m_in(box.size(), CV_8U, cv::Scalar(0)), m_fl(box.size(), CV_8U, cv::Scalar(0));
    cv::fillConvexPoly(m_in, inner, cv::Scalar(255));
    cv::fillConvexPoly(m_fl, floor, cv::Scalar(255));
    const cv::Mat g = gray(box), rb = roi(box);
    // Gradient magnitude of this box only (cheaper than the whole image).
    cv::Mat gx, gy, ax, ay, gr;
    cv::Sobel(g, gx, CV_16S, 1, 0);
    cv::Sobel(g, gy, CV_16S, 0, 1);
    cv::convertScaleAbs(gx, ax);
    cv::convertScaleAbs(gy, ay);
    cv::addWeighted(ax, 0.5, ay, 0.5, 0, gr);
    const double area = std::max({1.0, inner_area, double(cv::countNonZero(m_in))});
    const cv::Mat vin = m_in & rb;
    const cv::Mat vfl = m_fl & rb;
    const int nin = cv::countNonZero(vin);
    const double seen = nin / area;
    const int strong = 60;
    const double dens_in = cv::countNonZero((gr > strong) & vin) / std::max(1.0, 1.0 * nin);
    const int nfl = cv::countNonZero(vfl);
    const double dens_fl =
        nfl > 0 ? cv::countNonZero((gr > strong) & vfl) / static_cast<double>(nfl) : 0.0;
    occ = seen < 0.75 ||
          dens_in > std::max(opt.occupied_edge_density, opt.occupied_edge_ratio * dens_fl);
    if (nfl > 20 && !occ && image.channels() == 3) {
      // Pixels whose colour is far from the floor's (any channel): a car body, its shadow or
      // an obstacle. Counted separately in the near and the far half of the bay, since a
      // parked car often leaves the entrance part free.
      const cv::Mat col = image(box);
      // The floor sample is a strip before the entrance: read over its own bounding box.
      const cv::Rect fr = cv::boundingRect(floor) & cv::Rect(0, 0, box.width, box.height);
      const cv::Mat fcol = col(fr), ffl = vfl(fr);
      cv::Scalar mu, sd;
      cv::meanStdDev(fcol, mu, sd, ffl);
      double sdmax = 0;
      for (int ch = 0; ch < 3; ++ch) sdmax = std::max(sdmax, sd[ch]);
      // Again without the floor sample's outliers (glare marks, stains), which widen the
      // spread enough for a car near the floor's colour to pass as floor. Once: clipped again
      // and again, the spread of real floors (PS2.0) shrinks below their texture in the bay.
      {
        cv::Mat keep = ffl.clone();
        for (int y = 0; y < fr.height; ++y) {
          const cv::Vec3b* cp = fcol.ptr<cv::Vec3b>(y);
          uchar* kp = keep.ptr<uchar>(y);
          for (int x = 0; x < fr.width; ++x) {
            for (int ch = 0; ch < 3 && kp[x]; ++ch) {
              if (std::abs(cp[x][ch] - mu[ch]) > 2.0 * std::max(sd[ch], 1.0)) kp[x] = 0;
            }
          }
        }
        if (cv::countNonZero(keep) > nfl / 2) {
          cv::meanStdDev(fcol, mu, sd, keep);
          sdmax = 0;
          for (int ch = 0; ch < 3; ++ch) sdmax = std::max(sdmax, sd[ch]);
        }
      }
      // 30 grey levels on a floor of 70 or brighter; on a darker one (shade, dark pavers) a
      // car's colour lies as much nearer the floor's, so the least threshold scales with it.
      const double lum = (mu[0] + mu[1] + mu[2]) / 3.0;
      const double thr = std::max(30.0 * std::clamp(lum / 70.0, 0.5, 1.0), 2.5 * sdmax);
      // dev: unlike the floor; dev2: at half the threshold (for the stain rule below).
      const double thr2 = std::max(15.0, 0.5 * thr);
      // Per channel and grey level: bit 0 past thr, bit 1 past thr2 (a pixel's largest
      // channel deviation is past a threshold iff one channel's is).
      std::array<std::array<uchar, 256>, 3> past{};
      for (int ch = 0; ch < 3; ++ch) {
        for (int v = 0; v < 256; ++v) {
          const double dv = std::abs(v - mu[ch]);
          past[ch][v] = uchar((dv > thr ? 1 : 0) | (dv > thr2 ? 2 : 0));
        }
      }
      cv::Mat dev(box.size(), CV_8U), dev2(box.size(), CV_8U);
      for (int y = 0; y < box.height; ++y) {
        const cv::Vec3b* cp = col.ptr<cv::Vec3b>(y);
        unsigned char* dp = dev.ptr<unsigned char>(y);
        unsigned char* dp2 = dev2.ptr<unsigned char>(y);
        for (int x = 0; x < box.width; ++x) {
          const uchar b = past[0][cp[x][0]] | past[1][cp[x][1]] | past[2][cp[x][2]];
          dp[x] = (b & 1) ? 255 : 0;
          dp2[x] = (b & 2) ? 255 : 0;
        }
      }
      cv::Mat near_m(box.size(), CV_8U, cv::Scalar(0));
      std::vector<cv::Point> near_q = {inner[0], inner[1], (inner[1] + inner[2]) / 2,
                                       (inner[0] + inner[3]) / 2};
      cv::fillConvexPoly(near_m, near_q, cv::Scalar(255));
      const cv::Mat vnear = vin & near_m, vfar = vin & ~near_m;
      const int nn = cv::countNonZero(vnear), nf = cv::countNonZero(vfar);
      double fn = nn > 0 ? cv::countNonZero(dev & vnear) / double(nn) : 0.0;
      double ff = nf > 0 ? cv::countNonZero(dev & vfar) / double(nf) : 0.0;
      bool unlike = fn > opt.occupied_fraction || ff > opt.occupied_fraction;
      // A half more than 40 % unlike the floor holds something large, not stains (and the
      // labelling below would cost more than the rest of the bay's test).
      if (unlike && opt.stain_max_m > 0 && fn <= 0.4 && ff <= 0.4) {
        // Stains: flat marks on the floor (oil, water, patching) are compact blobs, while
        // anything standing up is smeared outward by the AVM into a long streak (a 0.5 m
        // cone 2.5 m from a camera 1 m up: 2.5 m) and a car is larger still. Blobs at most
        // stain_max_m across and half that squared in area, clear of the inner part's far
        // edge (where a streak would run on out of view) and of the edges of what is seen,
        // are left out.
        // Blobs at half the threshold: a stain's soft rim is part of it, and a tyre joins
        // the body of a car near the floor's colour.
        const cv::Rect R = cv::boundingRect(inner) & cv::Rect(0, 0, box.width, box.height);
        const cv::Rect seen_r(box.x + R.x, box.y + R.y, R.width, R.height);
        const cv::Mat blob = stain_mask(
            dev2(R), vin(R), rb(R),
            {seen_r.x == 0, seen_r.y == 0, seen_r.br().x == gray.cols, seen_r.br().y == gray.rows},
            cv::Point2d(inner[2] - R.tl()), cv::Point2d(inner[3] - R.tl()),
            std::max(3.0, 0.1 * lot_ppm), opt.stain_max_m * lot_ppm);
        if (cv::countNonZero(blob) > 0) {
          dev(R).setTo(0, blob);
          dev2(R).setTo(0, blob);
          // Stains make a bay empty only if it is otherwise very like the floor: the tyres
          // of a car whose body is near the floor's colour are compact dark blobs too.
          // (dev2 holds dev.)
          fn = nn > 0 ? cv::countNonZero(dev2 & vnear) / double(nn) : 0.0;
          ff = nf > 0 ? cv::countNonZero(dev2 & vfar) / double(nf) : 0.0;
          unlike = fn > opt.occupied_fraction || ff > opt.occupied_fraction;
        }
      }
      if (unlike && sees_back) {
        // The back band: what the bay ends at (a curb, a gutter, a verge, the foot of a
        // wall) is unlike the floor across the whole bay from some depth on. The first such
        // band going in, past three quarters of the depth and four fifths of the nominal
        // one (no car fits before it), with the floor clean before it, is not something in
        // the bay; the bay ends where the floor does.
        const double sin_t = std::sin(bay.theta);
        const int v_lo = cvRound(0.1 * vis), v_hi = cvRound(bay.depth);
        const int nu = 24;
        std::vector<double> row(std::max(0, v_hi - v_lo + 1), -1.0);
        for (int v = v_lo; v <= v_hi; ++v) {
          int n_dev = 0, n_in = 0;
          for (int k = 0; k < nu; ++k) {
            const double u = 0.15 + 0.7 * (k + 0.5) / nu;
            const Vector2d q =
                bay.a + u * bay.D * bay.eu + (v / sin_t) * bay.s - Vector2d(box.x, box.y);
            const int x = cvRound(q.x()), y = cvRound(q.y());
            if (x < 0 || y < 0 || x >= box.width || y >= box.height || !rb.at<uchar>(y, x)) {
              continue;
            }
            ++n_in;
            n_dev += dev.at<uchar>(y, x) != 0;
          }
          // Rows mostly unseen (past the image border, under the mask) are no evidence:
          // they stay -1.
          if (n_in >= nu * 3 / 4) row[v - v_lo] = double(n_dev) / n_in;
        }
        auto mean_from = [&](int v0, int v1, double& m) {
          double sum = 0;
          for (int v = v0; v <= v1; ++v) {
            if (row[v - v_lo] < 0) return false;
            sum += row[v - v_lo];
          }
          m = sum / std::max(1, v1 - v0 + 1);
          return true;
        };
        // The band's start: the first depth going in from which on 0.1 m of rows are
        // mostly unlike the floor (none: past the back).
        const int run = std::max(2, cvRound(0.1 * lot_ppm));
        int vb = v_hi + 1;
        for (int v = v_lo; v + run <= v_hi; ++v) {
          double m = 0;
          if (mean_from(v, v + run, m) && m >= 0.6) {
            vb = v;
            break;
          }
        }
        while (vb < v_hi && row[vb - v_lo] < 0.5) ++vb;
        if (vb <= v_hi) {
          const double margin = 0.1 * lot_ppm;
          const int v_end = cvRound(vb - margin);
          if (vb >= 0.75 * bay.depth && vb >= 0.8 * bay.nominal && v_end > v_lo) {
            // The part before the band: near and far halves as above.
            const int v_mid = (v_lo + v_end) / 2;
            double near = 0, far = 0;
            const bool seen_n = mean_from(v_lo, v_mid, near), seen_f = mean_from(v_mid, v_end, far);
            if (seen_n && seen_f && near <= opt.occupied_fraction && far <= opt.occupied_fraction) {
              unlike = false;
              if (vb < bay.depth) back = vb;
            }
          }
        }
      }
      if (unlike) occ = true;
    } else if (nfl > 20 && !occ) {
      cv::Scalar mu, sd;
      cv::meanStdDev(g, mu, sd, vfl);
      cv::Mat diff;
      cv::absdiff(g, cv::Scalar(mu[0]), diff);
      const double thr = std::max(35.0, 3.0 * sd[0]);
      const double frac = cv::countNonZero((diff > thr) & vin) / std::max(1.0, 1.0 * nin);
      if (frac > opt.occupied_fraction) occ = true;
    }
  }
  return {occ, back};
}

}  // namespace

const char* slot_type_name(SlotType t) {
  switch (t) {
    case SlotType::kPerpendicular:
      return "perpendicular";
    case SlotType::kParallel:
      return "parallel";
    case SlotType::kAngled:
      return "angled";
  }
  return "perpendicular";
}

std::optional<SlotType> slot_type_from_name(const std::string& s) {
  if (s == "perpendicular") return SlotType::kPerpendicular;
  if (s == "parallel") return SlotType::kParallel;
  if (s == "angled") return SlotType::kAngled;
  return std::nullopt;
}

namespace {

// slot_roi_mask into an existing buffer (reused across calls).
void fill_roi_mask(cv::Mat& roi, const cv::Size& size, const cv::Rect& vehicle, double strip_px) {
  roi.create(size, CV_8U);
  roi.setTo(cv::Scalar(strip_px > 0 && !vehicle.empty() ? 0 : 255));
  if (vehicle.empty()) return;
  if (strip_px > 0) {
    const int s = static_cast<int>(std::lround(strip_px));
    const cv::Rect all(0, 0, size.width, size.height);
    roi(cv::Rect(vehicle.x - s, 0, s, size.height) & all).setTo(255);
    roi(cv::Rect(vehicle.br().x, 0, s, size.height) & all).setTo(255);
  }
  roi(vehicle & cv::Rect(0, 0, size.width, size.height)).setTo(0);
}

}  // namespace

cv::Mat slot_roi_mask(const cv::Size& size, const cv::Rect& vehicle, double strip_px) {
  cv::Mat roi;
  fill_roi_mask(roi, size, vehicle, strip_px);
  return roi;
}

SlotDetectorOptions scaled_slot_options(double vehicle_length_m, double vehicle_width_m,
                                        SlotDetectorOptions o) {
  // The lot scales with the vehicle's width against a PS2.0-class car's 1.85 m (bays, painted
  // lines, the cars parked in them), as the simulator's generator and the surround module's
  // default AVM scale it.
  const double k = vehicle_width_m > 0 ? vehicle_width_m / 1.85 : vehicle_length_m / 4.8;
  for (double* v : {&o.line_width_m, &o.min_line_width_m, &o.max_line_width_m, &o.min_segment_m,
                    &o.junction_tolerance_m, &o.min_parallel_length_m, &o.max_parallel_length_m,
                    &o.perpendicular_depth_m, &o.min_bay_width_m, &o.max_bay_width_m,
                    &o.parallel_depth_m, &o.roi_strip_m}) {
    *v *= k;
  }
  o.lot_scale *= k;
  return o;
}

SlotDetector::SlotDetector(SlotDetectorOptions opt, const TemplateDatabase* db)
    : opt_(std::move(opt)), db_(db) {
  if (!db_ && opt_.use_templates) own_db_ = TemplateDatabase::generate();
}

SlotDetection SlotDetector::detect(const cv::Mat& image, const AvmFrame& frame) const {
  CV_Assert(!image.empty());
  const TemplateDatabase& db = db_ ? *db_ : own_db_;
  // Per-thread scratch images: fresh image-sized buffers on every call cost more in page
  // faults than the work done on them.
  thread_local cv::Mat gray_buf, roi_buf;
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray_buf, cv::COLOR_BGR2GRAY);
    gray = gray_buf;
  } else {
    gray = image;
  }
  const double ppm = frame.px_per_m;
  // Pixels per full-size-lot metre, for the fixed tolerances below.
  const double lot_ppm = ppm * opt_.lot_scale;
  Px px{opt_.junction_tolerance_m * ppm,
        opt_.min_bay_width_m * ppm,
        opt_.max_bay_width_m * ppm,
        opt_.min_parallel_length_m * ppm,
        opt_.max_parallel_length_m * ppm,
        opt_.perpendicular_depth_m * ppm,
        opt_.parallel_depth_m * ppm,
        ppm,
        lot_ppm};

  // ROI: the requested region minus pixels no camera saw (black), grown a little so their
  // border is never read as a painted edge.
  fill_roi_mask(roi_buf, gray.size(), opt_.vehicle_mask, opt_.roi_strip_m * ppm);
  cv::Mat roi = roi_buf;
  mask_unseen(gray, roi);

  LineFilterOptions fo = opt_.filter;
  fo.window = std::max(3, static_cast<int>(std::lround(opt_.line_width_m * ppm)));
  fo.min_width = std::max(2.0, opt_.min_line_width_m * ppm);
  fo.max_width = opt_.max_line_width_m * ppm;
  fo.step = std::max(1, opt_.scan_step);
  const LineFilterResult lf = detect_line_points(gray, roi, fo);
  LineFitOptions fit = opt_.fit;
  fit.max_gap = opt_.fit.max_gap * fo.step;
  fit.min_points = std::max(6, opt_.fit.min_points / fo.step);
  fit.min_length = opt_.min_segment_m * ppm;
  fit.merge_gap = 1.5 * lot_ppm;

  SlotDetection det;
  det.line_points = static_cast<int>(lf.points.size());
  det.lines = fit_line_segments(lf.points, fit);
  if (opt_.line_families_deg > 0) {
    align_to_line_families(det.lines, gray, roi, 1.5 * lot_ppm, opt_.line_families_deg);
  }
  // Ends where the paint ends: entrance points without an entrance line are line ends.
  // Worn lines: their ends carry on past gaps of up to 0.4 m of floor, for up to 2 m (4 m
  // when the line itself is worn).
  const double bridge = 2.0 * lot_ppm;
  refine_segment_ends(det.lines, gray, roi, 0.8 * lot_ppm, 2.0 * fo.step + 1.0, bridge,
                      0.4 * lot_ppm);
  const auto& segs = det.lines;

  std::vector<MarkingPoint> pts = find_junctions(segs, px, opt_.min_split_angle_deg, gray);
  Vector2d vehicle_px(gray.cols / 2.0, gray.rows / 2.0);
  if (!opt_.vehicle_mask.empty()) {
    vehicle_px = Vector2d(opt_.vehicle_mask.x + opt_.vehicle_mask.width / 2.0,
                          opt_.vehicle_mask.y + opt_.vehicle_mask.height / 2.0);
  }
  {
    auto extra = split_only_points(segs, pts, px, vehicle_px, opt_.min_split_angle_deg, roi);
    pts.insert(pts.end(), extra.begin(), extra.end());
  }
  {
    auto crossed = crossing_points(pts, segs, px, opt_.min_split_angle_deg);
    pts.insert(pts.end(), crossed.begin(), crossed.end());
  }
  if (opt_.corner_stub_m > 0) {
    auto corners = corner_points(segs, pts, gray, roi, px, opt_.corner_stub_m * lot_ppm);
    pts.insert(pts.end(), corners.begin(), corners.end());
  }

  // Slot hypotheses: neighbouring marking points whose split lines run the same way.
  std::vector<Hypothesis> hyps;
  const double cos_par = std::cos(12.0 * M_PI / 180.0);
  const double min_sin = std::sin(opt_.min_split_angle_deg * M_PI / 180.0);
  // The hypotheses of the points from `first_new` on (all, at first).
  auto add_hypotheses = [&](int first_new) {
    for (int i = 0; i < static_cast<int>(pts.size()); ++i) {
      for (int j = 0; j < static_cast<int>(pts.size()); ++j) {
        if (i == j || (i < first_new && j < first_new)) continue;
        const MarkingPoint& a = pts[i];
        const MarkingPoint& b = pts[j];
        if (a.split_dir.dot(b.split_dir) < cos_par) continue;
        if (a.split == b.split) continue;
        const Vector2d e = b.px - a.px;
        const double D = e.norm();
        if (D < px.min_w * 0.8) continue;
        const Vector2d eu = e / D;
        // Orientation convention: the bay lies on the left of i -> j in image coordinates
        // (cross > 0), so each pair is considered once.
        const Vector2d s = (a.split_dir + b.split_dir).normalized();
        if (cross2(eu, s) <= 0) continue;
        const double sin_t = cross2(eu, s);
        if (sin_t < min_sin) continue;
        // The entrance runs along each point's entrance line (or, for a point from split lines
        // alone, along the row of line ends it was found in).
        if (std::abs(eu.dot(a.entrance_dir)) < std::cos(12.0 * M_PI / 180.0)) continue;
        if (std::abs(eu.dot(b.entrance_dir)) < std::cos(12.0 * M_PI / 180.0)) continue;
        const double theta = std::atan2(sin_t, eu.dot(s));
        const double across = D * sin_t;
        const bool square = std::abs(theta - M_PI / 2) < 12.0 * M_PI / 180.0;
        SlotType type;
        // Parallel bays are shallow: a separating line much longer than their depth means a row
        // of perpendicular bays whose middle junction was missed.
        // (A point where an entrance line meets the vehicle mask has no split line seen.)
        const double longest = std::max(a.split >= 0 ? segs[a.split].length : 0.0,
                                        b.split >= 0 ? segs[b.split].length : 0.0);
        if (square && D >= px.min_par && D <= px.max_par &&
            longest < px.depth_par + 0.8 * lot_ppm) {
          type = SlotType::kParallel;
        } else if (across >= px.min_w && across <= px.max_w) {
          type = square ? SlotType::kPerpendicular : SlotType::kAngled;
        } else {
          continue;
        }
        // Neighbours only: no other marking point on the entrance between the two.
        bool between = false;
        for (int k = 0; k < static_cast<int>(pts.size()) && !between; ++k) {
          if (k == i || k == j) continue;
          const Vector2d q = pts[k].px - a.px;
          const double t = q.dot(eu);
          if (t > 0.2 * D && t < 0.8 * D && std::abs(cross2(eu, q)) < px.tol &&
              pts[k].split_dir.dot(s) > cos_par) {
            between = true;
          }
        }
        // ... nor a separating line starting there whose end was not made a point (a bay seen
        // through a parked car, or a far end): two bays, not one.
        for (int k = 0; k < static_cast<int>(segs.size()) && !between; ++k) {
          const LineSegment& sg = segs[k];
          if (k == a.split || k == b.split || std::abs(sg.dir.dot(s)) < cos_par) continue;
          if (sg.length < 2.0 * px.tol) continue;
          const Vector2d near = s.dot(sg.p1 - sg.p0) > 0 ? sg.p0 : sg.p1;
          const Vector2d q = near - a.px;
          const double t = q.dot(eu);
          // The line's entrance end lies on the entrance between the two points.
          const double off =
              (q - t * eu).dot(s) / std::max(0.2, std::abs(s.dot(Vector2d(-eu.y(), eu.x()))));
          if (t > 0.2 * D && t < 0.8 * D && std::abs(off) < 2.0 * px.tol) between = true;
          if (!between) {
            // ... or one that runs from the aisle across the entrance into the bay (its end in
            // the aisle merged with some mark there): also two bays.
            const Vector2d nn(-eu.y(), eu.x());
            const Vector2d far = near == sg.p0 ? sg.p1 : sg.p0;
            const double den = cross2(eu, sg.dir);
            if (std::abs(den) > 1e-6) {
              const double tc = cross2(sg.p0 - a.px, sg.dir) / den;
              if (tc > 0.2 * D && tc < 0.8 * D && nn.dot(near - a.px) < 2.0 * px.tol &&
                  nn.dot(far - a.px) > 3.0 * px.tol) {
                between = true;
              }
            }
          }
        }
        // A parallel bay's length is empty floor: a worn separating line across its middle
        // (too worn to fit or to end in a point) makes it two perpendicular bays.
        if (type == SlotType::kParallel && opt_.parallel_middle_paint > 0 &&
            (a.split >= 0 || b.split >= 0)) {
          const LineSegment& ref = segs[a.split >= 0 ? a.split : b.split];
          const double c0 = 0.5 * ref.contrast;
          for (double t = 0.3 * D; t <= 0.7 * D && !between; t += 2.0) {
            const Vector2d p = a.px + eu * t;
            between =
                paint_share(gray, roi, p + s * (0.15 * px.depth_par), p + s * (0.85 * px.depth_par),
                            ref.width, c0) >= opt_.parallel_middle_paint;
          }
        }
        if (between) continue;
        hyps.push_back({i, j, type, D, theta});
      }
    }
  };

  std::vector<Slot> slots;
  std::vector<std::array<int, 2>> slot_pts;
  auto score_hypothesis = [&](const Hypothesis& h) {
    const MarkingPoint& a = pts[h.i];
    const MarkingPoint& b = pts[h.j];
    const Vector2d eu = (b.px - a.px) / h.D;
    const Vector2d n(-eu.y(), eu.x());  // into the bay (cross(eu, s) > 0 in image coords)
    const Vector2d s = (a.split_dir + b.split_dir).normalized();
    const double nominal = h.type == SlotType::kParallel ? px.depth_par : px.depth_perp;
    // Depth: a painted base line if one is seen, else where both split lines end inside the
    // ROI at the same depth, else the nominal depth.
    double depth = nominal;
    bool base = false, depth_seen = false;
    for (const auto& sg : segs) {
      if (std::abs(sg.dir.dot(eu)) < std::cos(10.0 * M_PI / 180.0)) continue;
      const double d0 = n.dot(sg.p0 - a.px), d1 = n.dot(sg.p1 - a.px);
      const double d = 0.5 * (d0 + d1);
      if (d < 0.5 * nominal || d > 1.4 * nominal) continue;
      double u0 = eu.dot(sg.p0 - a.px), u1 = eu.dot(sg.p1 - a.px);
      if (u0 > u1) std::swap(u0, u1);
      const double shift = d / std::tan(h.theta);
      const double ov = std::min(u1, h.D + shift) - std::max(u0, shift);
      if (ov < 0.4 * h.D) continue;
      depth = d;
      base = true;
      break;
    }
    if (!base && a.split >= 0 && b.split >= 0 && a.split != b.split) {
      auto far_end = [&](const MarkingPoint& m) {
        const LineSegment& sg = segs[m.split];
        return (sg.p0 - m.px).squaredNorm() > (sg.p1 - m.px).squaredNorm() ? sg.p0 : sg.p1;
      };
      const Vector2d fa = far_end(a), fb = far_end(b);
      const double dfa = n.dot(fa - a.px), dfb = n.dot(fb - a.px);
      if (inside(roi, fa, 6) && inside(roi, fb, 6) && std::abs(dfa - dfb) < 0.5 * lot_ppm &&
          0.5 * (dfa + dfb) > 0.6 * nominal && 0.5 * (dfa + dfb) < 1.4 * nominal) {
        depth = 0.5 * (dfa + dfb);
        depth_seen = true;
      }
    }
    const Vector2d back = s * (depth / std::sin(h.theta));

    Slot slot;
    // Entrance-left as seen driving in along s: larger dot with left = (s.y, -s.x) (y down).
    const Vector2d left(s.y(), -s.x());
    const bool a_left = left.dot(a.px) >= left.dot(b.px);
    const Vector2d el = a_left ? a.px : b.px, er = a_left ? b.px : a.px;
    slot.corners = {el, er, er + back, el + back};
    slot.points = {h.i, h.j};
    slot.type = h.type;
    slot.base_line = base;
    slot.depth_measured = base || depth_seen;
    slot.width_m = h.D / ppm;
    slot.depth_m = depth / ppm;
    slot.angle_deg = h.theta * 180.0 / M_PI;

    // Template confirmation: rectify the line image into the normalized bay frame.
    if (opt_.use_templates && !db.empty()) {
      const double span = 1.0 + 2.0 * kMargin;
      // Patch pixel (c, r) -> AVM: a + u * D * eu + v * depth * n.
      const double su = span * h.D / kPatch, sv = span * depth / kPatch;
      const Vector2d o =
          a.px + (-kMargin * h.D) * eu + (-kMargin * depth) * n + 0.5 * su * eu + 0.5 * sv * n;
      cv::Mat M = (cv::Mat_<double>(2, 3) << su * eu.x(), sv * n.x(), o.x(), su * eu.y(),
                   sv * n.y(), o.y());
      // The detected line segments drawn straight into the patch frame (8x supersampled): the
      // target image of the template matching.
      cv::Mat Minv;
      cv::invertAffineTransform(M, Minv);
      const int ss = 4;
      cv::Mat big(kPatch * ss, kPatch * ss, CV_8U, cv::Scalar(0));
      const double big_size = kPatch * ss;
      auto to_big = [&](const Vector2d& p) {
        const double c =
            Minv.at<double>(0, 0) * p.x() + Minv.at<double>(0, 1) * p.y() + Minv.at<double>(0, 2);
        const double r =
            Minv.at<double>(1, 0) * p.x() + Minv.at<double>(1, 1) * p.y() + Minv.at<double>(1, 2);
        return cv::Point2d((c + 0.5) * ss, (r + 0.5) * ss);
      };
      for (const auto& sg : segs) {
        {
          // Segments wholly on one side of the patch cannot touch it.
          const cv::Point2d q0 = to_big(sg.p0), q1 = to_big(sg.p1);
          const double pad =
              0.5 * std::max(2.0, sg.width) * ss * kPatch / std::min(span * h.D, span * depth) +
              2.0;
          if ((q0.x < -pad && q1.x < -pad) || (q0.y < -pad && q1.y < -pad) ||
              (q0.x > big_size + pad && q1.x > big_size + pad) ||
              (q0.y > big_size + pad && q1.y > big_size + pad)) {
            continue;
          }
        }
        const Vector2d hw = 0.5 * std::max(2.0, sg.width) * sg.normal();
        const Vector2d he = 0.5 * std::max(2.0, sg.width) * sg.dir;
        std::vector<cv::Point> q;
        const std::array<Vector2d, 4> corners = {
            Vector2d(sg.p0 - he + hw), Vector2d(sg.p1 + he + hw), Vector2d(sg.p1 + he - hw),
            Vector2d(sg.p0 - he - hw)};
        for (const Vector2d& c : corners) {
          const cv::Point2d b2 = to_big(c);
          // Far-off corners are clamped; fillConvexPoly clips the rest.
          q.emplace_back(cvRound(std::clamp(b2.x, -1e5, 1e5)),
                         cvRound(std::clamp(b2.y, -1e5, 1e5)));
        }
        cv::fillConvexPoly(big, q, cv::Scalar(255));
      }
      cv::Mat patch, pmask;
      cv::resize(big, patch, cv::Size(kPatch, kPatch), 0, 0, cv::INTER_AREA);
      cv::warpAffine(roi, pmask, M, {kPatch, kPatch}, cv::INTER_NEAREST | cv::WARP_INVERSE_MAP,
                     cv::BORDER_CONSTANT, 0);
      cv::Mat pf;
      patch.convertTo(pf, CV_32F, 1.0 / 255.0);
      cv::GaussianBlur(pf, pf, cv::Size(3, 3), 0.8);
      // A parked car hides the lines behind it: pixels inside the bay unlike the aisle floor
      // just outside the entrance, where no line was found, cannot say whether the template's
      // lines are there, so they leave the comparison (as pixels outside the image do).
      const double hidden = image.channels() == 3 ? hide_occluded(image, M, pf, pmask) : 0.0;
      // Nothing left to judge by.
      if (hidden > 0.95) {
        det.hypotheses.push_back({a.px, b.px, h.type, 0.0, "", "hidden"});
        return;
      }
      std::vector<std::string> fam;
      if (h.type == SlotType::kParallel) {
        fam = {"parallel"};
      } else {
        fam = {"perpendicular", "angled"};
      }
      // Bays without any entrance line rest on two lines alone: ask for a clearer match. Two
      // junctions on a painted entrance line are strong evidence by themselves: a weaker match
      // will do (separating lines painted as short stubs match full-depth templates poorly).
      const bool weak = !(a.has_entrance_line || a.hidden_junction) ||
                        !(b.has_entrance_line || b.hidden_junction);
      // Stub templates are marks on an entrance line: only two junctions on one can match them.
      const auto m = db.best_match(pf, pmask, fam, slot.angle_deg, 15.0, !weak);
      slot.score = std::max(0.0, m.score);
      if (m.index >= 0) {
        slot.template_name = db.templates()[m.index].spec.name();
        slot.stub = db.templates()[m.index].spec.split_m > 0;
      }
      const bool loose = a.relaxed || b.relaxed;
      if (slot.score < opt_.min_score + (loose ? 0.3 : weak ? 0.15 : -0.15)) {
        det.hypotheses.push_back({a.px, b.px, h.type, slot.score, slot.template_name, "score"});
        return;
      }
    } else {
      slot.score = 1.0;
    }

    // Occupancy (judge_occupancy); a back band short of the depth is where the bay ends.
    {
      const Occupancy occ = judge_occupancy(
          image, gray, roi, {a.px, eu, s, h.D, h.theta, depth, nominal}, opt_, lot_ppm);
      if (occ.back) {
        depth = *occ.back;
        const Vector2d bk = s * (depth / std::sin(h.theta));
        slot.corners[2] = slot.corners[1] + bk;
        slot.corners[3] = slot.corners[0] + bk;
        slot.depth_m = depth / ppm;
        slot.depth_measured = true;
      }
      slot.occupied = occ.occupied;
    }
    slots.push_back(slot);
    slot_pts.push_back({h.i, h.j});
  };

  // Overlapping slots (the same bay from two hypotheses): keep the better-scored; a closed
  // rectangle reads as a bay from either end, and the entrance is the end facing the aisle the
  // vehicle drives in, so between such near-equals the entrance nearer the vehicle wins.
  auto quad = [](const Slot& sl) {
    // Shrunk a little: neighbours share an edge, which the intersection must not count.
    const Vector2d m = 0.25 * (sl.corners[0] + sl.corners[1] + sl.corners[2] + sl.corners[3]);
    std::vector<cv::Point2f> q;
    for (const auto& c : sl.corners) {
      const Vector2d p = m + 0.95 * (c - m);
      q.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()));
    }
    if (cv::contourArea(q, true) < 0) std::reverse(q.begin(), q.end());
    return q;
  };
  auto entrance_dist = [&](const Slot& sl) {
    return (0.5 * (sl.corners[0] + sl.corners[1]) - vehicle_px).norm();
  };
  // The kept slots (logged as such with `log`).
  auto select = [&](bool log) {
    std::vector<int> order(slots.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
    std::sort(order.begin(), order.end(), [&](int x, int y) {
      if (std::abs(slots[x].score - slots[y].score) < 0.15) {
        return entrance_dist(slots[x]) < entrance_dist(slots[y]);
      }
      return slots[x].score > slots[y].score;
    });
    // Bays found to be two (below) leave the selection, and it is made again without them:
    // their halves, which overlapped them, may then be kept.
    std::vector<char> doubled(slots.size(), 0);
    std::vector<int> keep;
    for (;;) {
      keep.clear();
      for (int k : order) {
        if (doubled[k]) continue;
        bool clash = false;
        const auto qk = quad(slots[k]);
        const double ak = cv::contourArea(qk);
        for (int q : keep) {
          const auto qq = quad(slots[q]);
          std::vector<cv::Point2f> inter;
          const double ai = cv::intersectConvexConvex(qk, qq, inter, true);
          const double au = ak + cv::contourArea(qq) - ai;
          if (au > 0 && ai / au > 0.3) clash = true;
          // A bay cannot contain another's entrance point strictly inside its entrance.
          const Vector2d c = 0.5 * (slots[k].corners[0] + slots[k].corners[1]);
          const Vector2d cq = 0.5 * (slots[q].corners[0] + slots[q].corners[1]);
          if ((c - cq).norm() < 0.4 * (slots[q].corners[1] - slots[q].corners[0]).norm())
            clash = true;
          // A marking point lies on one entrance line: bays sharing one have their entrances
          // in line (neighbours in a row), not across each other.
          const auto [su, sw] = shared_corner(slots[k], slots[q], px.tol);
          if (su >= 0 && !entrances_in_line(slots[k], slots[q]) &&
              !(opt_.align_rows && short_shared_end(slots[k], su, slots[q], sw, 1.0 * lot_ppm))) {
            clash = true;
          }
        }
        if (!clash) keep.push_back(k);
      }
      // The bays of a row are of one width: a bay about twice as wide as a kept neighbour that
      // shares an entrance point with it, entrance in line, is two bays whose middle separating
      // line a parked car hides (its template match cannot tell: the hidden pixels do not
      // count; with short lines under the car the pair may even read as a parallel bay).
      bool any = false;
      for (size_t u = 0; u < keep.size(); ++u) {
        const Slot& w = slots[keep[u]];
        const Vector2d ew = w.corners[1] - w.corners[0];
        for (size_t q = 0; q < keep.size(); ++q) {
          const Slot& n = slots[keep[q]];
          if (q == u) continue;
          const Vector2d en = n.corners[1] - n.corners[0];
          const double ratio = ew.norm() / std::max(1e-9, en.norm());
          if (ratio < 1.7 || ratio > 2.3) continue;
          if (entrances_in_line(w, n) && shared_corner(w, n, px.tol)[0] >= 0) {
            doubled[keep[u]] = 1;
            any = true;
            break;
          }
        }
      }
      if (!any) break;
    }
    if (log) {
      std::vector<char> kept(slots.size(), 0);
      for (int k : keep) kept[k] = 1;
      for (int k : order) {
        det.hypotheses.push_back({slots[k].corners[0], slots[k].corners[1], slots[k].type,
                                  slots[k].score, slots[k].template_name,
                                  doubled[k] ? "double"
                                  : kept[k]  ? "kept"
                                             : "overlap"});
      }
    }
    return keep;
  };

  add_hypotheses(0);
  for (const Hypothesis& h : hyps) score_hypothesis(h);
  std::vector<int> keep = select(false);
  // Row completion: the separating line beside a kept bay's outer point, one bay on along the
  // row, read on the image (find_row_line); a line found gives a new marking point, paired and
  // confirmed like any other. A few rounds, so a row is followed bay by bay.
  std::vector<Vector2d> tried;  // predictions already read (each is read once)
  for (int round = 0; round < (opt_.complete_rows ? 3 : 0); ++round) {
    const int first_new = static_cast<int>(pts.size());
    const size_t kept_before = keep.size();
    for (int k : keep) {
      const Slot& sl = slots[k];
      // Copies: new points are appended to pts below.
      const MarkingPoint pa = pts[slot_pts[k][0]];
      const MarkingPoint pb = pts[slot_pts[k][1]];
      if (pa.split < 0 || pb.split < 0) continue;
      const Vector2d s = (pa.split_dir + pb.split_dir).normalized();
      for (int e = 0; e < 2; ++e) {
        const MarkingPoint& P = e == 0 ? pa : pb;
        const MarkingPoint& Q = e == 0 ? pb : pa;
        const Vector2d step = P.px - Q.px;
        const double W = step.norm();
        const Vector2d eu = step / W;
        const Vector2d c = P.px + step;
        // Not where a kept bay (or a point already found) is.
        bool known = false;
        for (int q : keep) {
          const Vector2d mid = 0.5 * (slots[q].corners[0] + slots[q].corners[1]);
          known = known || (mid - (P.px + 0.5 * step)).norm() < 0.3 * W;
        }
        for (size_t q = first_new; q < pts.size() && !known; ++q) {
          known = (pts[q].px - c).norm() < 0.3 * W;
        }
        for (const Vector2d& t : tried) known = known || (t - c).norm() < 0.3 * W;
        if (known) continue;
        tried.push_back(c);
        // The next junction hidden: the prediction lies under the vehicle mask or where no
        // camera sees (PS2.0's black box), and a painted entrance line in line with P's ends
        // near it, at that region's edge. The point is that end: the separating line is
        // hidden, the junction's place is not.
        if (P.has_entrance_line && !inside(roi, c, 0)) {
          const double cos6 = std::cos(6.0 * M_PI / 180.0);
          const Vector2d nrm(-eu.y(), eu.x());
          int best_q = -1;
          Vector2d best_end = Vector2d::Zero();
          double best_d = 0.3 * W;
          for (int q = 0; q < static_cast<int>(segs.size()); ++q) {
            const LineSegment& sg = segs[q];
            if (std::abs(sg.dir.dot(eu)) < cos6 || sg.length < 2.0 * px.tol) continue;
            if (std::abs(nrm.dot(sg.p0 - P.px)) > px.tol ||
                std::abs(nrm.dot(sg.p1 - P.px)) > px.tol)
              continue;
            for (const Vector2d& end : {sg.p0, sg.p1}) {
              const double d = (end - c).norm();
              const Vector2d toward = (c - end) / std::max(1e-9, d);
              if (d < best_d && !inside(roi, end + toward * (0.5 * px.tol), 0)) {
                best_d = d;
                best_q = q;
                best_end = end;
              }
            }
          }
          if (best_q >= 0) {
            MarkingPoint m;
            m.px = best_end;
            m.split_dir = P.split_dir;
            m.entrance_dir = eu;
            m.has_entrance_line = false;
            m.hidden_junction = true;
            m.split = -1;
            m.entrance = best_q;
            det.row_reads.push_back({c, P.px, 1.0, true});
            pts.push_back(m);
          }
          continue;
        }
        // A fitted line already there (one the pairing refused: its paint unlike the row's,
        // blurred far from the cameras or in a car's shadow): its entrance end is the point.
        int found = -1;
        double found_d = 0.3 * W;
        for (int q = 0; q < static_cast<int>(segs.size()); ++q) {
          const LineSegment& sg = segs[q];
          if (q == pa.split || q == pb.split || sg.length < 2.0 * px.tol) continue;
          if (std::abs(sg.dir.dot(s)) < std::cos(6.0 * M_PI / 180.0)) continue;
          const Vector2d near = s.dot(sg.p1 - sg.p0) > 0 ? sg.p0 : sg.p1;
          const double along = std::abs(eu.dot(near - c)), depth = std::abs(s.dot(near - c));
          if (depth < 2.0 * px.tol && along < found_d) {
            found = q;
            found_d = along;
          }
        }
        const double c0 =
            std::max(5.0, 0.35 * std::min(segs[pa.split].contrast, segs[pb.split].contrast));
        if (found >= 0) {
          const LineSegment& sg = segs[found];
          MarkingPoint m;
          m.px = s.dot(sg.p1 - sg.p0) > 0 ? sg.p0 : sg.p1;
          m.split_dir = sg.dir.dot(s) > 0 ? sg.dir : Vector2d(-sg.dir);
          // A worn end short of the row: where paint goes on out to the row's entrance line
          // (through P along the entrance), the point is where the line meets it.
          const double den = cross2(m.split_dir, eu);
          if (std::abs(den) > 0.3) {
            const Vector2d x = m.px + (cross2(P.px - m.px, eu) / den) * m.split_dir;
            if (m.split_dir.dot(m.px - x) > px.tol &&
                paint_share(gray, roi, x, m.px, sg.width, c0) >= 0.3) {
              m.px = x;
            }
          }
          m.entrance_dir = eu;
          m.has_entrance_line = false;
          m.split = found;
          // Already a point with this entrance: its hypothesis with P has been judged.
          bool dup = false;
          for (const auto& q : pts) {
            dup = dup || (q.split == found && (q.px - m.px).norm() < px.tol &&
                          std::abs(q.entrance_dir.dot(eu)) > std::cos(12.0 * M_PI / 180.0));
          }
          det.row_reads.push_back({c, P.px, 1.0, true});
          if (!dup) pts.push_back(m);
          continue;
        }
        const double max_len = (sl.type == SlotType::kParallel ? px.depth_par : px.depth_perp) /
                               std::max(0.3, std::abs(cross2(eu, s)));
        double cov = 0;
        auto line = find_row_line(gray, roi, c, eu, s, W, fo.window, c0, lot_ppm, max_len, &cov);
        det.row_reads.push_back({c, P.px, cov, line.has_value()});
        if (!line) continue;
        {
          // Its entrance end where the paint ends, as for the fitted lines.
          std::vector<LineSegment> one{*line};
          refine_segment_ends(one, gray, roi, 0.8 * lot_ppm, 2.0 * fo.step + 1.0, bridge,
                              0.4 * lot_ppm);
          line = one[0];
        }
        det.lines.push_back(*line);
        MarkingPoint m;
        m.px = line->p0;
        m.split_dir = line->dir;
        m.entrance_dir = eu;
        m.has_entrance_line = false;
        m.split = static_cast<int>(det.lines.size()) - 1;
        pts.push_back(m);
      }
    }
    if (static_cast<int>(pts.size()) == first_new) break;
    const size_t h0 = hyps.size();
    add_hypotheses(first_new);
    for (size_t h = h0; h < hyps.size(); ++h) score_hypothesis(hyps[h]);
    keep = select(false);
    if (keep.size() <= kept_before) break;
  }
  det.candidates = pts;
  keep = select(true);
  // The separating lines of one bay are painted alike, and not both far fainter than the
  // brightest line of the bay's row (floor joints beyond a row's end, in line with it); or the
  // faint one lies between two bright ones of its row (far from the cameras or in a shadow). A
  // bay between a bright marking (an arrow's shaft, a row's last line) and a faint floor joint
  // beyond it is not one.
  if (opt_.min_paint_ratio > 0) {
    const double ratio = opt_.min_paint_ratio;
    auto paint = [&](const MarkingPoint& m) { return line_paint(segs[m.split]); };
    const int n = static_cast<int>(keep.size());
    // Rows: the kept bays joined through shared points, entrances in line.
    std::vector<int> root(n);
    for (int u = 0; u < n; ++u) root[u] = u;
    auto find = [&](int u) {
      while (root[u] != u) u = root[u] = root[root[u]];
      return u;
    };
    auto neighbours = [&](int u, int w) {
      return entrances_in_line(slots[keep[u]], slots[keep[w]]) &&
             shared_corner(slots[keep[u]], slots[keep[w]], px.tol)[0] >= 0;
    };
    for (int u = 0; u < n; ++u) {
      for (int w = u + 1; w < n; ++w) {
        if (neighbours(u, w)) root[find(u)] = find(w);
      }
    }
    auto both_lines = [&](int u) {
      return pts[slot_pts[keep[u]][0]].split >= 0 && pts[slot_pts[keep[u]][1]].split >= 0;
    };
    std::vector<double> row_max(n, 0.0);
    std::vector<int> row_size(n, 0);
    for (int u = 0; u < n; ++u) {
      ++row_size[find(u)];
      for (int e = 0; e < 2; ++e) {
        const MarkingPoint& m = pts[slot_pts[keep[u]][e]];
        if (m.split >= 0) row_max[find(u)] = std::max(row_max[find(u)], paint(m));
      }
    }
    // A lone bay's row is what the image shows of it: lines running its way with an end within
    // two bay widths of its entrance.
    for (int u = 0; u < n; ++u) {
      if (row_size[find(u)] != 1 || !both_lines(u)) continue;
      const Slot& sl = slots[keep[u]];
      const Vector2d mid = 0.5 * (sl.corners[0] + sl.corners[1]);
      const double reach = 2.0 * (sl.corners[1] - sl.corners[0]).norm();
      const Vector2d dir = segs[pts[slot_pts[keep[u]][0]].split].dir;
      for (const LineSegment& l : segs) {
        if (l.length < 0.5 * lot_ppm || std::abs(l.dir.dot(dir)) < std::cos(6.0 * M_PI / 180.0)) {
          continue;
        }
        if (std::min((l.p0 - mid).norm(), (l.p1 - mid).norm()) > reach) continue;
        row_max[u] = std::max(row_max[u], line_paint(l));
      }
    }
    std::vector<int> rest;
    for (int u = 0; u < n; ++u) {
      const int k = keep[u];
      bool ok = !both_lines(u);
      if (!ok) {
        const MarkingPoint& a = pts[slot_pts[k][0]];
        const MarkingPoint& b = pts[slot_pts[k][1]];
        const double pa = paint(a), pb = paint(b);
        const double lo = std::min(pa, pb), hi = std::max(pa, pb);
        if (lo >= ratio * hi) {
          ok = hi >= ratio * row_max[find(u)];
        } else {
          // The next bay of the row across the faint line: its other line is bright too.
          const Vector2d faint = pa < pb ? a.px : b.px;
          for (int w = 0; w < n && !ok; ++w) {
            if (w == u || !neighbours(u, w)) continue;
            const int at = shared_corner(slots[k], slots[keep[w]], px.tol)[0];
            if (at < 0 || (slots[k].corners[at] - faint).norm() >= px.tol) continue;
            const MarkingPoint& q0 = pts[slot_pts[keep[w]][0]];
            const MarkingPoint& q1 = pts[slot_pts[keep[w]][1]];
            const MarkingPoint& other =
                (q0.px - faint).squaredNorm() > (q1.px - faint).squaredNorm() ? q0 : q1;
            ok = other.split < 0 || paint(other) >= ratio * hi;
          }
        }
      }
      if (ok) {
        rest.push_back(k);
        continue;
      }
      for (auto& h : det.hypotheses) {
        if (h.outcome == "kept" && h.a == slots[k].corners[0] && h.b == slots[k].corners[1]) {
          h.outcome = "unlike";
        }
      }
    }
    keep = std::move(rest);
  }
  if (opt_.align_rows) {
    align_rows(slots, keep, slot_pts, pts, det.lines, px.tol, std::max(2.0, 0.06 * lot_ppm),
               1.0 * lot_ppm, opt_.lone_bay_square_m * lot_ppm, 1.5 * lot_ppm, ppm);
  }
  // Output: the marking points of the kept slots, deduplicated.
  for (int k : keep) {
    Slot s = slots[k];
    for (int e = 0; e < 2; ++e) {
      // points[e] is the marking point at corners[e] (entrance-left, then entrance-right).
      const MarkingPoint& m0 = pts[slot_pts[k][0]];
      const MarkingPoint& m1 = pts[slot_pts[k][1]];
      const MarkingPoint& m =
          (m0.px - s.corners[e]).squaredNorm() <= (m1.px - s.corners[e]).squaredNorm() ? m0 : m1;
      int idx = -1;
      for (size_t q = 0; q < det.marking_points.size(); ++q) {
        if ((det.marking_points[q].px - m.px).norm() < px.tol) idx = static_cast<int>(q);
      }
      if (idx < 0) {
        idx = static_cast<int>(det.marking_points.size());
        det.marking_points.push_back(m);
      }
      s.points[e] = idx;
    }
    for (int c = 0; c < 4; ++c) s.corners_m[c] = frame.to_vehicle(s.corners[c]);
    det.slots.push_back(s);
  }
  return det;
}

namespace {

// A known bay in one AVM's pixels, for the looks from inside it: entrance corner a, the unit
// direction eu to the other corner at distance D, the entrance line's normal n into the bay.
struct KnownBay {
  Vector2d a, eu, n;
  double D = 0;
  // Where a line running along `dir` through p crosses the entrance line, in bay widths from
  // a: the row's separating lines sit near whole numbers (this bay's at 0 and 1, the
  // neighbours' at -1 and 2); that number, or nullopt for a line off the row.
  std::optional<double> row_place(const Vector2d& p, const Vector2d& dir, double tol) const {
    const Vector2d q = p - dir * (n.dot(p - a) / n.dot(dir));
    const double k = eu.dot(q - a) / D, kr = std::round(k);
    if (kr < -1 || kr > 2 || std::abs(k - kr) * D > 2.0 * tol) return std::nullopt;
    return kr;
  }
};

// nullopt for an entrance under a pixel wide, or an axis within 17 degrees of it.
std::optional<KnownBay> known_bay(const Vector2d& a, const Vector2d& b, const Vector2d& axis) {
  KnownBay k;
  k.a = a;
  k.D = (b - a).norm();
  if (k.D < 1.0) return std::nullopt;
  k.eu = (b - a) / k.D;
  k.n = Vector2d(-k.eu.y(), k.eu.x());
  if (k.n.dot(axis) < 0) k.n = -k.n;
  if (k.n.dot(axis) < 0.3) return std::nullopt;
  return k;
}

// A bay in the vehicle frame (entrance corners first) as this AVM's entrance corners and unit
// axis, in pixels.
std::optional<std::array<Vector2d, 3>> bay_in_pixels(const AvmFrame& frame,
                                                     const std::array<Vector2d, 4>& corners_m) {
  const Vector2d into = 0.5 * (corners_m[2] + corners_m[3]) - 0.5 * (corners_m[0] + corners_m[1]);
  if (into.norm() < 1e-9) return std::nullopt;
  const Vector2d a = frame.to_pixel(corners_m[0]), b = frame.to_pixel(corners_m[1]);
  return std::array<Vector2d, 3>{
      a, b, (frame.to_pixel(corners_m[0] + into.normalized()) - a).normalized()};
}

}  // namespace

std::optional<double> SlotDetector::measure_back(const cv::Mat& image, const AvmFrame& frame,
                                                 const SlotDetection& det, const Vector2d& a,
                                                 const Vector2d& b, const Vector2d& axis,
                                                 SlotType type) const {
  const double ppm = frame.px_per_m, lot_ppm = ppm * opt_.lot_scale;
  const auto bay = known_bay(a, b, axis);
  if (!bay || image.empty()) return std::nullopt;
  const double D = bay->D;
  const Vector2d eu = bay->eu, n = bay->n;
  const double cos_in = n.dot(axis);  // across the entrance per unit along the axis
  // Across the entrance line, as detect() places an angled bay's back.
  const double nominal =
      (type == SlotType::kParallel ? opt_.parallel_depth_m : opt_.perpendicular_depth_m) * ppm;
  // The ROI as detect() saw it: line ends next to unseen pixels were not seen to end.
  cv::Mat gray;
  if (image.channels() == 3) {
    cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  } else {
    gray = image;
  }
  cv::Mat roi;
  fill_roi_mask(roi, gray.size(), opt_.vehicle_mask, 0.0);
  mask_unseen(gray, roi);
  const double tol = opt_.junction_tolerance_m * ppm;
  // Along the entrance line, the back of the bay is offset by this per unit of depth.
  const double slant = eu.dot(axis) / cos_in;
  // The row's lines along the axis (KnownBay::row_place).
  auto row_place = [&](const LineSegment& sg) -> std::optional<double> {
    if (std::abs(sg.dir.dot(axis)) < std::cos(6.0 * M_PI / 180.0)) return std::nullopt;
    if (sg.length < 0.5 * lot_ppm) return std::nullopt;
    return bay->row_place(sg.p0, sg.dir, tol);
  };
  // The paint of the bay's own separating lines (beside the car, in full view): a base line is
  // painted like them, a floor joint or a shadow's edge is not.
  const LineSegment* ref = nullptr;
  for (const auto& sg : det.lines) {
    const auto k = row_place(sg);
    if (k && (*k == 0 || *k == 1) && (!ref || sg.length > ref->length)) ref = &sg;
  }
  if (!ref) return std::nullopt;

  // A base line: paint along the entrance line at one depth, over the bay and the next bay on
  // either side (the row's back line runs on behind its neighbours, where the car may hide the
  // bay's own stretch). Read on the image at every depth in reach: what lines the detector
  // fitted there may break at the car's mask. The paint must stand out by half the contrast of
  // the bay's separating lines (a floor joint does not) over most of what is in view.
  const double hw = 0.5 * std::max(2.0, ref->width), side = hw + std::max(3.0, hw);
  const double c0 = 0.5 * ref->contrast;
  const int d_lo = static_cast<int>(0.6 * nominal), d_hi = static_cast<int>(1.4 * nominal);
  const int nd = d_hi - d_lo + 1;
  // Per bay's stretch (the left neighbour's, the bay's own, the right neighbour's; a parked car
  // hides its bay's stretch): samples in view and paint, per depth.
  std::array<std::vector<int>, 3> seen, paint;
  for (int k = 0; k < 3; ++k) {
    seen[k].assign(nd, 0);
    paint[k].assign(nd, 0);
    for (int q = 0; q < nd; ++q) {
      const double d = d_lo + q;
      const PaintCount pc =
          count_paint(gray, roi, a + eu * ((k - 1) * D + d * slant) + n * d, eu, D, hw, side, c0);
      seen[k][q] = pc.seen;
      paint[k][q] = pc.paint;
    }
  }
  auto share = [&](int k, int q) {
    return seen[k][q] >= 0.15 * D ? paint[k][q] / static_cast<double>(seen[k][q]) : 0.0;
  };
  // The first line going in from the entrance: what lies past the back (a curb's bright edge,
  // a wall's foot, the facing row's lines) may read as paint too. Its depth is where the
  // stretch reading most paint peaks. A peak too narrow for paint (an edge: a curb's bright
  // rim, a parked neighbour's bumper) is passed over for the next one.
  std::optional<double> best_base;
  for (int from = 0; from < nd && !best_base;) {
    int bk = 0, bq = -1, q = from;
    for (; q < nd; ++q) {
      for (int k = 0; k < 3; ++k) {
        if (share(k, q) >= 0.6 && (bq < 0 || share(k, q) > share(bk, bq))) bk = k, bq = q;
      }
      if (bq >= 0 && q > bq && std::max({share(0, q), share(1, q), share(2, q)}) < 0.6) break;
    }
    if (bq < 0) break;
    const double top = share(bk, bq);
    // The run of depths within 80 % of the best: the line's width. Its middle is the line's,
    // unless one side of the run is cut by the region out of view (the car's mask right in
    // front of the line): then half a line width in from the other side.
    int lo = bq, hi = bq;
    while (lo > 0 && share(bk, lo - 1) >= 0.8 * top) --lo;
    while (hi + 1 < nd && share(bk, hi + 1) >= 0.8 * top) ++hi;
    auto cut = [&](int c) { return c < 0 || c >= nd || seen[bk][c] < 0.7 * seen[bk][bq]; };
    const double half = 0.5 * std::max(0.0, ref->width - 1.0);
    if (!cut(lo - 1) && !cut(hi + 1)) {
      // Narrower than half a line, in full view: an edge, not paint.
      if (hi - lo + 1 >= 0.5 * ref->width) best_base = d_lo + 0.5 * (lo + hi);
    } else if (!cut(hi + 1)) {
      best_base = d_lo + hi - half;
    } else if (!cut(lo - 1)) {
      best_base = d_lo + lo + half;
    }
    from = std::max(q, hi + 1);
  }
  if (best_base) return *best_base / ppm;

  // Separating lines of the row (this bay's two, and the neighbours' outer ones) seen to end,
  // with what lies past the end: the floor going on, as bright as beside the line, or not (a
  // wall, or a car in the facing bay hiding the rest of a line that runs on).
  struct End {
    double d;
    bool open;
  };
  std::vector<End> ends;
  const double c_ref = std::max(10.0, ref->contrast);
  for (const auto& sg : det.lines) {
    if (!row_place(sg) || !painted_alike(sg, *ref)) continue;
    const bool p1_far = n.dot(sg.p1 - a) > n.dot(sg.p0 - a);
    const Vector2d end = p1_far ? sg.p1 : sg.p0;
    const Vector2d out = p1_far ? sg.dir : Vector2d(-sg.dir);
    const double d = n.dot(end - a);
    if (d < 0.6 * nominal || d > 1.4 * nominal) continue;
    if (!inside(roi, end + out * tol, 3)) continue;
    const Vector2d off = sg.normal() * (std::max(2.0, sg.width) + 3.0);
    double past = 0, beside = 0;
    int m = 0;
    for (double t = 0.3; t <= 1.0; t += 0.1, ++m) {
      past += sample(gray, end + out * (t * tol));
      beside += 0.5 * (sample(gray, end - out * (t * tol) + off) +
                       sample(gray, end - out * (t * tol) - off));
    }
    ends.push_back({d, std::abs(past - beside) / m <= 0.35 * c_ref});
  }
  std::sort(ends.begin(), ends.end(), [](const End& x, const End& y) { return x.d < y.d; });
  // The bay's own floor just before depth d (the median across the bay; it is empty).
  auto floor_before = [&](double d) -> std::optional<double> {
    std::vector<double> own;
    for (double u = 0.15 * D; u <= 0.85 * D; u += 2.0) {
      const Vector2d q = a + eu * (u + d * slant) + n * (d - 0.6 * tol);
      if (inside(roi, q, 0)) own.push_back(sample(gray, q));
    }
    if (own.size() < 3) return std::nullopt;
    std::nth_element(own.begin(), own.begin() + own.size() / 2, own.end());
    return own[own.size() / 2];
  };
  // A wall across the row: past that depth the image differs from the floor before it nearly
  // everywhere along the row where floor shows before it (parked cars leave floor between
  // them; cars parked against the wall in the neighbouring bays hide its foot, and where they
  // stand is no evidence either way). The floor is the bay's own, just before that depth (the
  // bay to park in is empty). A car in the facing bay is no wall: the floor goes on past the
  // depth beside it.
  auto wall_at = [&](double d, double min_floor = 0.5) {
    const auto floor_lvl = floor_before(d);
    if (!floor_lvl) return false;
    int on_floor = 0, other = 0;
    for (double u = -D; u <= 2.0 * D; u += 2.0) {
      const Vector2d c = a + eu * (u + d * slant) + n * d;
      const Vector2d p = c + n * (0.6 * tol), q = c - n * (0.6 * tol);
      if (!inside(roi, p, 0) || !inside(roi, q, 0)) continue;
      const double vq = sample(gray, q);
      if (std::abs(vq - *floor_lvl) > 0.25 * c_ref) continue;
      ++on_floor;
      if (std::abs(sample(gray, p) - vq) > 0.25 * c_ref) ++other;
    }
    return on_floor >= min_floor * D && other >= 0.8 * on_floor;
  };
  // The largest group within 0.15 m (full-size lot), two lines at least, all open or at a wall;
  // of groups as large, the farthest. Its farthest end is the depth: worn paint ends short of
  // where it was painted to, never past it.
  size_t best_n = 0;
  double best_d = 0;
  for (size_t i = 0; i < ends.size(); ++i) {
    size_t j = i;
    double sum = 0;
    bool open = true;
    while (j < ends.size() && ends[j].d - ends[i].d <= 0.15 * lot_ppm) {
      open = open && ends[j].open;
      sum += ends[j++].d;
    }
    const double mean = sum / static_cast<double>(j - i);
    if (j - i >= best_n && j - i >= 2 && (open || wall_at(mean))) {
      best_n = j - i;
      best_d = ends[j - 1].d;
    }
  }
  if (best_n >= 2) return best_d / ppm;
  // No paint says where the bay ends, but a wall across the row does: the outer rows end at the
  // lot's wall, often with no base line, and worn or dashed lines may not reach its foot. The
  // test holds from 0.6 tol before the foot to as far past it (the car's mask may cut the run's
  // start, not its end). The run must be as wide as that, and where the floor shows before it,
  // as bright as at its start: when the wall's foot is under the car's mask, the wall's own face
  // passes the test. A stained or tiled floor matches its median in fewer places: half as many
  // will do here, where the run must be wide.
  for (int q = d_lo; q <= d_hi; ++q) {
    if (!wall_at(q, 0.25)) continue;
    int e = q;
    while (e < d_hi && wall_at(e + 1, 0.25)) ++e;
    const auto at = floor_before(q), before = floor_before(q - 0.6 * tol);
    if (e - q + 1 >= 0.6 * tol && at && (!before || std::abs(*at - *before) <= 0.25 * c_ref)) {
      return (e + 0.5 - 0.6 * tol) / ppm;
    }
    q = e;
  }
  return std::nullopt;
}

std::optional<double> SlotDetector::measure_back(const cv::Mat& image, const AvmFrame& frame,
                                                 const SlotDetection& det,
                                                 const std::array<Vector2d, 4>& corners_m,
                                                 SlotType type) const {
  const auto px = bay_in_pixels(frame, corners_m);
  if (!px) return std::nullopt;
  return measure_back(image, frame, det, (*px)[0], (*px)[1], (*px)[2], type);
}

std::optional<Vector2d> SlotDetector::measure_axis(const AvmFrame& frame, const SlotDetection& det,
                                                   const std::array<Vector2d, 4>& corners_m,
                                                   SlotType type) const {
  const auto px = bay_in_pixels(frame, corners_m);
  if (!px) return std::nullopt;
  // Not a structured binding: the lambdas below capture them (clang 14 cannot).
  const Vector2d a = (*px)[0], b = (*px)[1], axis = (*px)[2];
  const auto bay = known_bay(a, b, axis);
  if (!bay) return std::nullopt;
  const double ppm = frame.px_per_m;
  const double nominal =
      (type == SlotType::kParallel ? opt_.parallel_depth_m : opt_.perpendicular_depth_m) * ppm;
  const double tol = opt_.junction_tolerance_m * ppm;
  // Signed angle from the axis to each line of the row (crossing the entrance line near a
  // whole number of bay widths from a: this bay's 0 and 1, the neighbours' -1 and 2).
  // The pieces of each line: the car's mask cuts the bay's own lines where they pass close
  // beside it (a ride-on car fills most of its bay's width), and pieces of one line, fitted as
  // one, give its direction over their whole span.
  std::map<int, std::vector<const LineSegment*>> pieces;
  for (const auto& sg : det.lines) {
    if (sg.length < 0.1 * nominal) continue;
    const Vector2d d = sg.dir.dot(axis) >= 0 ? sg.dir : Vector2d(-sg.dir);
    const auto place = bay->row_place(sg.p0, d, tol);
    if (d.dot(axis) < std::cos(6.0 * M_PI / 180.0) || !place) continue;
    pieces[static_cast<int>(*place)].push_back(&sg);
  }
  std::vector<std::pair<double, double>> angles;  // angle (rad), length
  bool own_long = false;  // one of the bay's own lines, nearly as long as the bay is deep
  auto add = [&](int place, Vector2d d, double len) {
    if (len < 0.4 * nominal) return;
    if (d.dot(axis) < 0) d = -d;
    angles.emplace_back(std::atan2(axis.x() * d.y() - axis.y() * d.x(), axis.dot(d)), len);
    own_long = own_long || ((place == 0 || place == 1) && len >= 0.8 * nominal);
  };
  for (const auto& [place, segs] : pieces) {
    std::vector<Vector2d> pts;  // a lone piece needs no fit
    for (const LineSegment* sg : segs) {
      for (double t = 0; segs.size() > 1 && t <= sg->length; t += 2.0) {
        pts.push_back(sg->p0 + sg->dir * t);
      }
    }
    const auto fit = segs.size() > 1 ? geometry::fit_line(pts) : std::nullopt;
    double worst = 0, lo = 1e300, hi = -1e300;
    if (fit) {
      for (const Vector2d& q : pts) {
        worst = std::max(worst, fit->distance(q));
        lo = std::min(lo, fit->direction.dot(q - fit->point));
        hi = std::max(hi, fit->direction.dot(q - fit->point));
      }
    }
    if (fit && worst <= 2.0) {
      add(place, fit->direction, hi - lo);
    } else {
      for (const LineSegment* sg : segs) add(place, sg->dir, sg->length);  // not one line
    }
  }
  // A single line will do when it is the bay's own and long: beside the car, its direction is
  // good to a pixel over its length (the other may hide behind a car or pillar next to it).
  if (angles.size() < 2 && !own_long) return std::nullopt;
  double sw = 0, sa = 0;
  for (const auto& [t, w] : angles) {
    sw += w;
    sa += w * t;
  }
  const double mean = sa / sw;
  double var = 0;
  for (const auto& [t, w] : angles) var += w * (t - mean) * (t - mean);
  if (std::sqrt(var / sw) > 0.75 * M_PI / 180.0) return std::nullopt;
  const Vector2d dir_px(std::cos(mean) * axis.x() - std::sin(mean) * axis.y(),
                        std::sin(mean) * axis.x() + std::cos(mean) * axis.y());
  const Vector2d dir_m = frame.to_vehicle(a + dir_px * ppm) - frame.to_vehicle(a);
  return dir_m.normalized();
}

cv::Mat draw_slots(const cv::Mat& image, const SlotDetection& det) {
  cv::Mat out;
  if (image.channels() == 1) {
    cv::cvtColor(image, out, cv::COLOR_GRAY2BGR);
  } else {
    out = image.clone();
  }
  auto P = [](const Vector2d& v) { return cv::Point2d(v.x(), v.y()); };
  for (const auto& s : det.lines) cv::line(out, P(s.p0), P(s.p1), {255, 128, 0}, 1, cv::LINE_AA);
  for (const auto& s : det.slots) {
    // Carried by the tracker (not detected in this frame): a lighter shade.
    const cv::Scalar col = s.occupied
                               ? (s.tracked ? cv::Scalar(160, 160, 255) : cv::Scalar(0, 0, 255))
                               : (s.tracked ? cv::Scalar(160, 255, 160) : cv::Scalar(0, 220, 0));
    for (int i = 0; i < 4; ++i) {
      cv::line(out, P(s.corners[i]), P(s.corners[(i + 1) % 4]), col, i == 0 ? 3 : 1, cv::LINE_AA);
    }
    cv::putText(out, cv::format("%.2f", s.score), P(0.5 * (s.corners[0] + s.corners[2])),
                cv::FONT_HERSHEY_SIMPLEX, 0.4, col, 1);
  }
  // Junction candidates (small, red: with an entrance line; orange: split line end only).
  for (const auto& m : det.candidates) {
    cv::circle(out, P(m.px), 2,
               m.has_entrance_line ? cv::Scalar(0, 0, 255) : cv::Scalar(0, 140, 255), cv::FILLED,
               cv::LINE_AA);
  }
  for (const auto& m : det.marking_points) {
    cv::circle(out, P(m.px), 5, {0, 255, 255}, 2, cv::LINE_AA);
  }
  return out;
}

}  // namespace valet::perception
