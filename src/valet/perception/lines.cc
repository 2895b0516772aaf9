#include "valet/perception/lines.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "valet/geometry/fit.h"

namespace valet::perception {
namespace {

// A chain of line points, one per scan line, in scan order.
using Chain = std::vector<int>;

// Coordinates along the scan direction (b) and across scan lines (a) for one filter's points.
double coord_a(const LinePoint& p) { return p.axis == ScanAxis::kRows ? p.y : p.x; }
double coord_b(const LinePoint& p) { return p.axis == ScanAxis::kRows ? p.x : p.y; }

std::vector<Chain> chain_points(const std::vector<LinePoint>& pts, ScanAxis axis,
                                const LineFitOptions& opt) {
  std::vector<int> idx;
  for (int i = 0; i < static_cast<int>(pts.size()); ++i) {
    if (pts[i].axis == axis) idx.push_back(i);
  }
  std::sort(idx.begin(), idx.end(), [&](int i, int j) {
    const double ai = coord_a(pts[i]), aj = coord_a(pts[j]);
    return ai != aj ? ai < aj : coord_b(pts[i]) < coord_b(pts[j]);
  });
  std::vector<Chain> done, active;
  size_t k = 0;
  std::vector<char> taken;
  while (k < idx.size()) {
    const double a = coord_a(pts[idx[k]]);
    size_t end = k;
    while (end < idx.size() && coord_a(pts[idx[end]]) == a) ++end;
    // Retire chains that have not grown for too long.
    for (size_t c = 0; c < active.size();) {
      if (a - coord_a(pts[active[c].back()]) > opt.max_gap + 1) {
        done.push_back(std::move(active[c]));
        active.erase(active.begin() + c);
      } else {
        ++c;
      }
    }
    taken.assign(active.size(), 0);
    for (size_t q = k; q < end; ++q) {
      const LinePoint& p = pts[idx[q]];
      int best = -1;
      double best_d = 1e9;
      for (size_t c = 0; c < active.size(); ++c) {
        if (taken[c]) continue;
        const Chain& ch = active[c];
        const LinePoint& last = pts[ch.back()];
        const double da = a - coord_a(last);
        if (da < 1) continue;
        // Predict with the chain's recent slope so slanted lines link as well as straight ones.
        double slope = 0;
        if (ch.size() >= 4) {
          const LinePoint& old = pts[ch[ch.size() - 4]];
          const double dd = coord_a(last) - coord_a(old);
          if (dd > 0) slope = (coord_b(last) - coord_b(old)) / dd;
        }
        const double pred = coord_b(last) + slope * da;
        const double d = std::abs(coord_b(p) - pred);
        const double tol =
            ch.size() >= 4 ? opt.link_tolerance * std::sqrt(da) : opt.link_tolerance + 1.0 * da;
        const double wr = p.width / std::max(0.5f, last.width);
        if (d <= tol && wr < 2.0 && wr > 0.5 && d < best_d) {
          best_d = d;
          best = static_cast<int>(c);
        }
      }
      if (best >= 0) {
        active[best].push_back(idx[q]);
        taken[best] = 1;
      } else {
        active.push_back({idx[q]});
        taken.push_back(1);
      }
    }
    k = end;
  }
  for (auto& c : active) done.push_back(std::move(c));
  return done;
}

std::vector<Eigen::Vector2d> positions(const std::vector<LinePoint>& pts, const Chain& ids) {
  std::vector<Eigen::Vector2d> v;
  v.reserve(ids.size());
  for (int i : ids) v.emplace_back(pts[i].x, pts[i].y);
  return v;
}

struct Piece {
  std::vector<int> ids;
  LineSegment seg;
  double covered = 0;  // summed length of the original pieces (gaps excluded), px
};

bool make_segment(const std::vector<LinePoint>& pts, const std::vector<int>& ids,
                  LineSegment* seg) {
  const auto pos = positions(pts, ids);
  const auto fit = geometry::fit_line(pos);
  if (!fit) return false;
  Eigen::Vector2d d = fit->direction.normalized();
  double lo = 1e18, hi = -1e18;
  for (const auto& p : pos) {
    const double t = d.dot(p - fit->point);
    lo = std::min(lo, t);
    hi = std::max(hi, t);
  }
  seg->p0 = fit->point + lo * d;
  seg->p1 = fit->point + hi * d;
  seg->dir = d;
  seg->length = hi - lo;
  seg->rms = fit->rms;
  seg->support = static_cast<int>(ids.size());
  // The filter measures width along its scan axis; across the line it is shorter by the cosine
  // between the scan axis and the line normal.
  std::vector<double> widths, contrasts;
  for (int i : ids) {
    const Eigen::Vector2d axis =
        pts[i].axis == ScanAxis::kRows ? Eigen::Vector2d(1, 0) : Eigen::Vector2d(0, 1);
    widths.push_back(pts[i].width * std::abs(axis.dot(seg->normal())));
    contrasts.push_back(pts[i].contrast);
  }
  auto median = [](std::vector<double>& v) {
    auto m = v.begin() + v.size() / 2;
    std::nth_element(v.begin(), m, v.end());
    return *m;
  };
  seg->width = median(widths);
  seg->contrast = median(contrasts);
  return true;
}

// Recursive split at the worst point until every piece is straight within max_deviation.
void split_chain(const std::vector<LinePoint>& pts, const std::vector<int>& ids,
                 const LineFitOptions& opt, std::vector<Piece>& out, int depth = 0) {
  if (static_cast<int>(ids.size()) < opt.min_points) return;
  LineSegment seg;
  if (!make_segment(pts, ids, &seg)) return;
  double worst = 0;
  size_t wi = 0;
  for (size_t i = 0; i < ids.size(); ++i) {
    const double d = std::abs(seg.offset({pts[ids[i]].x, pts[ids[i]].y}));
    if (d > worst) {
      worst = d;
      wi = i;
    }
  }
  if (worst <= opt.max_deviation || depth > 12) {
    out.push_back({ids, seg});
    return;
  }
  wi = std::clamp<size_t>(wi, 1, ids.size() - 1);
  split_chain(pts, std::vector<int>(ids.begin(), ids.begin() + wi), opt, out, depth + 1);
  split_chain(pts, std::vector<int>(ids.begin() + wi, ids.end()), opt, out, depth + 1);
}

bool collinear(const LineSegment& a, const LineSegment& b, const LineFitOptions& opt) {
  const double cos_tol = std::cos(opt.merge_angle_deg * M_PI / 180.0);
  if (std::abs(a.dir.dot(b.dir)) < cos_tol) return false;
  const double off = std::max(std::abs(a.offset(b.p0)), std::abs(a.offset(b.p1)));
  const double off2 = std::max(std::abs(b.offset(a.p0)), std::abs(b.offset(a.p1)));
  const double tol = std::max(opt.merge_offset, 0.5 * std::max(a.width, b.width));
  if (std::min(off, off2) > tol) return false;
  // Gap along a's direction between the two intervals (negative when they overlap).
  double b0 = a.along(b.p0), b1 = a.along(b.p1);
  if (b0 > b1) std::swap(b0, b1);
  const double gap = std::max(b0 - a.length, -b1);
  // A gap longer than both pieces is not a broken line but a row of unrelated short marks
  // (glare spots of a row of ceiling lamps line up like a dashed line).
  return gap <= opt.merge_gap && gap <= std::max(a.length, b.length);
}

}  // namespace

std::vector<LineSegment> fit_line_segments(const std::vector<LinePoint>& points,
                                           const LineFitOptions& opt) {
  std::vector<Piece> pieces;
  for (ScanAxis axis : {ScanAxis::kRows, ScanAxis::kCols}) {
    for (const Chain& c : chain_points(points, axis, opt)) split_chain(points, c, opt, pieces);
  }
  for (Piece& p : pieces) p.covered = p.seg.length;
  // Greedy merging, longest first, refitting after each merge.
  std::sort(pieces.begin(), pieces.end(),
            [](const Piece& a, const Piece& b) { return a.seg.length > b.seg.length; });
  // Each pass absorbs into every piece all later pieces collinear with it; passes repeat until
  // nothing changes (usually two).
  bool merged = true;
  while (merged) {
    merged = false;
    std::vector<char> gone(pieces.size(), 0);
    for (size_t i = 0; i < pieces.size(); ++i) {
      if (gone[i]) continue;
      for (size_t j = i + 1; j < pieces.size(); ++j) {
        if (gone[j] || !collinear(pieces[i].seg, pieces[j].seg, opt)) continue;
        std::vector<int> ids = pieces[i].ids;
        ids.insert(ids.end(), pieces[j].ids.begin(), pieces[j].ids.end());
        LineSegment seg;
        if (!make_segment(points, ids, &seg)) continue;
        if (seg.rms > opt.max_deviation) continue;  // would bend a real line
        // Mostly gaps: a row of unrelated short marks, not one broken line.
        const double covered = pieces[i].covered + pieces[j].covered;
        if (covered < opt.min_coverage * seg.length) continue;
        pieces[i] = {std::move(ids), seg, covered};
        gone[j] = 1;
        merged = true;
      }
    }
    std::vector<Piece> rest;
    for (size_t i = 0; i < pieces.size(); ++i) {
      if (!gone[i]) rest.push_back(std::move(pieces[i]));
    }
    pieces = std::move(rest);
  }
  std::vector<LineSegment> out;
  for (const Piece& p : pieces) {
    if (p.seg.length >= opt.min_length) out.push_back(p.seg);
  }
  std::sort(out.begin(), out.end(),
            [](const LineSegment& a, const LineSegment& b) { return a.length > b.length; });
  return out;
}

namespace {

// Bilinear grey level; -1 outside the image or the ROI.
float bilinear(const cv::Mat& g, const cv::Mat& roi, double x, double y) {
  const int x0 = static_cast<int>(std::floor(x)), y0 = static_cast<int>(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= g.cols || y0 + 1 >= g.rows) return -1.f;
  if (!roi.empty() && !roi.at<unsigned char>(y0, x0)) return -1.f;
  const float fx = static_cast<float>(x - x0), fy = static_cast<float>(y - y0);
  const unsigned char* r0 = g.ptr<unsigned char>(y0);
  const unsigned char* r1 = g.ptr<unsigned char>(y0 + 1);
  return (1 - fy) * ((1 - fx) * r0[x0] + fx * r0[x0 + 1]) +
         fy * ((1 - fx) * r1[x0] + fx * r1[x0 + 1]);
}

// Paint contrast at c on a line of normal n and half width hw: the centre over the brighter
// side; -1e9 where it cannot be read. With `widest` the best of three across the width (the
// fit may be a pixel off centre); without, the centre itself (to tell which of two directions
// runs down the middle of the paint).
float contrast_across(const cv::Mat& gray, const cv::Mat& roi, const Eigen::Vector2d& c,
                      const Eigen::Vector2d& n, double hw, bool widest = true) {
  const double side = hw + std::max(2.0, hw);  // the floor beside the line
  float v = bilinear(gray, roi, c.x(), c.y());
  if (widest) {
    for (double o : {-0.5 * hw, 0.5 * hw}) {
      v = std::max(v, bilinear(gray, roi, c.x() + o * n.x(), c.y() + o * n.y()));
    }
  }
  const float l = bilinear(gray, roi, c.x() + side * n.x(), c.y() + side * n.y());
  const float r = bilinear(gray, roi, c.x() - side * n.x(), c.y() - side * n.y());
  if (v < 0 || l < 0 || r < 0) return -1e9f;
  return v - std::max(l, r);
}

// Mean paint contrast at the centre of p0 -> p1 (samples that cannot be read left out).
double mean_contrast(const cv::Mat& gray, const cv::Mat& roi, const Eigen::Vector2d& p0,
                     const Eigen::Vector2d& p1, double hw) {
  const Eigen::Vector2d d = (p1 - p0).normalized(), n(-d.y(), d.x());
  const double len = (p1 - p0).norm();
  double sum = 0;
  int k = 0;
  for (double t = 0; t <= len; t += 1.0) {
    const float v = contrast_across(gray, roi, p0 + d * t, n, hw, false);
    if (v < -1e8f) continue;
    sum += v;
    ++k;
  }
  return k > 0 ? sum / k : -1e9;
}

// Second fits of one line: each segment that overlaps a longer one within max_deg, both its
// ends within half a line width of it, is absorbed into it (the longer one's extent grows to
// cover both).
void merge_second_fits(std::vector<LineSegment>& segs, double max_deg) {
  const double cos_max = std::cos(max_deg * M_PI / 180.0);
  std::vector<char> gone(segs.size(), 0);
  for (size_t i = 0; i < segs.size(); ++i) {
    const LineSegment& s = segs[i];
    for (size_t j = 0; j < segs.size() && !gone[i]; ++j) {
      LineSegment& l = segs[j];
      if (j == i || gone[j] || l.length <= s.length || std::abs(l.dir.dot(s.dir)) < cos_max) {
        continue;
      }
      const double tol = std::max(2.0, 0.5 * std::max(l.width, s.width));
      if (std::abs(l.offset(s.p0)) > tol || std::abs(l.offset(s.p1)) > tol) continue;
      double a = l.along(s.p0), b = l.along(s.p1);
      if (a > b) std::swap(a, b);
      if (b < 0 || a > l.length) continue;  // no overlap
      const double lo = std::min(0.0, a), hi = std::max(l.length, b);
      const Eigen::Vector2d p0 = l.p0;
      l.p0 = p0 + lo * l.dir;
      l.p1 = p0 + hi * l.dir;
      l.length = hi - lo;
      l.support += s.support;
      gone[i] = 1;
    }
  }
  std::vector<LineSegment> rest;
  for (size_t i = 0; i < segs.size(); ++i) {
    if (!gone[i]) rest.push_back(segs[i]);
  }
  segs = std::move(rest);
}

}  // namespace

int align_to_line_families(std::vector<LineSegment>& segs, const cv::Mat& gray, const cv::Mat& roi,
                           double long_px, double max_deg) {
  const double cos_max = std::cos(max_deg * M_PI / 180.0);
  std::vector<Eigen::Vector2d> family;
  for (const LineSegment& s : segs) {
    if (s.length >= long_px) family.push_back(s.dir);
  }
  int turned = 0;
  for (size_t i = 0; i < segs.size(); ++i) {
    LineSegment& s = segs[i];
    if (s.length >= long_px) continue;
    const Eigen::Vector2d* best = nullptr;
    double best_c = cos_max;
    for (const auto& d : family) {
      const double c = std::abs(d.dot(s.dir));
      if (c >= best_c) {
        best_c = c;
        best = &d;
      }
    }
    if (!best || best_c > 1.0 - 1e-12) continue;
    const Eigen::Vector2d d = best->dot(s.dir) >= 0 ? *best : Eigen::Vector2d(-*best);
    const Eigen::Vector2d m = s.mid();
    const Eigen::Vector2d q0 = m - 0.5 * s.length * d, q1 = m + 0.5 * s.length * d;
    // Turned only where the paint agrees: an arrow's edge or a mark at its own angle keeps it.
    const double hw = 0.5 * std::max(2.0, s.width);
    if (!gray.empty() &&
        mean_contrast(gray, roi, q0, q1, hw) < mean_contrast(gray, roi, s.p0, s.p1, hw)) {
      continue;
    }
    s.p0 = q0;
    s.p1 = q1;
    s.dir = d;
    ++turned;
  }
  merge_second_fits(segs, max_deg);
  return turned;
}

void refine_segment_ends(std::vector<LineSegment>& segs, const cv::Mat& gray, const cv::Mat& roi,
                         double max_trim, double max_extend, double max_bridge, double max_gap_px) {
  CV_Assert(gray.type() == CV_8UC1);
  for (LineSegment& s : segs) {
    const Eigen::Vector2d n = s.normal();
    const double hw = 0.5 * std::max(2.0, s.width);
    auto contrast_at = [&](const Eigen::Vector2d& c) {
      return contrast_across(gray, roi, c, n, hw);
    };
    // The line's own paint contrast, the median over its middle; an end is where the contrast
    // falls below half of it (floor texture continuing the line is far fainter than paint).
    std::vector<float> mid;
    for (double t = 0.3 * s.length; t <= 0.7 * s.length; t += 2.0) {
      const float c = contrast_at(s.p0 + s.dir * t);
      if (c > -1e8f) mid.push_back(c);
    }
    float need = static_cast<float>(std::max(4.0, 0.4 * s.contrast));
    if (mid.size() >= 5) {
      std::nth_element(mid.begin(), mid.begin() + mid.size() / 2, mid.end());
      need = std::max(need, 0.5f * mid[mid.size() / 2]);
    }
    auto paint = [&](const Eigen::Vector2d& c) {
      const float v = contrast_at(c);
      if (v < -1e8f) return -1;  // cannot tell
      return v >= need ? 1 : 0;
    };
    // A worn line (floor showing along a tenth of its length or more) may go on past gaps
    // farther than a solid one, whose end is more likely where it stops.
    double bridge = max_bridge;
    if (max_bridge > 0) {
      int n_in = 0, n_paint = 0;
      for (double t = 0; t <= s.length; t += 2.0) {
        const int v = paint(s.p0 + s.dir * t);
        if (v < 0) continue;
        ++n_in;
        n_paint += v;
      }
      if (n_in >= 5 && n_paint < 0.9 * n_in) bridge *= 2.0;
    }
    const double trim = std::min(max_trim, 0.4 * s.length), step = 0.5;
    for (int e = 0; e < 2; ++e) {
      const Eigen::Vector2d end = e == 0 ? s.p0 : s.p1;
      const Eigen::Vector2d out = e == 0 ? Eigen::Vector2d(-s.dir) : s.dir;
      double t = 0;
      const int at_end = paint(end);
      if (at_end == 0) {
        // Inward to the first of four consecutive paint samples (2 px).
        int run = 0;
        double t_in = 0;
        for (t_in = step; t_in <= trim; t_in += step) {
          run = paint(end - out * t_in) == 1 ? run + 1 : 0;
          if (run >= 4) break;
        }
        if (run >= 4) t = -(t_in - (run - 1) * step);
      } else if (at_end == 1) {
        // Outward while paint (one non-paint sample ends it).
        while (t + step <= max_extend && paint(end + out * (t + step)) == 1) t += step;
      }
      // Worn paint: pieces with floor between. Past gaps of at most max_gap_px, paint that goes
      // on along the line (runs of 2 px, not specks) moves the end out, up to max_bridge, as
      // long as at least a third of the way is paint.
      if (max_bridge > 0 && at_end != -1) {
        // The share of paint is counted up to the new end (not over the floor beyond it).
        double last = t;
        int run = 0, gap = 0, n_paint = 0, n_all = 0, paint_last = 0, all_last = 0;
        for (double u = t + step; u <= t + bridge; u += step) {
          const int v = paint(end + out * u);
          if (v < 0) break;
          ++n_all;
          if (v == 1) {
            ++n_paint;
            ++run;
            gap = 0;
            if (run >= 4) {
              last = u;
              paint_last = n_paint;
              all_last = n_all;
            }
          } else {
            run = 0;
            if (++gap * step > max_gap_px) break;
          }
        }
        if (last > t && paint_last >= 0.35 * all_last) t = last;
      }
      if (t == 0) continue;
      if (e == 0) {
        s.p0 = end + out * t;
      } else {
        s.p1 = end + out * t;
      }
    }
    s.length = (s.p1 - s.p0).norm();
    // The paint near each end, where a bay's entrance is judged.
    const double reach = std::min(0.4 * s.length, max_trim);
    for (int e = 0; e < 2; ++e) {
      const Eigen::Vector2d end = e == 0 ? s.p0 : s.p1;
      const Eigen::Vector2d in = e == 0 ? s.dir : Eigen::Vector2d(-s.dir);
      std::vector<float> c;
      for (double t = 1.0; t <= reach; t += 2.0) {
        const float v = contrast_at(end + in * t);
        if (v > -1e8f) c.push_back(v);
      }
      if (c.size() >= 3) {
        std::nth_element(c.begin(), c.begin() + c.size() / 2, c.end());
        s.end_contrast[e] = std::max(0.f, c[c.size() / 2]);
      }
    }
  }
}

}  // namespace valet::perception
