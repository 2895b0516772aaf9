// The slot tracker on detections made up here: bays fixed on the ground, seen from a vehicle
// that drives and turns; the motion is measured from the bays found again, a bay a frame misses
// is put back where it is, a bay seen once is not, and nothing is carried when the motion
// cannot be measured.
#include <gtest/gtest.h>

#include <cmath>

#include "valet/perception/slot_tracker.h"

namespace valet::perception {
namespace {

using Eigen::Vector2d;
using geometry::SE2;

// Three perpendicular bays in a row on the vehicle's right, on the ground (first frame's
// vehicle frame): entrances along x at y = -3, 2.5 m wide, 5 m deep.
std::array<Vector2d, 4> bay_ground(int i) {
  const double x0 = 1.0 + 2.5 * i;
  return {Vector2d(x0 + 2.5, -3.0), Vector2d(x0, -3.0), Vector2d(x0, -8.0),
          Vector2d(x0 + 2.5, -8.0)};
}

// What the detector would report for bay i from the vehicle pose P, entrance points moved by
// `noise` metres along the row times (i - 1): the readings' mean shift over the row is nil.
Slot seen_from(const SE2& P, const AvmFrame& f, int i, double noise = 0.0) {
  Slot s;
  s.score = 0.9;  // a clear match
  const auto g = bay_ground(i);
  for (int c = 0; c < 4; ++c) {
    s.corners_m[c] = P.inverse() * (g[c] + Vector2d(c < 2 ? noise * (i - 1) : 0.0, 0.0));
    s.corners[c] = f.to_pixel(s.corners_m[c]);
  }
  return s;
}

// The detections of a frame, with their marking points (shared by neighbours).
SlotDetection frame_of(const SE2& P, const AvmFrame& f, std::initializer_list<int> bays,
                       double noise = 0.0) {
  SlotDetection d;
  for (int i : bays) {
    Slot s = seen_from(P, f, i, noise);
    for (int e = 0; e < 2; ++e) {
      for (size_t q = 0; q < d.marking_points.size() && s.points[e] < 0; ++q) {
        if ((d.marking_points[q].px - s.corners[e]).norm() < 1e-6) s.points[e] = int(q);
      }
      if (s.points[e] < 0) {
        MarkingPoint m;
        m.px = s.corners[e];
        m.split_dir = m.entrance_dir = Vector2d::UnitX();
        s.points[e] = int(d.marking_points.size());
        d.marking_points.push_back(m);
      }
    }
    d.slots.push_back(s);
  }
  return d;
}

class Tracker : public ::testing::Test {
 protected:
  Tracker() {
    f.width = f.height = 1200;  // 20 m: the whole row stays in view
    f.px_per_m = 60;
  }
  // The vehicle drives 0.4 m per frame while turning 1 degree.
  static SE2 pose(int k) {
    SE2 P;
    for (int i = 0; i < k; ++i) P = P * SE2(0.4, 0.0, M_PI / 180.0);
    return P;
  }
  AvmFrame f;
};

TEST_F(Tracker, MissedBayIsCarriedWhereItIs) {
  SlotTracker tr;
  for (int k = 0; k < 3; ++k) {
    const auto out = tr.update(frame_of(pose(k), f, {0, 1, 2}), f, cv::Mat());
    EXPECT_EQ(out.slots.size(), 3u);
    EXPECT_TRUE(tr.motion_known());
  }
  // Frame 3 misses bay 1; bays 0 and 2 give the motion.
  const auto out = tr.update(frame_of(pose(3), f, {0, 2}), f, cv::Mat());
  ASSERT_EQ(out.slots.size(), 3u);
  EXPECT_TRUE(tr.motion_known());
  EXPECT_NEAR((tr.pose().translation() - pose(3).translation()).norm(), 0.0, 1e-6);
  const Slot& c = out.slots[2];
  EXPECT_TRUE(c.tracked);
  EXPECT_FALSE(out.slots[0].tracked);
  const Slot truth = seen_from(pose(3), f, 1);
  for (int e = 0; e < 4; ++e) EXPECT_NEAR((c.corners_m[e] - truth.corners_m[e]).norm(), 0.0, 1e-6);
  // Its marking points are the frame's own where bays share one.
  ASSERT_GE(c.points[0], 0);
  ASSERT_GE(c.points[1], 0);
  EXPECT_EQ(out.marking_points.size(), 4u);
}

TEST_F(Tracker, WeakFirstReadingWaitsForASecond) {
  SlotTracker tr;
  // Bay 0 matched its template poorly, bay 1 only as stub marks, bay 2 clearly.
  auto first = frame_of(pose(0), f, {0, 1, 2});
  first.slots[0].score = 0.55;
  first.slots[1].stub = true;
  auto out = tr.update(first, f, cv::Mat());
  ASSERT_EQ(out.slots.size(), 1u);
  EXPECT_EQ(out.slots[0].track_hits, 1);
  EXPECT_NEAR((out.slots[0].corners_m[0] - first.slots[2].corners_m[0]).norm(), 0.0, 1e-9);
  // Bay 2's points only: the others' went with them.
  EXPECT_EQ(out.marking_points.size(), 2u);
  // Read again, weakly or not, they stand.
  auto second = frame_of(pose(1), f, {0, 1, 2});
  second.slots[0].score = 0.55;
  second.slots[1].stub = true;
  out = tr.update(second, f, cv::Mat());
  EXPECT_EQ(out.slots.size(), 3u);
  for (const Slot& s : out.slots) EXPECT_FALSE(s.tracked);
  // Off, every first reading is reported.
  SlotTracker all(SlotTrackerOptions{.birth_score = 0});
  EXPECT_EQ(all.update(first, f, cv::Mat()).slots.size(), 3u);
}

TEST_F(Tracker, MissedBayIsCarriedForEightFrames) {
  SlotTracker tr;
  for (int k = 0; k < 10; ++k) tr.update(frame_of(pose(k), f, {0, 1, 2}), f, cv::Mat());
  // Bay 1 missed from frame 10 on: carried through frame 17, eight frames, then dropped.
  for (int k = 10; k < 19; ++k) {
    const auto out = tr.update(frame_of(pose(k), f, {0, 2}), f, cv::Mat());
    ASSERT_TRUE(tr.motion_known()) << k;
    EXPECT_EQ(out.slots.size(), k < 18 ? 3u : 2u) << k;
  }
}

TEST_F(Tracker, BaySeenOnceIsNotCarried) {
  SlotTracker tr;
  tr.update(frame_of(pose(0), f, {0, 2}), f, cv::Mat());
  tr.update(frame_of(pose(1), f, {0, 1, 2}), f, cv::Mat());
  const auto out = tr.update(frame_of(pose(2), f, {0, 2}), f, cv::Mat());
  EXPECT_EQ(out.slots.size(), 2u);
}

// A bay detected in two frames is carried into the two after them, no further: a flicker
// (floor texture read as a bay now and then) is not kept up for the full five frames.
TEST_F(Tracker, BayIsCarriedNoLongerThanItWasDetected) {
  SlotTrackerOptions always;
  always.min_hit_share = 0;
  for (const bool share : {true, false}) {
    SlotTracker tr(share ? SlotTrackerOptions{} : always);
    for (int k = 0; k < 2; ++k) tr.update(frame_of(pose(k), f, {0, 1, 2}), f, cv::Mat());
    std::vector<size_t> counts;
    for (int k = 2; k < 7; ++k) {
      counts.push_back(tr.update(frame_of(pose(k), f, {0, 2}), f, cv::Mat()).slots.size());
    }
    const std::vector<size_t> expected =
        share ? std::vector<size_t>{3, 3, 2, 2, 2} : std::vector<size_t>{3, 3, 3, 3, 3};
    EXPECT_EQ(counts, expected) << (share ? "with" : "without") << " the share";
  }
}

TEST_F(Tracker, NothingCarriedWithoutAMeasuredMotion) {
  SlotTracker tr;
  for (int k = 0; k < 3; ++k) tr.update(frame_of(pose(k), f, {0, 1, 2}), f, cv::Mat());
  // A frame without any bay: the motion is only extrapolated, so no bay is put back.
  const auto out = tr.update(SlotDetection{}, f, cv::Mat());
  EXPECT_FALSE(tr.motion_known());
  EXPECT_TRUE(out.slots.empty());
  // From odometry (the AVM's ground odometry), it is known again; odometry that jumps from the
  // last motion is not taken.
  SlotTracker jumpy = tr;
  EXPECT_TRUE(jumpy.update(SlotDetection{}, f, cv::Mat(), SE2(2.0, 0.0, 0.0)).slots.empty());
  EXPECT_FALSE(jumpy.motion_known());
  const auto given = tr.update(SlotDetection{}, f, cv::Mat(), pose(3).inverse() * pose(4));
  EXPECT_TRUE(tr.motion_known());
  EXPECT_EQ(given.slots.size(), 3u);
}

// One bay found again, one of its points read 0.35 m deeper into the bay (a worn end): fitted
// to it, the motion turns 8 degrees more than the vehicle does, and would carry the other bays
// metres off. The last motion and the odometry both say 1 degree: the fit is refused, and
// nothing is carried.
TEST_F(Tracker, MotionFittedToOneMisreadBayTurningFarFromTheLastIsRefused) {
  auto misread = [&](int k) {
    SlotDetection d = frame_of(pose(k), f, {0});
    Slot& s = d.slots[0];
    s.corners_m[0] = pose(k).inverse() * (bay_ground(0)[0] + Vector2d(0.0, -0.35));
    s.corners[0] = f.to_pixel(s.corners_m[0]);
    return d;
  };
  const SE2 odo = pose(3).inverse() * pose(4);
  SlotTrackerOptions unchecked;
  unchecked.max_turn_deg = 0;
  unchecked.max_single_gap_m = 0;  // the odometry's gate would refuse the fit as well
  for (const bool check : {true, false}) {
    SlotTracker tr(check ? SlotTrackerOptions{} : unchecked);
    for (int k = 0; k < 4; ++k) tr.update(frame_of(pose(k), f, {0, 1, 2}), f, cv::Mat());
    const auto out = tr.update(misread(4), f, cv::Mat(), odo);
    if (check) {
      // Refused, the odometry (agreeing with the last motion) gives the motion instead.
      EXPECT_NEAR((tr.pose().translation() - pose(4).translation()).norm(), 0.0, 1e-6);
      EXPECT_EQ(out.slots.size(), 3u);
      for (size_t i = 1; i < out.slots.size(); ++i) {
        const Slot truth = seen_from(pose(4), f, out.slots[i].track_id);
        EXPECT_NEAR((out.slots[i].corners_m[0] - truth.corners_m[0]).norm(), 0.0, 1e-6);
      }
    } else {
      EXPECT_GT(std::abs(tr.pose().theta() - pose(4).theta()), 5.0 * M_PI / 180.0)
          << "the test no longer builds the case it guards";
    }
  }
}

// One bay read 0.15 m along its row (both ends: its turn agrees with the last motion's) fits a
// motion 0.15 m off; the odometry, agreeing with the last motion, gives it instead.
TEST_F(Tracker, MotionFittedToOneBayFarFromTheOdometryGivesWayToIt) {
  SlotDetection shifted = frame_of(pose(4), f, {0});
  for (int c = 0; c < 4; ++c) {
    shifted.slots[0].corners_m[c] = pose(4).inverse() * (bay_ground(0)[c] + Vector2d(0.15, 0.0));
    shifted.slots[0].corners[c] = f.to_pixel(shifted.slots[0].corners_m[c]);
  }
  const SE2 odo = pose(3).inverse() * pose(4);
  SlotTrackerOptions unchecked;
  unchecked.max_single_gap_m = 0;
  for (const bool check : {true, false}) {
    SlotTracker tr(check ? SlotTrackerOptions{} : unchecked);
    for (int k = 0; k < 4; ++k) tr.update(frame_of(pose(k), f, {0, 1, 2}), f, cv::Mat());
    const auto out = tr.update(shifted, f, cv::Mat(), odo);
    const double off = (tr.pose().translation() - pose(4).translation()).norm();
    if (check) {
      EXPECT_NEAR(off, 0.0, 1e-6);
      ASSERT_EQ(out.slots.size(), 3u);
      for (size_t i = 1; i < out.slots.size(); ++i) {
        const Slot truth = seen_from(pose(4), f, out.slots[i].track_id);
        EXPECT_NEAR((out.slots[i].corners_m[0] - truth.corners_m[0]).norm(), 0.0, 1e-6);
      }
    } else {
      EXPECT_NEAR(off, 0.15, 0.01) << "the test no longer builds the case it guards";
    }
  }
}

// With nothing tracked yet (or any more) the odometry is the motion, so that the search for
// the bays of the next frames starts from where the vehicle went, not from a stale motion.
TEST_F(Tracker, WithNothingTrackedTheOdometryIsTheMotion) {
  SlotTracker tr;
  for (int k = 0; k < 3; ++k) {
    tr.update(SlotDetection{}, f, cv::Mat(), pose(k).inverse() * pose(k + 1));
  }
  EXPECT_NEAR((tr.pose().translation() - pose(3).translation()).norm(), 0.0, 1e-9);
  EXPECT_NEAR(tr.pose().theta(), pose(3).theta(), 1e-9);
}

TEST_F(Tracker, BayFoundAgainIsReportedAtTheMeanOfItsReadings) {
  SlotTracker tr;
  // Readings up to 6 cm off along the row, alternately either way (a common shift of all would
  // read as motion).
  for (int k = 0; k < 4; ++k) {
    const double noise = k % 2 ? 0.06 : -0.06;
    const auto out = tr.update(frame_of(pose(k), f, {0, 1, 2}, noise), f, cv::Mat());
    if (k % 2 == 1) {
      // After an even number of readings the mean is the truth.
      for (int i = 0; i < 3; ++i) {
        const Slot truth = seen_from(pose(k), f, i);
        EXPECT_NEAR((out.slots[i].corners_m[0] - truth.corners_m[0]).norm(), 0.0, 1e-6);
      }
    }
  }
}

// Bays do not overlap. Bays 0, 1 and 2 found in four frames; then a frame reads bay 1 with a
// point 0.4 m into the aisle (a worn line run on into a mark; too far to be bay 1 again), or
// bays 1 and 2 as one bay twice as wide (their middle line hidden by a parked car): the bays
// found four times are reported instead. A misreading that persists stands once found more
// often than the bays it overlaps; with the motion from odometry alone (no bay found again,
// every carried bay perhaps a little off) the frame's own readings stand.
TEST_F(Tracker, ReadingOverlappingABayFoundMoreOftenGivesWayToIt) {
  auto off = [&](int k) {
    SlotDetection d = frame_of(pose(k), f, {0, 1, 2, 3});
    Slot& s = d.slots[1];
    s.corners_m[0] = pose(k).inverse() * (bay_ground(1)[0] + Vector2d(0.0, 0.4));
    s.corners[0] = f.to_pixel(s.corners_m[0]);
    return d;
  };
  auto doubled = [&](int k) {
    SlotDetection d = frame_of(pose(k), f, {0, 3});
    Slot s = seen_from(pose(k), f, 2);
    const Slot one = seen_from(pose(k), f, 1);
    s.corners_m[1] = one.corners_m[1];
    s.corners_m[2] = one.corners_m[2];
    for (int c = 0; c < 4; ++c) s.corners[c] = f.to_pixel(s.corners_m[c]);
    d.slots.push_back(s);
    return d;
  };
  SlotTrackerOptions unchecked;
  unchecked.max_overlap = 0;
  for (const bool check : {true, false}) {
    for (const bool twice : {false, true}) {
      SlotTracker tr(check ? SlotTrackerOptions{} : unchecked);
      for (int k = 0; k < 4; ++k) tr.update(frame_of(pose(k), f, {0, 1, 2, 3}), f, cv::Mat());
      const auto out = tr.update(twice ? doubled(4) : off(4), f, cv::Mat());
      ASSERT_TRUE(tr.motion_known());
      int right = 0;
      for (const Slot& s : out.slots) {
        for (int i = 0; i < 4; ++i) {
          const Slot truth = seen_from(pose(4), f, i);
          bool same = true;
          for (int c = 0; c < 2; ++c) {
            same = same && (s.corners_m[c] - truth.corners_m[c]).norm() < 1e-6;
          }
          right += same;
        }
      }
      if (check) {
        EXPECT_EQ(out.slots.size(), 4u) << twice;
        EXPECT_EQ(right, 4) << twice;
      } else {
        // Without the rule the misreading is reported too.
        EXPECT_EQ(out.slots.size(), twice ? 5u : 4u) << twice;
        EXPECT_EQ(right, twice ? 4 : 3) << twice;
      }
    }
  }
  // A misreading found in more frames than the bay it overlaps stands.
  SlotTracker tr;
  for (int k = 0; k < 2; ++k) tr.update(frame_of(pose(k), f, {0, 1, 2, 3}), f, cv::Mat());
  SlotDetection last;
  for (int k = 2; k < 5; ++k) last = tr.update(off(k), f, cv::Mat());
  ASSERT_EQ(last.slots.size(), 4u);
  EXPECT_GT((last.slots[1].corners_m[0] - seen_from(pose(4), f, 1).corners_m[0]).norm(), 0.3);
  // Motion from odometry alone (every reading half a bay off: none found again): the frame's
  // readings stand.
  SlotTracker odo;
  for (int k = 0; k < 4; ++k) odo.update(frame_of(pose(k), f, {0, 1, 2, 3}), f, cv::Mat());
  SlotDetection shifted;
  for (int i : {0, 1, 2, 3}) {
    Slot s = seen_from(pose(4), f, i);
    for (int c = 0; c < 4; ++c) {
      s.corners_m[c] = pose(4).inverse() * (bay_ground(i)[c] + Vector2d(1.25, 0.0));
      s.corners[c] = f.to_pixel(s.corners_m[c]);
    }
    shifted.slots.push_back(s);
  }
  const auto out = odo.update(shifted, f, cv::Mat(), pose(3).inverse() * pose(4));
  EXPECT_TRUE(odo.motion_known());
  ASSERT_EQ(out.slots.size(), 4u);
  for (const Slot& s : out.slots) EXPECT_FALSE(s.tracked);
}

// One reading of five puts bay 1's first point 0.2 m into the bay (a worn end read short,
// still close enough to be the same bay): the mean of the readings would be 4 cm off, their
// median is not moved by it.
TEST_F(Tracker, OneReadingFarOffTheOthersMovesTheBayLittle) {
  SlotTracker tr;
  SlotDetection out;
  for (int k = 0; k < 5; ++k) {
    SlotDetection d = frame_of(pose(k), f, {0, 1, 2, 3, 4, 5});
    if (k == 2) {
      Slot& s = d.slots[1];
      s.corners_m[0] = pose(k).inverse() * (bay_ground(1)[0] + Vector2d(0.0, -0.2));
      s.corners[0] = f.to_pixel(s.corners_m[0]);
    }
    out = tr.update(d, f, cv::Mat());
  }
  const Slot truth = seen_from(pose(4), f, 1);
  EXPECT_LT((out.slots[1].corners_m[0] - truth.corners_m[0]).norm(), 0.01);
}

TEST_F(Tracker, CarriedBayMustBeInTheImage) {
  SlotTracker tr;
  for (int k = 0; k < 3; ++k) tr.update(frame_of(pose(k), f, {0, 1, 2}), f, cv::Mat());
  // An AVM that is black (unseen) on the right half: bay 1's entrance lies there.
  cv::Mat img(f.height, f.width, CV_8UC3, cv::Scalar::all(120));
  img(cv::Rect(f.width / 2, 0, f.width / 2, f.height)).setTo(cv::Scalar::all(0));
  const auto out = tr.update(frame_of(pose(3), f, {0, 2}), f, img);
  EXPECT_EQ(out.slots.size(), 2u);
}

// A bay's back seen in one frame only (the others give the nominal depth) stays where it was
// seen: the tracked back is the median of the measured depths, not of all readings.
TEST_F(Tracker, BackSeenOnceOutweighsNominalDepths) {
  SlotTracker tr;
  for (int k = 0; k < 6; ++k) {
    SlotDetection d = frame_of(pose(k), f, {0, 1, 2});
    for (Slot& s : d.slots) s.depth_m = 5.0;  // nominal: bay_ground's backs
    if (k == 2) {
      // Bay 1's back seen 0.4 m nearer the entrance.
      Slot& s = d.slots[1];
      const Vector2d in = (s.corners_m[3] - s.corners_m[0]).normalized();
      for (int c = 2; c < 4; ++c) {
        s.corners_m[c] -= 0.4 * in;
        s.corners[c] = f.to_pixel(s.corners_m[c]);
      }
      s.depth_m = 4.6;
      s.depth_measured = true;
    }
    const auto out = tr.update(d, f, cv::Mat());
    ASSERT_EQ(out.slots.size(), 3u);
    if (k < 2) continue;
    const Slot& s = out.slots[1];
    EXPECT_TRUE(s.depth_measured) << k;
    EXPECT_NEAR(s.depth_m, 4.6, 1e-9) << k;
    const Vector2d back = 0.5 * (s.corners_m[2] + s.corners_m[3]);
    const Vector2d entrance = 0.5 * (s.corners_m[0] + s.corners_m[1]);
    EXPECT_NEAR((back - entrance).norm(), 4.6, 1e-3) << k;
    EXPECT_FALSE(out.slots[0].depth_measured) << k;
  }
}

}  // namespace
}  // namespace valet::perception
