#include "valet/perception/slot_tracker.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "valet/geometry/fit.h"

namespace valet::perception {
namespace {

using Eigen::Vector2d;
using geometry::SE2;

// The larger of the two entrance-point distances between a and b, with b's points in either
// order; `swapped` tells which.
double entrance_distance(const std::array<Vector2d, 2>& a, const std::array<Vector2d, 2>& b,
                         bool* swapped) {
  const double same = std::max((a[0] - b[0]).norm(), (a[1] - b[1]).norm());
  const double cross = std::max((a[0] - b[1]).norm(), (a[1] - b[0]).norm());
  *swapped = cross < same;
  return std::min(same, cross);
}

// Seen by a camera: not the black the AVM leaves where none looks (3x3 around p).
bool seen(const cv::Mat& image, const Vector2d& p) {
  if (image.empty()) return true;
  const int x = static_cast<int>(std::lround(p.x())), y = static_cast<int>(std::lround(p.y()));
  for (int dy = -1; dy <= 1; ++dy) {
    for (int dx = -1; dx <= 1; ++dx) {
      const int u = std::clamp(x + dx, 0, image.cols - 1),
                v = std::clamp(y + dy, 0, image.rows - 1);
      if (image.channels() == 3) {
        const cv::Vec3b c = image.at<cv::Vec3b>(v, u);
        if (c[0] == 0 && c[1] == 0 && c[2] == 0) return false;
      } else if (image.at<unsigned char>(v, u) == 0) {
        return false;
      }
    }
  }
  return true;
}

// The geometric median of the readings' corner c (Weiszfeld, from the mean): a reading of a
// worn end far off the others moves it little.
Vector2d median_point(const std::vector<std::array<Vector2d, 4>>& readings, int c, Vector2d m) {
  for (int it = 0; it < 20; ++it) {
    Vector2d num = Vector2d::Zero();
    double den = 0;
    for (const auto& r : readings) {
      const double w = 1.0 / std::max((r[c] - m).norm(), 1e-4);
      num += w * r[c];
      den += w;
    }
    m = num / den;
  }
  return m;
}

double median_of(std::vector<double> v) {
  auto m = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), m, v.end());
  return *m;
}

// The track's back at the median of the depths seen, along its separating lines from its
// entrance.
void place_back(SlotTrack& t) {
  const Vector2d e = t.corners[1] - t.corners[0];
  const Vector2d split = (t.corners[3] - t.corners[0]) + (t.corners[2] - t.corners[1]);
  if (e.norm() < 1e-9 || split.norm() < 1e-9) return;
  const Vector2d eu = e.normalized(), s = split.normalized();
  const double across = std::abs(eu.x() * s.y() - eu.y() * s.x());
  if (across < 0.3) return;
  const double depth = median_of(t.depths) / across;
  t.corners[2] = t.corners[1] + s * depth;
  t.corners[3] = t.corners[0] + s * depth;
}

// Removes the slots marked in `drop`, and the marking points only they used.
void erase_slots(SlotDetection& det, const std::vector<char>& drop) {
  if (std::find(drop.begin(), drop.end(), 1) == drop.end()) return;
  std::vector<char> used(det.marking_points.size(), 0), dropped_use(det.marking_points.size(), 0);
  for (size_t i = 0; i < det.slots.size(); ++i) {
    for (int p : det.slots[i].points) {
      if (p >= 0) (drop[i] ? dropped_use : used)[p] = 1;
    }
  }
  std::vector<int> remap(det.marking_points.size(), -1);
  std::vector<MarkingPoint> pts;
  for (size_t q = 0; q < det.marking_points.size(); ++q) {
    if (dropped_use[q] && !used[q]) continue;
    remap[q] = static_cast<int>(pts.size());
    pts.push_back(det.marking_points[q]);
  }
  std::vector<Slot> slots;
  for (size_t i = 0; i < det.slots.size(); ++i) {
    if (drop[i]) continue;
    Slot s = det.slots[i];
    for (int& p : s.points) {
      if (p >= 0) p = remap[p];
    }
    slots.push_back(s);
  }
  det.marking_points = std::move(pts);
  det.slots = std::move(slots);
}

// The share of the smaller of two bays (corners in the same frame) that the other covers.
double overlap_share(const std::array<Vector2d, 4>& a, const std::array<Vector2d, 4>& b) {
  auto polygon = [](const std::array<Vector2d, 4>& q) {
    std::vector<cv::Point2f> p;
    for (const Vector2d& c : q) {
      p.emplace_back(static_cast<float>(c.x()), static_cast<float>(c.y()));
    }
    if (cv::contourArea(p, true) < 0) std::reverse(p.begin(), p.end());
    return p;
  };
  const std::vector<cv::Point2f> pa = polygon(a), pb = polygon(b);
  std::vector<cv::Point2f> both;
  const double area = std::min(cv::contourArea(pa), cv::contourArea(pb));
  if (area <= 0) return 0;
  return cv::intersectConvexConvex(pa, pb, both, true) / area;
}

}  // namespace

SlotDetection SlotTracker::update(const SlotDetection& det, const AvmFrame& frame,
                                  const cv::Mat& image, const std::optional<SE2>& odometry) {
  ++frames_;
  const double k = opt_.lot_scale;
  const int n = static_cast<int>(det.slots.size());
  // Tracks still carried (the others are dropped).
  std::erase_if(tracks_,
                [&](const SlotTrack& t) { return frames_ - t.last_seen > opt_.max_missed + 1; });

  // The motion: fitted to the entrance points of the bays found again, starting from the last
  // motion; else the odometry's, if it does not jump from the last motion.
  const SE2 predicted = pose_ * last_motion_;
  SE2 pose = predicted;
  const bool last_known = known_;
  // With nothing tracked any pose will do: it only fixes where the tracks are kept.
  known_ = tracks_.empty();
  bool measured = false;
  // A vehicle's turn rate changes little from one frame to the next: a motion fitted to a few
  // misplaced points (one bay, a worn end) turns by degrees more than the last measured motion
  // and the odometry say. It must agree with one of them, where there is one.
  const double max_turn = opt_.max_turn_deg * M_PI / 180.0;
  auto turn_agrees = [&](const SE2& motion) {
    if (max_turn <= 0 || (!last_known && !odometry)) return true;
    auto diff = [](double a, double b) { return std::abs(std::remainder(a - b, 2 * M_PI)); };
    return (last_known && diff(motion.theta(), last_motion_.theta()) <= max_turn) ||
           (odometry && diff(motion.theta(), odometry->theta()) <= max_turn);
  };
  // The odometry, where it does not jump from the last motion (on strided recordings it can
  // lock onto a wrong one).
  const bool odometry_steady =
      odometry &&
      (odometry->translation() - last_motion_.translation()).norm() <= opt_.max_jump_m * k;
  std::vector<int> match(n, -1);  // track index per detection
  std::vector<char> swap(n, 0);
  // One-to-one, closest first: detection d is the bay of track match[d] (entrance points in
  // the other order when swap[d]) if both points lie within `radius` with the pose P.
  auto associate = [&](const SE2& P, double radius) {
    struct Pair {
      double dist;
      int d, t;
      bool sw;
    };
    std::vector<Pair> pairs;
    for (int d = 0; d < n; ++d) {
      const Slot& s = det.slots[d];
      const std::array<Vector2d, 2> e{P * s.corners_m[0], P * s.corners_m[1]};
      for (size_t t = 0; t < tracks_.size(); ++t) {
        bool sw = false;
        const double dist =
            entrance_distance(e, {tracks_[t].corners[0], tracks_[t].corners[1]}, &sw);
        if (dist < radius) pairs.push_back({dist, d, static_cast<int>(t), sw});
      }
    }
    std::sort(pairs.begin(), pairs.end(),
              [](const Pair& a, const Pair& b) { return a.dist < b.dist; });
    std::fill(match.begin(), match.end(), -1);
    std::vector<char> used(tracks_.size(), 0);
    for (const Pair& q : pairs) {
      if (match[q.d] >= 0 || used[q.t]) continue;
      match[q.d] = q.t;
      swap[q.d] = q.sw;
      used[q.t] = 1;
    }
  };
  if (!known_) {
    associate(predicted, opt_.search_m * k);
    std::vector<Vector2d> cur, prev;
    for (int d = 0; d < n; ++d) {
      if (match[d] < 0) continue;
      const SlotTrack& t = tracks_[match[d]];
      for (int e = 0; e < 2; ++e) {
        cur.push_back(det.slots[d].corners_m[e]);
        prev.push_back(t.corners[swap[d] ? 1 - e : e]);
      }
    }
    // Twice: the fit, then again without the bays it leaves far off.
    for (int round = 0; round < 2 && cur.size() >= 2; ++round) {
      const SE2 T = geometry::fit_rigid_2d(cur, prev);
      double sum2 = 0;
      std::vector<Vector2d> c2, p2;
      for (size_t i = 0; i + 1 < cur.size(); i += 2) {
        const double r =
            std::max((T * cur[i] - prev[i]).norm(), (T * cur[i + 1] - prev[i + 1]).norm());
        sum2 += (T * cur[i] - prev[i]).squaredNorm() + (T * cur[i + 1] - prev[i + 1]).squaredNorm();
        if (r < opt_.match_m * k) {
          c2.insert(c2.end(), {cur[i], cur[i + 1]});
          p2.insert(p2.end(), {prev[i], prev[i + 1]});
        }
      }
      const double rms = std::sqrt(sum2 / static_cast<double>(cur.size()));
      if (round == 1 || c2.size() == cur.size()) {
        // Two points fix a motion exactly, so one bay with a misread end moves it by as much;
        // the ground odometry, where it agrees with the last motion, is the better measure then.
        const bool lone_off =
            opt_.max_single_gap_m > 0 && cur.size() == 2 && odometry_steady &&
            ((pose_.inverse() * T).translation() - odometry->translation()).norm() >
                opt_.max_single_gap_m * k;
        if (rms <= opt_.max_rms_m * k &&
            (T.translation() - predicted.translation()).norm() <= opt_.search_m * k &&
            turn_agrees(pose_.inverse() * T) && !lone_off) {
          pose = T;
          known_ = measured = true;
        }
        break;
      }
      cur.swap(c2);
      prev.swap(p2);
    }
  }
  // Not measured from the bays, the motion is the odometry's: known if it does not jump from
  // the last motion, and even if it does a better guess for where to search next frame (and to
  // gate the next odometry against) than a motion extrapolated again and again. With nothing
  // tracked it keeps that search from starting from a stale motion.
  if (!measured && odometry) {
    pose = pose_ * *odometry;
    known_ = known_ || odometry_steady;
  }
  last_motion_ = pose_.inverse() * pose;
  pose_ = pose;
  SlotDetection out = det;
  // An extrapolated pose would put new bays in the wrong place: the tracks wait for a measured
  // motion (and age meanwhile).
  if (!known_) return out;

  // Tracks updated with the detections found again; the others start tracks. A bay is where
  // its detections put it (on the ground, in the first frame's vehicle frame): their mean, and
  // from three on their geometric median, and a bay found again is reported there: single
  // readings of a worn line end scatter by a few centimetres more than their mean does, and now
  // and then one is off by decimetres, which would move a mean.
  associate(pose_, opt_.match_m * k);
  const SE2 inv = pose_.inverse();
  std::vector<char> hit(tracks_.size(), 0);
  std::vector<Vector2d> point_sum(out.marking_points.size(), Vector2d::Zero());
  std::vector<int> point_count(out.marking_points.size(), 0);
  std::vector<int> det_track(n);
  for (int d = 0; d < n; ++d) {
    SlotTrack* t;
    if (match[d] >= 0) {
      t = &tracks_[match[d]];
      hit[match[d]] = 1;
    } else {
      tracks_.push_back({});
      t = &tracks_.back();
      t->id = next_id_++;
      t->first_seen = frames_;
    }
    det_track[d] = static_cast<int>(t - tracks_.data());
    // A bay read with its entrance the other way round starts afresh.
    if (match[d] < 0 || swap[d]) {
      t->sum.fill(Vector2d::Zero());
      t->count = 0;
      t->depths.clear();
    }
    ++t->count;
    if (t->count == 1) t->readings.clear();
    std::array<Vector2d, 4> r;
    for (int c = 0; c < 4; ++c) {
      r[c] = pose_ * det.slots[d].corners_m[c];
      t->sum[c] += r[c];
      t->corners[c] = t->sum[c] / t->count;
    }
    t->readings.push_back(r);
    // The latest readings only: the median's cost stays bounded on a bay seen for long.
    if (t->readings.size() > 64) t->readings.erase(t->readings.begin());
    if (t->count >= 3) {
      for (int c = 0; c < 4; ++c) t->corners[c] = median_point(t->readings, c, t->corners[c]);
    }
    if (det.slots[d].depth_measured) {
      t->depths.push_back(det.slots[d].depth_m);
      if (t->depths.size() > 64) t->depths.erase(t->depths.begin());
    }
    if (!t->depths.empty()) place_back(*t);
    t->last = det.slots[d];
    ++t->hits;
    t->last_seen = frames_;
    Slot& o = out.slots[d];
    o.track_id = t->id;
    o.track_hits = t->hits;
    if (!t->depths.empty()) {
      o.depth_measured = true;
      o.depth_m = median_of(t->depths);
    }
    for (int c = 0; c < 4; ++c) {
      o.corners_m[c] = inv * t->corners[c];
      o.corners[c] = frame.to_pixel(o.corners_m[c]);
    }
    for (int e = 0; e < 2; ++e) {
      if (o.points[e] < 0) continue;
      point_sum[o.points[e]] += o.corners[e];
      ++point_count[o.points[e]];
    }
  }
  // A marking point shared by two bays: between where each puts it.
  for (size_t q = 0; q < point_sum.size(); ++q) {
    if (point_count[q] > 0) out.marking_points[q].px = point_sum[q] / point_count[q];
  }
  hit.resize(tracks_.size(), 1);

  // Bays found before and missed here, where this frame shows them.
  const double margin = opt_.margin_m * k * frame.px_per_m;
  auto inside = [&](const Vector2d& p) {
    return p.x() >= margin && p.y() >= margin && p.x() < frame.width - margin &&
           p.y() < frame.height - margin && seen(image, p);
  };
  // The bays of the tracks this frame missed that are to be carried into it, in this frame.
  std::vector<std::optional<Slot>> carry(tracks_.size());
  for (size_t t = 0; t < tracks_.size(); ++t) {
    const SlotTrack& tr = tracks_[t];
    if (hit[t] || tr.hits < opt_.min_hits || frames_ - tr.last_seen > opt_.max_missed) continue;
    if (tr.hits < opt_.min_hit_share * (frames_ - tr.first_seen + 1)) continue;
    Slot s = tr.last;
    for (int c = 0; c < 4; ++c) {
      s.corners_m[c] = inv * tr.corners[c];
      s.corners[c] = frame.to_pixel(s.corners_m[c]);
    }
    if (!tr.depths.empty()) {
      s.depth_measured = true;
      s.depth_m = median_of(tr.depths);
    }
    if (inside(s.corners[0]) && inside(s.corners[1])) carry[t] = s;
  }
  // Bays do not overlap. A reading that overlaps a bay found more often, which this frame
  // misses, is a misreading of it (a worn end read short or run on into the aisle, two bays
  // whose middle line a parked car hides read as one): that bay is reported instead. A reading
  // that persists gains detections of its own and, once it has more, stands. Only with the
  // motion measured on this frame's bays: a motion from odometry alone can put every tracked
  // bay a little off, and then the frame's own readings are the better ones.
  if (opt_.max_overlap > 0 && measured) {
    std::vector<char> drop(out.slots.size(), 0);
    for (size_t t = 0; t < tracks_.size(); ++t) {
      if (!carry[t]) continue;
      for (int d = 0; d < n; ++d) {
        if (tracks_[det_track[d]].hits < tracks_[t].hits &&
            overlap_share(out.slots[d].corners, carry[t]->corners) > opt_.max_overlap) {
          drop[d] = 1;
        }
      }
    }
    erase_slots(out, drop);
  }
  // A weak first reading waits for a second before it is reported.
  if (opt_.birth_score > 0) {
    std::vector<char> drop(out.slots.size(), 0);
    for (size_t d = 0; d < out.slots.size(); ++d) {
      const Slot& o = out.slots[d];
      drop[d] = o.track_hits == 1 && (o.stub || o.score < opt_.birth_score);
    }
    erase_slots(out, drop);
  }
  for (size_t t = 0; t < tracks_.size(); ++t) {
    if (!carry[t]) continue;
    const SlotTrack& tr = tracks_[t];
    Slot s = *carry[t];
    // Not where the frame has a bay already (the same one, found a little off, or one
    // overlapping it).
    bool taken = false;
    const Vector2d mid = 0.5 * (s.corners[0] + s.corners[1]);
    const double w = (s.corners[1] - s.corners[0]).norm();
    for (const Slot& o : out.slots) {
      taken = taken || (0.5 * (o.corners[0] + o.corners[1]) - mid).norm() < 0.4 * w ||
              (opt_.max_overlap > 0 && overlap_share(o.corners, s.corners) > opt_.max_overlap);
    }
    if (taken) continue;
    s.tracked = true;
    s.track_id = tr.id;
    s.track_hits = tr.hits;
    for (int e = 0; e < 2; ++e) {
      // A point the frame has already (a neighbour's) is that point.
      int idx = -1;
      double best = opt_.match_m * k * frame.px_per_m;
      for (size_t q = 0; q < out.marking_points.size(); ++q) {
        const double dist = (out.marking_points[q].px - s.corners[e]).norm();
        if (dist < best) {
          best = dist;
          idx = static_cast<int>(q);
        }
      }
      if (idx < 0) {
        MarkingPoint m;
        m.px = s.corners[e];
        m.split_dir = (s.corners[3 - e] - s.corners[e]).normalized();
        m.entrance_dir = (s.corners[1] - s.corners[0]).normalized();
        m.has_entrance_line = false;
        idx = static_cast<int>(out.marking_points.size());
        out.marking_points.push_back(m);
      }
      s.points[e] = idx;
    }
    out.slots.push_back(s);
  }
  return out;
}

}  // namespace valet::perception
