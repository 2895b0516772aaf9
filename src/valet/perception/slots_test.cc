// Slot detection on synthetic AVM images drawn here: perpendicular, parallel and angled rows,
// with and without base lines, on a noisy floor with a shading ramp; the slots must be found
// with both entrance points within 10 px, nothing else reported, and an occupied bay must never
// be reported empty. Also the evaluation rule and the template database round trip.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <random>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "valet/common/error.h"
#include "valet/perception/slot_eval.h"
#include "valet/perception/slots.h"
#include "valet/perception/templates.h"

namespace valet::perception {
namespace {

using Eigen::Vector2d;
constexpr double kPpm = 60.0;

struct Scene {
  cv::Mat img;
  std::vector<std::array<Vector2d, 2>> entrances;  // px
  cv::Rect vehicle{250, 180, 100, 240};
};

cv::Point2d P(const Vector2d& v) { return {v.x(), v.y()}; }

Scene floor_scene(uint32_t seed) {
  Scene s;
  s.img.create(600, 600, CV_8UC3);
  std::mt19937 rng(seed);
  std::normal_distribution<double> nd(0, 4);
  for (int y = 0; y < 600; ++y) {
    for (int x = 0; x < 600; ++x) {
      const double v = 95 + 0.06 * x + 0.03 * y + nd(rng);
      s.img.at<cv::Vec3b>(y, x) = cv::Vec3b::all(cv::saturate_cast<unsigned char>(v));
    }
  }
  cv::rectangle(s.img, s.vehicle, cv::Scalar::all(0), cv::FILLED);
  return s;
}

void paint(cv::Mat& img, const Vector2d& a, const Vector2d& b, double width_m = 0.15) {
  cv::line(img, P(a), P(b), cv::Scalar::all(215), static_cast<int>(std::lround(width_m * kPpm)),
           cv::LINE_AA);
}

// A line worn to patches along +x from p: 8 px of paint every 16 px, fewer points each than a
// line needs to chain.
void paint_worn(cv::Mat& img, const Vector2d& p, double len) {
  for (int x = 0; x + 8 <= len; x += 16) {
    cv::rectangle(img, cv::Rect(static_cast<int>(p.x()) + x, static_cast<int>(p.y()) - 4, 8, 9),
                  cv::Scalar::all(215), cv::FILLED);
  }
}

bool has_outcome(const SlotDetection& d, const std::string& outcome) {
  for (const auto& h : d.hypotheses) {
    if (h.outcome == outcome) return true;
  }
  return false;
}

// A row of `n` bays along the entrance line from `start` in direction `along` (unit); split
// lines leave the entrance at `angle_deg` on the side `into` (unit, perpendicular to along).
void bay_row(Scene& s, Vector2d start, Vector2d along, Vector2d into, int n, double spacing_m,
             double depth_m, double angle_deg, bool base, bool record = true) {
  const double a = angle_deg * M_PI / 180.0;
  const Vector2d split = (std::cos(a) * along + std::sin(a) * into).normalized();
  const double sp = spacing_m * kPpm, len = depth_m * kPpm / std::sin(a);
  paint(s.img, start - 0.6 * kPpm * along, start + (n * sp + 0.6 * kPpm) * along);
  for (int i = 0; i <= n; ++i) {
    const Vector2d p = start + i * sp * along;
    paint(s.img, p, p + len * split);
    if (record && i < n) s.entrances.push_back({p, p + sp * along});
  }
  if (base) paint(s.img, start + len * split, start + n * sp * along + len * split);
}

void expect_found(const Scene& s, const SlotDetection& d, const std::string& what) {
  SlotLabels gt;
  for (const auto& e : s.entrances) gt.entrances.push_back(e), gt.occupied.push_back(false);
  SlotLabels pred;
  for (const auto& sl : d.slots) {
    pred.entrances.push_back({sl.corners[0], sl.corners[1]});
    pred.occupied.push_back(sl.occupied);
  }
  const auto c = evaluate_slots(pred, gt);
  if (c.slot_tp != c.slot_gt || c.slot_tp != c.slot_pred) {
    // Left behind for a look: the scene and what was detected.
    const auto tmp = std::filesystem::temp_directory_path();
    cv::imwrite((tmp / ("valet_slots_" + what + ".png")).string(), draw_slots(s.img, d));
    cv::imwrite((tmp / ("valet_slots_" + what + "_input.png")).string(), s.img);
  }
  EXPECT_EQ(c.slot_tp, c.slot_gt) << what << ": missed slots";
  EXPECT_EQ(c.slot_tp, c.slot_pred) << what << ": extra slots";
}

// Four separating lines `len` px long along `split` from entrance points at x, every `sp` px
// down the image, the middle two starting 0.35 m short of the entrance (worn ends); the three
// bays between them are the scene's.
void four_lines_two_short(Scene& s, double x, const Vector2d& split, double len, double sp) {
  for (int i = 0; i < 4; ++i) {
    const Vector2d p(x, 40 + i * sp);
    const bool worn = i == 1 || i == 2;
    paint(s.img, p + (worn ? 0.35 * kPpm : 0.0) * split, p + len * split);
    if (i < 3) s.entrances.push_back({p, p + Vector2d(0, sp)});
  }
}

// The scene's bays the detections find (both entrance points right).
int right_bays(const Scene& s, const SlotDetection& d) {
  SlotLabels gt, pred;
  for (const auto& e : s.entrances) gt.entrances.push_back(e), gt.occupied.push_back(false);
  for (const auto& sl : d.slots) pred.entrances.push_back({sl.corners[0], sl.corners[1]});
  return evaluate_slots(pred, gt).slot_tp;
}

class SyntheticSlots : public ::testing::Test {
 protected:
  SlotDetectorOptions opt() const {
    SlotDetectorOptions o;
    o.vehicle_mask = Scene().vehicle;
    return o;
  }
  // The middle bay of a row of three from (200, 40) down (y 196..352): 1 if detected and
  // empty, 0 if occupied, -1 if not detected.
  int middle_empty(const Scene& s, const SlotDetectorOptions& o) const {
    int empty = -1;
    for (const auto& sl : SlotDetector(o).detect(s.img, frame).slots) {
      const double cy = 0.5 * (sl.corners[0].y() + sl.corners[1].y());
      if (std::abs(cy - (196 + 78)) < 30) empty = sl.occupied ? 0 : 1;
    }
    return empty;
  }
  int middle_empty(const Scene& s) const { return middle_empty(s, opt()); }
  AvmFrame frame;
};

TEST_F(SyntheticSlots, PerpendicularRowWithBaseLine) {
  Scene s = floor_scene(1);
  bay_row(s, {200, 40}, {0, 1}, {-1, 0}, 3, 2.6, 2.9, 90, true);  // bays 2.9 m deep visible
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  expect_found(s, d, "perpendicular");
  for (const auto& sl : d.slots) {
    EXPECT_EQ(sl.type, SlotType::kPerpendicular);
    EXPECT_FALSE(sl.occupied);
    EXPECT_TRUE(sl.depth_measured);
    EXPECT_NEAR(sl.depth_m, 2.9, 0.05);
  }
}

TEST_F(SyntheticSlots, PerpendicularWithoutBaseLine) {
  Scene s = floor_scene(2);
  bay_row(s, {400, 60}, {0, 1}, {1, 0}, 2, 2.5, 5.0, 90, false);
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  expect_found(s, d, "no_base_line");
  // The lines run past the image border: the depth is the nominal one, and says so.
  for (const auto& sl : d.slots) EXPECT_FALSE(sl.depth_measured);
}

TEST_F(SyntheticSlots, ParallelBays) {
  Scene s = floor_scene(3);
  bay_row(s, {420, 20}, {0, 1}, {1, 0}, 1, 6.0, 2.2, 90, true);
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  expect_found(s, d, "parallel");
  ASSERT_FALSE(d.slots.empty());
  EXPECT_EQ(d.slots[0].type, SlotType::kParallel);
}

TEST_F(SyntheticSlots, AngledBays) {
  Scene s = floor_scene(4);
  bay_row(s, {190, 20}, {0, 1}, {-1, 0}, 3, 2.8, 2.6, 60, false);
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  expect_found(s, d, "angled");
  for (const auto& sl : d.slots) EXPECT_EQ(sl.type, SlotType::kAngled);
}

// Separating lines painted as short stubs off a painted entrance line (common on real lots):
// two T junctions on one entrance line are strong evidence, so they make a bay on a weaker
// template match (the full-depth templates expect the lines to go on) than two line ends
// would. Here the stubs match at about 0.66: above the T pair's threshold, below the others'.
TEST_F(SyntheticSlots, StubLinesOffAnEntranceLine) {
  Scene s = floor_scene(14);
  const Vector2d start(200, 60), along(0, 1), into(-1, 0);
  const double sp = 2.6 * kPpm;
  paint(s.img, start - 0.6 * kPpm * along, start + (2 * sp + 0.6 * kPpm) * along);
  for (int i = 0; i <= 2; ++i) {
    const Vector2d p = start + i * sp * along;
    paint(s.img, p, p + 0.8 * kPpm * into);
    if (i < 2) s.entrances.push_back({p, p + sp * along});
  }
  SlotDetectorOptions o = opt();
  o.min_score = 0.75;
  expect_found(s, SlotDetector(o).detect(s.img, frame), "stubs");
}

// One angled bay alone: two split lines and nothing else (no entrance line, no third line to
// make a row, no base line). Found when its entrance runs along the vehicle's heading, as
// beside the aisle it drives; turned 30 degrees (or 4) away from that, two lines alone are no
// bay.
TEST_F(SyntheticSlots, LoneAngledBayAlongTheHeading) {
  auto two_lines = [](Scene& sc, const Vector2d& start, const Vector2d& along) {
    const Vector2d into(-along.y(), along.x());  // left of the vehicle for along = down
    const double a = 60.0 * M_PI / 180.0;
    const Vector2d split = std::cos(a) * along + std::sin(a) * into;
    const double len = 2.6 * kPpm / std::sin(a);
    for (int i = 0; i < 2; ++i) {
      const Vector2d p = start + i * 2.8 * kPpm * along;
      paint(sc.img, p, p + len * split);
    }
    sc.entrances.push_back({start, start + 2.8 * kPpm * along});
  };
  Scene s = floor_scene(11);
  two_lines(s, {190, 150}, {0, 1});
  expect_found(s, SlotDetector(opt()).detect(s.img, frame), "lone_angled");
  Scene t = floor_scene(12);
  two_lines(t, {170, 150}, {-std::sin(M_PI / 6), std::cos(M_PI / 6)});
  EXPECT_TRUE(SlotDetector(opt()).detect(t.img, frame).slots.empty());
  // Turned 4 degrees, as a mark in the aisle and a bay's line line up while the vehicle turns,
  // the pair needs its row too; turned 2, it still runs along the heading.
  auto turned = [](double deg) {
    return Vector2d(-std::sin(deg * M_PI / 180.0), std::cos(deg * M_PI / 180.0));
  };
  Scene u = floor_scene(13);
  two_lines(u, {190, 150}, turned(4.0));
  EXPECT_TRUE(SlotDetector(opt()).detect(u.img, frame).slots.empty());
  Scene w = floor_scene(14);
  two_lines(w, {190, 150}, turned(2.0));
  expect_found(w, SlotDetector(opt()).detect(w.img, frame), "lone_angled_2deg");
}

// A lone parallel bay: two short lines across the heading a bay's length apart, nothing else
// (no entrance or base line, no neighbour): found, as its entrance runs along the heading.
TEST_F(SyntheticSlots, LoneParallelBayAlongTheHeading) {
  Scene s = floor_scene(15);
  for (const double y : {100.0, 460.0}) paint(s.img, {400, y}, {400 + 2.2 * kPpm, y});
  s.entrances.push_back({Vector2d(400, 100), Vector2d(400, 460)});
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  expect_found(s, d, "lone_parallel");
  ASSERT_EQ(d.slots.size(), 1u);
  EXPECT_EQ(d.slots[0].type, SlotType::kParallel);
}

// A short mark in the aisle in line with a separating line (merged with it into one line that
// seems to start in the aisle): the two bays beside that line are not one parallel bay.
TEST_F(SyntheticSlots, LineRunningOnIntoTheAisleSplitsTheEntrance) {
  Scene s = floor_scene(13);
  bay_row(s, {200, 40}, {0, 1}, {-1, 0}, 2, 2.6, 2.6, 90, false, false);
  paint(s.img, {214, 196}, {246, 196});
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  for (const auto& sl : d.slots) {
    EXPECT_LT((sl.corners[1] - sl.corners[0]).norm(), 1.5 * 2.6 * kPpm)
        << "one bay across two: " << sl.corners[0].transpose() << " " << sl.corners[1].transpose();
  }
}

// Separating lines without an entrance line (as the simulator paints them), the middle one
// merged with a mark in the aisle in line with it: it crosses the row's entrance line (the
// line through its neighbours' entrance ends), and that crossing is the bays' shared point.
TEST_F(SyntheticSlots, LineCrossingTheRowsEntranceMakesItsPoint) {
  Scene s = floor_scene(16);
  const double sp = 2.6 * kPpm, depth = 2.6 * kPpm;
  for (int i = 0; i < 3; ++i) {
    const Vector2d p(420, 60 + i * sp);
    paint(s.img, p, p + Vector2d(depth, 0));
    if (i < 2) s.entrances.push_back({p, p + Vector2d(0, sp)});
  }
  paint(s.img, {360, 60 + sp}, {406, 60 + sp});  // the aisle mark, 14 px from the line's end
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  expect_found(s, d, "crossing");
}

// Four separating lines of a row, the third hidden under a car parked across it: the two bays
// beside it read as one bay twice as wide (the car's pixels leave the template comparison),
// sharing a point with its neighbour of the row's width. Two bays, not one: not reported.
TEST_F(SyntheticSlots, BayTwiceTheRowsWidthIsNotReported) {
  Scene s = floor_scene(17);
  const double sp = 2.6 * kPpm, depth = 2.6 * kPpm;
  for (int i = 0; i < 4; ++i) {
    if (i == 2) continue;
    const Vector2d p(420, 40 + i * sp);
    paint(s.img, p, p + Vector2d(depth, 0));
  }
  s.entrances.push_back({Vector2d(420, 40), Vector2d(420, 40 + sp)});
  const cv::Rect car(440, static_cast<int>(40 + 2 * sp - 70), 140, 140);
  cv::rectangle(s.img, car, cv::Scalar(40, 40, 120), cv::FILLED);
  cv::rectangle(s.img, cv::Rect(car.x + 20, car.y + 20, 100, 40), cv::Scalar(200, 200, 210),
                cv::FILLED);
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  expect_found(s, d, "double_width");
  EXPECT_TRUE(has_outcome(d, "double")) << "the test no longer builds the case it guards";
}

// A row of three 2.2 m bays on a painted entrance line whose third separating line is worn to
// patches: at first the row's last two bays read as one parallel bay (4.4 m along the
// entrance, lines 2.6 m deep), nearest the vehicle, so taken before them. Row completion then
// finds the worn line, the wide bay is dropped as two bays, and the selection made again keeps
// its two halves, which it had overlapped.
TEST_F(SyntheticSlots, BaysHiddenByAWideReadingAreKeptOnceItIsDropped) {
  Scene s = floor_scene(29);
  const double sp = 2.2 * kPpm, depth = 2.6 * kPpm;
  paint(s.img, {420, 10}, {420, 40 + 3 * sp + 30});
  for (int i = 0; i < 4; ++i) {
    const Vector2d p(420, 40 + i * sp);
    if (i == 2) {
      paint_worn(s.img, p, depth);
    } else {
      paint(s.img, p, p + Vector2d(depth, 0));
    }
    if (i < 3) s.entrances.push_back({p, p + Vector2d(0, sp)});
  }
  // The worn line's paint across the pair's middle would refuse the parallel reading at once
  // (WornLineAcrossTheMiddleIsNoParallelBay); the rule guarded here is for a middle line a
  // parked car hides.
  SlotDetectorOptions o = opt();
  o.parallel_middle_paint = 0;
  const auto d = SlotDetector(o).detect(s.img, frame);
  expect_found(s, d, "wide_dropped");
  EXPECT_TRUE(has_outcome(d, "double")) << "the test no longer builds the case it guards";
}

// A parallel bay whose far end is an L corner with only 0.38 m of its separating line showing
// (cut short by an AVM seam: too short to fit), its near end a T junction: the stub read at
// the entrance line's end makes the corner's point. Without the rule, no bay.
TEST_F(SyntheticSlots, CornerWithOnlyAStubOfItsSeparatingLine) {
  Scene s = floor_scene(31);
  const double len = 5.5 * kPpm, depth = 2.4 * kPpm;
  const Vector2d l(420, 40), t(420, 40 + len);
  paint(s.img, l, t + Vector2d(0, 50));
  paint(s.img, t, t + Vector2d(depth, 0));
  paint(s.img, l, l + Vector2d(0.38 * kPpm, 0));
  s.entrances.push_back({l, t});
  SlotDetectorOptions o = opt();
  expect_found(s, SlotDetector(o).detect(s.img, frame), "corner_stub");
  o.corner_stub_m = 0;
  EXPECT_TRUE(SlotDetector(o).detect(s.img, frame).slots.empty());
}

// Four separating lines of a row of three bays without an entrance line (as the simulator
// paints them), the third drawn by `third`; row completion must find all three bays, and
// without it only the first is found.
class RowCompletion : public SyntheticSlots {
 protected:
  void check(uint32_t seed, const std::function<void(cv::Mat&, const Vector2d&, double)>& third,
             const std::string& what) {
    Scene s = floor_scene(seed);
    const double sp = 2.6 * kPpm, depth = 2.6 * kPpm;
    for (int i = 0; i < 4; ++i) {
      const Vector2d p(420, 40 + i * sp);
      if (i == 2) {
        third(s.img, p, depth);
      } else {
        paint(s.img, p, p + Vector2d(depth, 0));
      }
      if (i < 3) s.entrances.push_back({p, p + Vector2d(0, sp)});
    }
    SlotDetectorOptions o = opt();
    expect_found(s, SlotDetector(o).detect(s.img, frame), what);
    o.complete_rows = false;
    EXPECT_EQ(SlotDetector(o).detect(s.img, frame).slots.size(), 1u) << what;
  }
};

// The third line worn to patches too short for the line filter's points to chain into a
// line: row completion reads it on the image, one bay on from the bays found. Past the row's
// last line there is only floor, and no bay.
TEST_F(RowCompletion, WornLineFoundAlongItsRow) {
  check(
      18, [](cv::Mat& img, const Vector2d& p, double depth) { paint_worn(img, p, depth); },
      "worn_row");
}

// The third line painted faintly (a sixth of the others' contrast, as a line blurred far from
// the cameras or in a car's shadow): the pairing of two line ends asks for lines painted alike
// and refuses it, the row takes it.
TEST_F(RowCompletion, FaintLineOfARowTakenFromTheRow) {
  check(
      19,
      [](cv::Mat& img, const Vector2d& p, double depth) {
        cv::line(img, P(p), P(p + Vector2d(depth, 0)), cv::Scalar::all(150), 9, cv::LINE_AA);
      },
      "faint_row");
}

// A row of three bays whose third separating line reaches 0.25 m out into the aisle (its end
// run together with a mark there): the two bays beside it would have an entrance point 15 px
// off. The other three points of the row lie on one line square to the separating lines; row
// alignment moves that end back onto it.
TEST_F(SyntheticSlots, EndOffTheRowMovedOntoItsEntranceLine) {
  Scene s = floor_scene(22);
  const double sp = 2.6 * kPpm, depth = 2.6 * kPpm, out = 0.25 * kPpm;
  for (int i = 0; i < 4; ++i) {
    const Vector2d p(420, 40 + i * sp);
    paint(s.img, p - Vector2d(i == 2 ? out : 0.0, 0), p + Vector2d(depth, 0));
    if (i < 3) s.entrances.push_back({p, p + Vector2d(0, sp)});
  }
  SlotDetectorOptions o = opt();
  expect_found(s, SlotDetector(o).detect(s.img, frame), "end_off_row");
  o.align_rows = false;
  const auto d = SlotDetector(o).detect(s.img, frame);
  int off = 0;
  for (const auto& m : d.marking_points) off += m.px.x() < 420 - 0.8 * out ? 1 : 0;
  EXPECT_EQ(off, 1) << "the test no longer builds the case it guards";
}

// A lone perpendicular bay (no neighbours: a row of one) whose second separating line starts
// 0.3 m short of the entrance (worn paint): its entrance is square to its separating lines, so
// the short end is moved out to the square line through the other end, and the bay is found.
// Without the rule its point is off by more than the PS2.0 tolerance.
TEST_F(SyntheticSlots, ShortEndOfALoneBayMovedOutToSquare) {
  Scene s = floor_scene(26);
  const double sp = 2.6 * kPpm, depth = 3.5 * kPpm, in = 0.3 * kPpm;
  const Vector2d p(420, 150);
  paint(s.img, p, p + Vector2d(depth, 0));
  paint(s.img, p + Vector2d(in, sp), p + Vector2d(depth, sp));
  s.entrances.push_back({p, p + Vector2d(0, sp)});
  SlotDetectorOptions o = opt();
  expect_found(s, SlotDetector(o).detect(s.img, frame), "lone_short_end");
  o.lone_bay_square_m = 0;
  EXPECT_EQ(right_bays(s, SlotDetector(o).detect(s.img, frame)), 0)
      << "the test no longer builds the case it guards";
}

// A row of three bays whose two middle separating lines both start 0.35 m short of the
// entrance (worn ends): two points of four off, no majority. The row's line is then where the
// outermost ends agree, square to the separating lines, and the short ends are moved out to
// it; every bay is found. Without row alignment none of the three is right.
TEST_F(SyntheticSlots, TwoShortEndsOfFourMovedOutToTheRow) {
  Scene s = floor_scene(25);
  four_lines_two_short(s, 420, {1, 0}, 2.6 * kPpm, 2.6 * kPpm);
  SlotDetectorOptions o = opt();
  expect_found(s, SlotDetector(o).detect(s.img, frame), "two_short_ends");
  o.align_rows = false;
  EXPECT_EQ(right_bays(s, SlotDetector(o).detect(s.img, frame)), 0)
      << "the test no longer builds the case it guards";
}

// The same in a row of angled bays (60 degrees; the simulator's rows with parked cars, whose
// bodies hide the entrance ends of the lines between them): the two outer ends agree on the
// row's line, nothing lies out past it, and the two short ends are moved out onto it.
TEST_F(SyntheticSlots, TwoShortEndsOfFourMovedOutToAnAngledRow) {
  Scene s = floor_scene(26);
  const double a = 60.0 * M_PI / 180.0;
  // Into the bays, right of the vehicle.
  four_lines_two_short(s, 410, {std::sin(a), std::cos(a)}, 2.6 * kPpm / std::sin(a), 2.8 * kPpm);
  SlotDetectorOptions o = opt();
  expect_found(s, SlotDetector(o).detect(s.img, frame), "two_short_ends_angled");
  o.align_rows = false;
  EXPECT_LT(right_bays(s, SlotDetector(o).detect(s.img, frame)), 3)
      << "the test no longer builds the case it guards";
}

// A row of three bays whose second separating line starts 0.35 m short of the entrance (a
// worn end): the two bays sharing that point have entrances bent by 15 degrees, which would
// read as bays across each other, and one would be dropped. Their outer ends make a line
// square to the row, with the short point inside it: both are kept, and row alignment moves
// the point out.
TEST_F(SyntheticSlots, ShortEndBetweenTwoBaysOfARowMovedOut) {
  Scene s = floor_scene(27);
  const double sp = 2.6 * kPpm, depth = 2.6 * kPpm, in = 0.35 * kPpm;
  for (int i = 0; i < 4; ++i) {
    const Vector2d p(420, 40 + i * sp);
    paint(s.img, p + Vector2d(i == 1 ? in : 0.0, 0), p + Vector2d(depth, 0));
    if (i < 3) s.entrances.push_back({p, p + Vector2d(0, sp)});
  }
  SlotDetectorOptions o = opt();
  expect_found(s, SlotDetector(o).detect(s.img, frame), "short_end_between");
}

// An arrow's bright, wide shaft 2.6 m from a faint thin line (a floor joint's edge), both
// ending on a painted line: shaped like a bay, but its two sides carry paint (contrast times
// width) six times apart. Not a bay; with the paint rule off it reads as one.
TEST_F(SyntheticSlots, ArrowShaftBesideAFaintLineIsNoBay) {
  Scene s = floor_scene(28);
  const double depth = 2.6 * kPpm;
  const Vector2d a(420, 150), b(420, 150 + 2.6 * kPpm);
  paint(s.img, a - Vector2d(0, 0.6 * kPpm), b + Vector2d(0, 0.6 * kPpm));
  cv::line(s.img, P(a), P(a + Vector2d(depth, 0)), cv::Scalar::all(250), 21, cv::LINE_AA);
  cv::line(s.img, P(b), P(b + Vector2d(depth, 0)), cv::Scalar::all(175), 9, cv::LINE_AA);
  SlotDetectorOptions o = opt();
  EXPECT_TRUE(SlotDetector(o).detect(s.img, frame).slots.empty());
  o.min_paint_ratio = 0;
  EXPECT_EQ(SlotDetector(o).detect(s.img, frame).slots.size(), 1u)
      << "the test no longer builds the case it guards";
}

// A row of bays and, beyond its end, one or two faint thin lines in line with it (floor
// joints' edges): the "bays" between the row's last bright line and a faint one carry paint on
// their sides 0.1 apart, and one between two faint lines is far fainter than the row; neither is a
// bay, though they share points with the row. A faint line between two bright ones (in a
// shadow) is the row's: both bays beside it are kept.
TEST_F(SyntheticSlots, FaintLinesBeyondARowsEndAreNoBays) {
  const double sp = 2.6 * kPpm, depth = 2.6 * kPpm;
  struct Case {
    std::vector<int> faint;
    int bays;  // the first `bays` of the three are real
  };
  for (const Case& c : {Case{{3}, 2}, Case{{2, 3}, 1}, Case{{1}, 3}}) {
    Scene s = floor_scene(29 + c.bays);
    for (int i = 0; i < 4; ++i) {
      const Vector2d p(420, 40 + i * sp);
      if (std::count(c.faint.begin(), c.faint.end(), i)) {
        cv::line(s.img, P(p), P(p + Vector2d(depth, 0)), cv::Scalar::all(150), 5, cv::LINE_AA);
      } else {
        paint(s.img, p, p + Vector2d(depth, 0));
      }
      if (i < c.bays) s.entrances.push_back({p, p + Vector2d(0, sp)});
    }
    SlotDetectorOptions o = opt();
    expect_found(s, SlotDetector(o).detect(s.img, frame),
                 "faint_lines_" + std::to_string(c.faint.size()) + "_" + std::to_string(c.bays));
    if (c.bays < 3) {
      o.min_paint_ratio = 0;
      EXPECT_EQ(SlotDetector(o).detect(s.img, frame).slots.size(), 3u)
          << "the test no longer builds the case it guards";
    }
  }
}

// Two faint lines a bay's width apart, in line with a bright separating line 3.8 m on (too far
// for a bay between them): a bay on its own, far fainter than the row line beside it, is no
// bay either.
TEST_F(SyntheticSlots, LoneBayOfTwoFaintLinesBesideARowLineIsNoBay) {
  Scene s = floor_scene(33);
  const double depth = 2.6 * kPpm;
  for (const double y : {60.0, 60.0 + 2.7 * kPpm}) {
    cv::line(s.img, P({420, y}), P({420 + depth, y}), cv::Scalar::all(150), 5, cv::LINE_AA);
  }
  paint(s.img, {420, 60.0 + 6.5 * kPpm}, {420 + depth, 60.0 + 6.5 * kPpm});
  SlotDetectorOptions o = opt();
  EXPECT_TRUE(SlotDetector(o).detect(s.img, frame).slots.empty());
  o.min_paint_ratio = 0;
  EXPECT_EQ(SlotDetector(o).detect(s.img, frame).slots.size(), 1u)
      << "the test no longer builds the case it guards";
}

// A row of three bays without an entrance line whose third separating line ends next to a
// short bright dash across it 0.2 m out in the aisle (a lamp's glare on a glossy floor): the
// dash reads as that line's entrance line, and the junction lands on it. The rest of the row
// agrees on another line; row alignment moves the junction back onto it.
TEST_F(SyntheticSlots, JunctionOnAGlareDashFollowsItsRow) {
  Scene s = floor_scene(26);
  const double sp = 2.6 * kPpm, depth = 2.6 * kPpm, out = 0.2 * kPpm;
  for (int i = 0; i < 4; ++i) {
    const Vector2d p(420, 40 + i * sp);
    paint(s.img, p, p + Vector2d(depth, 0));
    if (i == 2) paint(s.img, p + Vector2d(-out, -0.5 * kPpm), p + Vector2d(-out, 0.5 * kPpm));
    if (i < 3) s.entrances.push_back({p, p + Vector2d(0, sp)});
  }
  SlotDetectorOptions o = opt();
  expect_found(s, SlotDetector(o).detect(s.img, frame), "glare_dash");
  o.align_rows = false;
  int on_dash = 0;
  for (const auto& m : SlotDetector(o).detect(s.img, frame).marking_points) {
    on_dash += m.has_entrance_line && m.px.x() < 420 - 0.7 * out ? 1 : 0;
  }
  EXPECT_EQ(on_dash, 1) << "the test no longer builds the case it guards";
}

// A row of three bays without an entrance line along an aisle lit by a row of lamps: each
// separating line's extension crosses a glare dash whose middle is 0.45 m out, 0.27 m along
// the line's path and 0.5 m across it (as on lot 133 of held-out set 14). The dashes are in line,
// so row alignment cannot tell. The dash's own paint is no bridge between a line's end and
// it (the 0.2 m of floor before it is), so no junction lands on the dashes: the entrances
// stay at the line ends. Counting the dash's paint as bridge puts every point on the dashes.
TEST_F(SyntheticSlots, GlareDashesInLineBeforeTheLineEndsAreNoEntranceLine) {
  Scene s = floor_scene(34);
  const double sp = 2.6 * kPpm, depth = 2.6 * kPpm, out = 0.45 * kPpm, half = 0.115 * kPpm;
  for (int i = 0; i < 4; ++i) {
    const Vector2d p(420, 40 + i * sp);
    paint(s.img, p, p + Vector2d(depth, 0), 0.18);
    paint(s.img, p + Vector2d(-out, -half), p + Vector2d(-out, half), 0.27);
    if (i < 3) s.entrances.push_back({p, p + Vector2d(0, sp)});
  }
  expect_found(s, SlotDetector(opt()).detect(s.img, frame), "glare_dashes");
}

// A lone bay without an entrance line (no row to align it by) whose second separating line
// ends 0.2 m before a lamp's glare on a glossy floor: a blurred bright blob lying across the
// line's direction, which reads as a short entrance line. The blob's fringe reaches the line
// end, but the floor between is not painted: the junction is refused and the entrance stays
// at the line ends.
TEST_F(SyntheticSlots, GlareBlobPastALineEndIsNotItsEntranceLine) {
  Scene s = floor_scene(29);
  const double depth = 2.6 * kPpm, gap = 0.2 * kPpm;
  const Vector2d a(420, 150), b(420, 150 + 2.6 * kPpm);
  paint(s.img, a, a + Vector2d(depth, 0));
  paint(s.img, b, b + Vector2d(depth, 0));
  cv::Mat glare(s.img.size(), CV_8UC3, cv::Scalar::all(0));
  // Its middle 0.15 m to the side of the line, which crosses its fringe.
  cv::rectangle(glare,
                cv::Rect(static_cast<int>(b.x() - gap - 12), static_cast<int>(b.y() - 4), 10, 26),
                cv::Scalar::all(60), cv::FILLED);
  cv::GaussianBlur(glare, glare, {0, 0}, 3.0);
  s.img += glare;
  s.entrances.push_back({a, b});
  expect_found(s, SlotDetector(opt()).detect(s.img, frame), "glare_blob");
}

// A row of bays on a painted entrance line that runs under the vehicle mask (PS2.0's black
// box): the separating line at the mask's edge is hidden, the entrance line comes out from
// under the mask there. Row completion from the bay on the far side puts the hidden junction
// where the entrance line leaves the mask, and the bay beyond it is found; without row
// completion it is not. The bay under the mask, between the hidden junction and the next line
// out, is found too (the entrance line reaches the junction: the score of two junctions on a
// painted entrance line), and reported occupied: the cameras cannot see into it.
TEST_F(SyntheticSlots, JunctionHiddenByTheVehicleMaskIsWhereTheEntranceLineLeavesIt) {
  Scene s = floor_scene(23);
  const double y = 300, depth = 5.0 * kPpm;
  paint(s.img, {40, y}, {560, y});
  for (double x : {100.0, 252.0, 550.0}) paint(s.img, {x, y}, {x, y + depth});
  // The line beyond the mask a 0.7 m stub: the bay under the mask matches 0.57, under the
  // weak-point score (0.60), over the junctions' (0.30).
  paint(s.img, {400, y}, {400, y + 0.7 * kPpm});
  cv::rectangle(s.img, s.vehicle, cv::Scalar::all(0), cv::FILLED);
  auto find = [&](const SlotDetection& d, double x0, double x1) -> const Slot* {
    for (const auto& sl : d.slots) {
      const Vector2d a = sl.corners[0], b = sl.corners[1];
      const Vector2d p(x0, y), q(x1, y);
      if (((a - p).norm() < 10 && (b - q).norm() < 10) ||
          ((a - q).norm() < 10 && (b - p).norm() < 10))
        return &sl;
    }
    return nullptr;
  };
  SlotDetectorOptions o = opt();
  const SlotDetection d = SlotDetector(o).detect(s.img, frame);
  EXPECT_TRUE(find(d, 100, 252));
  const Slot* under = find(d, 252, 400);
  ASSERT_TRUE(under);
  EXPECT_TRUE(under->occupied);
  o.complete_rows = false;
  EXPECT_FALSE(find(SlotDetector(o).detect(s.img, frame), 100, 252));
}

// A bay beside the aisle whose second separating line shows a third of the first one's paint
// contrast near the entrance (worn, or in a car's shadow): the two line ends are paired on
// looser terms, and the bay kept on a clear template match. At a tenth, no bay.
TEST_F(SyntheticSlots, LinesPaintedLessAlikePairOnAClearMatch) {
  auto bay = [](Scene& sc, int grey) {
    const double depth = 2.6 * kPpm;
    const Vector2d a(420, 150), b(420, 150 + 2.6 * kPpm);
    paint(sc.img, a, a + Vector2d(depth, 0));
    cv::line(sc.img, P(b), P(b + Vector2d(depth, 0)), cv::Scalar::all(grey), 9, cv::LINE_AA);
    sc.entrances.push_back({a, b});
  };
  Scene s = floor_scene(20);
  bay(s, 160);
  expect_found(s, SlotDetector(opt()).detect(s.img, frame), "relaxed_pair");
  Scene t = floor_scene(21);
  bay(t, 141);
  EXPECT_TRUE(SlotDetector(opt()).detect(t.img, frame).slots.empty());
}

TEST_F(SyntheticSlots, MetricCornersFollowTheAvmFrame) {
  Scene s = floor_scene(5);
  bay_row(s, {400, 60}, {0, 1}, {1, 0}, 1, 2.5, 5.0, 90, false);
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  ASSERT_EQ(d.slots.size(), 1u);
  for (int c = 0; c < 4; ++c) {
    const Vector2d back = frame.to_pixel(d.slots[0].corners_m[c]);
    EXPECT_NEAR((back - d.slots[0].corners[c]).norm(), 0.0, 1e-6);
  }
  // The bay lies right of the vehicle: negative y in the vehicle frame.
  EXPECT_LT(d.slots[0].corners_m[0].y(), 0.0);
}

// A bay whose inner part runs a third past the image border is not seen well enough to be
// called empty (the share seen is of the whole inner part, not of its part in the image);
// the same bay 1 m further in is empty.
TEST_F(SyntheticSlots, BayRunningPastTheImageBorderIsNotReportedEmpty) {
  for (const double x0 : {480.0, 420.0}) {
    Scene s = floor_scene(24);
    bay_row(s, {x0, 200}, {0, 1}, {1, 0}, 1, 2.5, 5.0, 90, false);
    const auto d = SlotDetector(opt()).detect(s.img, frame);
    expect_found(s, d, "past_border");
    ASSERT_EQ(d.slots.size(), 1u);
    EXPECT_EQ(d.slots[0].occupied, x0 > 450) << x0;
  }
}

// A second look from inside a bay (the car's mask over its middle): its back is read from a
// base line, else from the separating lines' ends when they end in view on open floor or at a
// wall across the row (also with cars parked against it in the neighbouring bays, where only
// the bay's own stretch shows the wall's foot: passenger lot 226 of the camera-parking seeds);
// not when they run on past the image, end where the image is unseen, or run on under a car in
// the facing bay (the floor goes on past the depth beside it).
TEST_F(SyntheticSlots, BackOfAKnownBayReadFromInside) {
  const Vector2d a(225, 170), b(375, 170), axis(0, 1);  // the middle bay of three, 2.5 m wide
  enum Past {
    kFloor,
    kUnseen,
    kWall,
    kWallParked,
    kCar,
    kParkedBeside,
    kCurb,
    kCurbWorn,
    kWorn,
    kEdge,
    kWallWorn
  };
  struct Case {
    const char* what;
    double depth_m;
    bool base;
    Past past;
    std::optional<double> want;
  };
  const Case cases[] = {{"base line", 4.5, true, kFloor, 4.5},
                        // A thin bright edge across the next bay 3.4 m in (a parked car's
                        // bumper): no paint, and the base line past it is the back.
                        {"base line past an edge", 4.5, true, kEdge, 4.5},
                        // Its near edge out of view (the AVM's blind region behind the car,
                        // to y = 420), the neighbours' stretches under parked cars.
                        {"base line at the mask", 4.2, true, kParkedBeside, 4.2},
                        // A worn base line, then a curb whose far edge reads as more paint.
                        {"base line before a curb", 4.2, true, kCurb, 4.2},
                        // Worn to a third before it: the curb's thin rim is no base line;
                        // the lines' ends (at the base line's far edge) give the depth.
                        {"worn base line before a curb", 4.2, true, kCurbWorn, 4.2 + 0.075},
                        // cv::line's round caps run half the line width past the end.
                        {"line ends", 4.7, false, kFloor, 4.7 + 0.075},
                        // Worn ends short of the painted 4.7 m by 0.1-0.14 m but one: the farthest.
                        {"worn line ends", 4.7, false, kWorn, 4.7 + 0.075},
                        {"lines run on", 8.0, false, kFloor, std::nullopt},
                        {"ends unseen", 4.5, false, kUnseen, std::nullopt},
                        {"wall", 8.0, false, kWall, 4.5},
                        {"wall, cars beside", 8.0, false, kWallParked, 4.5},
                        // Worn lines ending short of the wall, each at its own depth: the
                        // wall's foot is the back (an outer row with no base line, lot 231).
                        {"wall, lines worn short", 8.0, false, kWallWorn, 4.5},
                        {"car behind", 8.0, false, kCar, std::nullopt}};
  for (const Case& c : cases) {
    Scene s = floor_scene(31);
    if (c.past == kWorn || c.past == kWallWorn) {
      paint(s.img, {39, 170}, {561, 170});
      const double worn_m[] = {4.56, 4.58, 4.6, 4.7}, short_m[] = {3.3, 3.6, 4.0, 8.0};
      for (int i = 0; i < 4; ++i) {
        const double len_m = c.past == kWorn ? worn_m[i] : short_m[i];
        paint(s.img, {75.0 + 150 * i, 170}, {75.0 + 150 * i, 170 + len_m * kPpm});
      }
    } else {
      bay_row(s, {75, 170}, {1, 0}, {0, 1}, 3, 2.5, c.depth_m, 90, c.base);
    }
    // Past 4.5 m (y = 440): the unseen region; a wall's smear over the whole row; a car in
    // the facing bay, over the bay's own lines and a little beyond.
    if (c.past == kUnseen) cv::rectangle(s.img, cv::Rect(0, 430, 600, 40), cv::Scalar::all(0), -1);
    if (c.past == kWall || c.past == kWallParked || c.past == kWallWorn) {
      cv::rectangle(s.img, cv::Rect(0, 440, 600, 160), cv::Scalar::all(45), -1);
    }
    if (c.past == kWallParked) {
      for (const int x : {85, 395}) {
        cv::rectangle(s.img, cv::Rect(x, 200, 120, 400), cv::Scalar(150, 60, 40), -1);
      }
    }
    if (c.past == kParkedBeside) {
      cv::rectangle(s.img, cv::Rect(215, 400, 170, 10), cv::Scalar::all(0), -1);
      for (const int x : {85, 395}) {
        cv::rectangle(s.img, cv::Rect(x, 330, 120, 150), cv::Scalar(150, 60, 40), -1);
      }
    }
    if (c.past == kCurb || c.past == kCurbWorn) {
      for (int x = 80; x < 600; x += 30) {
        const int gap = c.past == kCurb ? 6 : 20;
        cv::rectangle(s.img, cv::Rect(x, 414, gap, 16), cv::Scalar::all(126), -1);
      }
      cv::rectangle(s.img, cv::Rect(0, 432, 600, 20), cv::Scalar::all(150), -1);
      cv::rectangle(s.img, cv::Rect(0, 452, 600, 2), cv::Scalar::all(235), -1);
    }
    if (c.past == kCar) {
      cv::rectangle(s.img, cv::Rect(205, 440, 190, 160), cv::Scalar(150, 60, 40), -1);
    }
    if (c.past == kEdge) {
      cv::rectangle(s.img, cv::Rect(380, 170 + static_cast<int>(3.4 * kPpm), 140, 2),
                    cv::Scalar::all(235), -1);
    }
    const SlotDetector det(opt());
    const auto d = det.detect(s.img, frame);
    const auto back = det.measure_back(s.img, frame, d, a, b, axis, SlotType::kPerpendicular);
    ASSERT_EQ(back.has_value(), c.want.has_value()) << c.what;
    if (c.want) {
      EXPECT_NEAR(*back, *c.want, 0.03) << c.what;
    }
  }
}

// An angled bay's back is as far across its entrance line as a perpendicular bay's (detect()
// places it so): a base line 5.2 m across the entrance of 45-degree bays, past 1.4 times the
// nominal depth along the slant (passenger lot 234 of the camera-parking seeds).
TEST_F(SyntheticSlots, BackOfAnAngledBayReadFromInside) {
  const double t = M_PI / 4;
  const Vector2d split(std::cos(t), std::sin(t));
  Scene s = floor_scene(31);
  bay_row(s, {20, 170}, {1, 0}, {0, 1}, 3, 2.2, 5.2, 45, true);
  const Vector2d a(20 + 2.2 * kPpm, 170), b(20 + 4.4 * kPpm, 170);
  const SlotDetector det(opt());
  const auto d = det.detect(s.img, frame);
  const auto back = det.measure_back(s.img, frame, d, a, b, split, SlotType::kAngled);
  ASSERT_TRUE(back.has_value());
  EXPECT_NEAR(*back, 5.2, 0.03);
}

// From inside a bay whose axis the looks from the aisle had 3 degrees off: its row's lines give
// the axis. A bay planned 8 degrees off is beyond the 6 degrees read.
TEST_F(SyntheticSlots, AxisOfAKnownBayReadFromItsRowsLines) {
  const double tilt = 3.0 * M_PI / 180.0;
  const Vector2d along(std::cos(tilt), std::sin(tilt)), into(-std::sin(tilt), std::cos(tilt));
  Scene s = floor_scene(31);
  bay_row(s, {75, 170}, along, into, 3, 2.5, 4.5, 90, false);
  const SlotDetector det(opt());
  const auto d = det.detect(s.img, frame);
  // The middle bay as planned: entrance points right, axis straight down the image.
  const Vector2d a = Vector2d(75, 170) + 2.5 * kPpm * along, b = a + 2.5 * kPpm * along;
  auto planned = [&](double off_deg) {
    const double t = off_deg * M_PI / 180.0 + tilt;
    const Vector2d ax(-std::sin(t), std::cos(t));
    std::array<Vector2d, 4> c;
    const Vector2d px[4] = {a, b, b + 4.5 * kPpm * ax, a + 4.5 * kPpm * ax};
    for (int i = 0; i < 4; ++i) c[i] = frame.to_vehicle(px[i]);
    return c;
  };
  const Vector2d truth_m = frame.to_vehicle(a + into) - frame.to_vehicle(a);
  for (const double off : {-3.0, 0.0, 3.0}) {
    const auto axis = det.measure_axis(frame, d, planned(off), SlotType::kPerpendicular);
    ASSERT_TRUE(axis.has_value()) << off;
    const double err = std::acos(std::clamp(axis->dot(truth_m.normalized()), -1.0, 1.0));
    EXPECT_LT(err * 180.0 / M_PI, 0.3) << off;
  }
  EXPECT_FALSE(det.measure_axis(frame, d, planned(8.0), SlotType::kPerpendicular));
  // A lone line will do when it is the bay's own and as long as the bay (its other line hidden
  // by a pillar beside it: passenger lot 235), not when short or a neighbour's.
  struct Lone {
    Vector2d from;
    double len_m;
    bool read;
  };
  for (const Lone& l :
       {Lone{a, 4.5, true}, Lone{a, 2.5, false}, Lone{a - 2.5 * kPpm * along, 4.5, false}}) {
    Scene lone = floor_scene(31);
    paint(lone.img, l.from, l.from + l.len_m * kPpm * into);
    const auto dl = det.detect(lone.img, frame);
    const auto axis = det.measure_axis(frame, dl, planned(3.0), SlotType::kPerpendicular);
    ASSERT_EQ(axis.has_value(), l.read) << l.len_m << " m from x " << l.from.x();
    if (axis) {
      const double err = std::acos(std::clamp(axis->dot(truth_m.normalized()), -1.0, 1.0));
      EXPECT_LT(err * 180.0 / M_PI, 0.3);
    }
  }
  // The bay's own lines cut by the car's mask into pieces 1.2 m long, each too short alone: a
  // line's pieces are fitted as one (ride-on lot 232, where the car stood 2.1 degrees off).
  Scene cut = floor_scene(31);
  for (const Vector2d& p : {a, b}) {
    paint(cut.img, p, p + 1.2 * kPpm * into);
    paint(cut.img, p + 3.3 * kPpm * into, p + 4.5 * kPpm * into);
  }
  const auto dc = det.detect(cut.img, frame);
  const auto axis = det.measure_axis(frame, dc, planned(3.0), SlotType::kPerpendicular);
  ASSERT_TRUE(axis.has_value());
  const double err = std::acos(std::clamp(axis->dot(truth_m.normalized()), -1.0, 1.0));
  EXPECT_LT(err * 180.0 / M_PI, 0.3);
}

// Two perpendicular bays whose separating lines were cut short (2.8 m, no base line) and whose
// middle line is worn to patches: the outer lines' ends are 5.2 m apart, a parallel bay's
// length, but the paint across the middle makes it no parallel bay (worn ride-on lots 245, 394).
TEST_F(SyntheticSlots, WornLineAcrossTheMiddleIsNoParallelBay) {
  Scene s = floor_scene(12);
  const double x0 = 20, y0 = 60, bw = 2.6 * kPpm, len = 2.8 * kPpm;
  paint(s.img, {x0 - 36, y0}, {x0 + 2 * bw + 36, y0});
  for (const double x : {x0, x0 + 2 * bw}) paint(s.img, {x, y0}, {x, y0 + len});
  for (double y = y0 + 12; y + 8 <= y0 + len; y += 16) {
    cv::rectangle(s.img, cv::Rect(static_cast<int>(x0 + bw) - 4, static_cast<int>(y), 9, 8),
                  cv::Scalar::all(215), cv::FILLED);
  }
  SlotDetectorOptions o = opt();
  o.vehicle_mask = cv::Rect(250, 300, 100, 240);  // clear of the row
  const auto d = SlotDetector(o).detect(s.img, frame);
  for (const auto& sl : d.slots) {
    EXPECT_NE(sl.type, SlotType::kParallel)
        << "a parallel bay " << (sl.corners[1] - sl.corners[0]).norm() / kPpm << " m long";
  }
  SlotDetectorOptions off = o;
  off.parallel_middle_paint = 0;
  bool without = false;
  for (const auto& sl : SlotDetector(off).detect(s.img, frame).slots) {
    without = without || sl.type == SlotType::kParallel;
  }
  EXPECT_TRUE(without) << "the test no longer builds the case it guards";
  // The same outer lines with the floor between them empty: a parallel bay.
  Scene e = floor_scene(12);
  paint(e.img, {x0 - 36, y0}, {x0 + 2 * bw + 36, y0});
  for (const double x : {x0, x0 + 2 * bw}) paint(e.img, {x, y0}, {x, y0 + 2.4 * kPpm});
  bool parallel = false;
  for (const auto& sl : SlotDetector(o).detect(e.img, frame).slots) {
    parallel = parallel || sl.type == SlotType::kParallel;
  }
  EXPECT_TRUE(parallel);
}

TEST_F(SyntheticSlots, OccupiedBayIsNeverReportedEmpty) {
  Scene s = floor_scene(6);
  bay_row(s, {200, 40}, {0, 1}, {-1, 0}, 3, 2.6, 2.9, 90, true);
  // A car in the middle bay: dark body, bright windows, wheels.
  const cv::Rect car(200 - 165, 40 + 156 + 14, 150, 128);
  cv::rectangle(s.img, car, cv::Scalar(40, 40, 120), cv::FILLED);
  cv::rectangle(s.img, cv::Rect(car.x + 20, car.y + 15, 110, 40), cv::Scalar(200, 200, 210),
                cv::FILLED);
  cv::rectangle(s.img, cv::Rect(car.x + 30, car.y + 75, 90, 35), cv::Scalar(190, 190, 200),
                cv::FILLED);
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  int empty_middle = 0, empty_others = 0;
  for (const auto& sl : d.slots) {
    const double cy = 0.5 * (sl.corners[0].y() + sl.corners[1].y());
    const bool middle = std::abs(cy - (40 + 1.5 * 156)) < 30;
    if (!sl.occupied) (middle ? empty_middle : empty_others)++;
  }
  EXPECT_EQ(empty_middle, 0);
  EXPECT_GE(empty_others, 1);  // the free neighbours are still reported free
}

// In shade on dark pavers (BGR 48, 54, 67) a grey car reads 74, 71, 69: within 30 grey levels
// of the floor on every channel, which is the colour test's least threshold on a bright floor.
// On a floor this dark the threshold scales down with it (held-out ride-on lot 237 of the
// camera-parking seeds, where the car drove for such a bay); the free neighbours stay free.
TEST_F(SyntheticSlots, GreyCarOnADarkFloorIsOccupied) {
  Scene s;
  s.img.create(600, 600, CV_8UC3);
  std::mt19937 rng(8);
  std::normal_distribution<double> nd(0, 2.5);
  for (int y = 0; y < 600; ++y) {
    for (int x = 0; x < 600; ++x) {
      const double n = nd(rng);
      s.img.at<cv::Vec3b>(y, x) =
          cv::Vec3b(cv::saturate_cast<uchar>(48 + n), cv::saturate_cast<uchar>(54 + n),
                    cv::saturate_cast<uchar>(67 + n));
    }
  }
  cv::rectangle(s.img, s.vehicle, cv::Scalar::all(0), cv::FILLED);
  bay_row(s, {200, 40}, {0, 1}, {-1, 0}, 3, 2.6, 2.9, 90, true);
  cv::rectangle(s.img, cv::Rect(200 - 165, 40 + 156 + 14, 150, 128), cv::Scalar(74, 71, 69),
                cv::FILLED);
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  int empty_middle = 0, empty_others = 0, middle = 0;
  for (const auto& sl : d.slots) {
    const double cy = 0.5 * (sl.corners[0].y() + sl.corners[1].y());
    const bool in_middle = std::abs(cy - (40 + 1.5 * 156)) < 30;
    middle += in_middle;
    if (!sl.occupied) (in_middle ? empty_middle : empty_others)++;
  }
  EXPECT_EQ(middle, 1);
  EXPECT_EQ(empty_middle, 0);
  EXPECT_EQ(empty_others, 2);
}

// A parallel bay without a base line whose floor ends at a gutter and a verge 2.1 m in, short
// of the nominal 2.4 m (PS2.0 20160725-7-158, 20160816-2-22): the band across its back is not
// something in it, so the bay is empty and ends where the floor does. A band starting at 1.2 m,
// too soon for a car's width, or something in the bay before the band, keeps it occupied.
TEST_F(SyntheticSlots, BandAcrossTheBackIsWhereTheBayEndsNotSomethingInIt) {
  auto scene = [](double band_m, bool box) {
    Scene s = floor_scene(31);
    bay_row(s, {420, 40}, {0, 1}, {1, 0}, 1, 6.0, 2.4, 90, false);
    const int x0 = 420 + static_cast<int>(band_m * kPpm);
    // The curb's shadowed face, its top, then grass.
    cv::rectangle(s.img, cv::Rect(x0, 0, 12, 600), cv::Scalar::all(35), cv::FILLED);
    cv::rectangle(s.img, cv::Rect(x0 + 12, 0, 9, 600), cv::Scalar::all(190), cv::FILLED);
    cv::rectangle(s.img, cv::Rect(x0 + 21, 0, 600, 600), cv::Scalar(60, 115, 70), cv::FILLED);
    if (box) {
      cv::rectangle(s.img, cv::Rect(420 + 60, 200, 60, 80), cv::Scalar(40, 40, 120), cv::FILLED);
    }
    return s;
  };
  const Scene s = scene(2.1, false);
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  expect_found(s, d, "band_at_back");
  ASSERT_EQ(d.slots.size(), 1u);
  EXPECT_FALSE(d.slots[0].occupied);
  EXPECT_TRUE(d.slots[0].depth_measured);
  EXPECT_NEAR(d.slots[0].depth_m, 2.1, 0.05);
  for (const auto& [band, box] : {std::pair{1.2, false}, std::pair{2.1, true}}) {
    const Scene t = scene(band, box);
    for (const auto& sl : SlotDetector(opt()).detect(t.img, frame).slots) {
      EXPECT_TRUE(sl.occupied) << "band at " << band << " m, box " << box;
    }
  }
}

// A lone parallel bay 2 degrees off square whose lower separating line is read just short of
// a faint painted entrance stub: squaring the bay to its upper end would move that end past the
// stub (PS2.0 20160816-2-22); it stops on the stub.
TEST_F(SyntheticSlots, ShortEndOfALoneBayStopsOnTheEntranceLineItMeets) {
  Scene s = floor_scene(32);
  const Vector2d top(406, 100), bottom(420, 100 + 5.8 * kPpm);
  paint(s.img, top, top + Vector2d(2.0 * kPpm, 0));
  paint(s.img, bottom + Vector2d(6, 0), bottom + Vector2d(2.0 * kPpm, 0));
  // The stub is faint (in a camera seam's blur): no junction is made with it.
  cv::line(s.img, P(bottom - Vector2d(0, 1.5 * kPpm)), P(bottom + Vector2d(0, 0.8 * kPpm)),
           cv::Scalar::all(150), 9, cv::LINE_AA);
  s.entrances.push_back({top, bottom});
  expect_found(s, SlotDetector(opt()).detect(s.img, frame), "lone_stops_on_stub");
}

// Oil stains (soft dark blobs 0.35 m across) in the middle bay of a row: flat marks, so the bay
// is empty. A car whose body is just off the floor's colour, with four dark tyres as compact as
// the stains, is occupied; so is a stain larger than 1.2 m.
TEST_F(SyntheticSlots, StainsLeaveABayEmptyButTyresAndLargeBlobsDoNot) {
  const int y0 = 40 + 156;  // the middle bay: y 196..352, x 26..200
  auto darken = [](Scene& s, const std::vector<cv::Point>& at, int r) {
    cv::Mat m(s.img.size(), CV_32F, cv::Scalar(0));
    for (const auto& p : at) cv::circle(m, p, r, cv::Scalar(1.0), cv::FILLED, cv::LINE_AA);
    cv::GaussianBlur(m, m, cv::Size(0, 0), 3.0);
    for (int y = 0; y < s.img.rows; ++y) {
      for (int x = 0; x < s.img.cols; ++x) {
        const float k = 1.0f - 0.6f * m.at<float>(y, x);
        cv::Vec3b& c = s.img.at<cv::Vec3b>(y, x);
        for (int ch = 0; ch < 3; ++ch) c[ch] = cv::saturate_cast<uchar>(c[ch] * k);
      }
    }
  };
  Scene stains = floor_scene(33);
  bay_row(stains, {200, 40}, {0, 1}, {-1, 0}, 3, 2.6, 2.9, 90, true);
  darken(stains, {{170, 230}, {140, 300}, {120, 240}, {165, 330}, {90, 280}, {60, 320}}, 11);
  EXPECT_EQ(middle_empty(stains), 1);
  SlotDetectorOptions off = opt();
  off.stain_max_m = 0;
  EXPECT_EQ(middle_empty(stains, off), 0)
      << "the stains no longer make the bay read occupied without the rule";

  Scene car = floor_scene(34);
  bay_row(car, {200, 40}, {0, 1}, {-1, 0}, 3, 2.6, 2.9, 90, true);
  cv::rectangle(car.img, cv::Rect(40, y0 + 28, 145, 100), cv::Scalar::all(138), cv::FILLED);
  for (const cv::Point p : {cv::Point(50, y0 + 30), cv::Point(135, y0 + 30),
                            cv::Point(50, y0 + 108), cv::Point(135, y0 + 108)}) {
    cv::rectangle(car.img, cv::Rect(p.x, p.y, 40, 18), cv::Scalar::all(25), cv::FILLED);
  }
  EXPECT_EQ(middle_empty(car), 0);

  Scene large = floor_scene(35);
  bay_row(large, {200, 40}, {0, 1}, {-1, 0}, 3, 2.6, 2.9, 90, true);
  darken(large, {{130, 270}}, 45);
  EXPECT_EQ(middle_empty(large), 0);
}

// A car 40 grey levels over the floor, and a glare patch on the floor just in front of its
// bay's entrance: the patch is no part of the floor the car is compared with, so the bay is
// occupied (with the patch in, the floor's spread let the car pass as floor).
TEST_F(SyntheticSlots, GlareInFrontOfTheEntranceDoesNotHideACar) {
  const int y0 = 40 + 156;  // the middle bay: y 196..352, x 26..200
  Scene s = floor_scene(36);
  bay_row(s, {200, 40}, {0, 1}, {-1, 0}, 3, 2.6, 2.9, 90, true);
  cv::rectangle(s.img, cv::Rect(40, y0 + 28, 145, 100), cv::Scalar::all(156), cv::FILLED);
  cv::rectangle(s.img, cv::Rect(214, y0 + 60, 20, 20), cv::Scalar::all(235), cv::FILLED);
  EXPECT_EQ(middle_empty(s), 0);
}

TEST_F(SyntheticSlots, EmptyFloorGivesNothing) {
  Scene s = floor_scene(7);
  paint(s.img, {100, 50}, {100, 550});  // a lone lane line
  const auto d = SlotDetector(opt()).detect(s.img, frame);
  EXPECT_TRUE(d.slots.empty());
}

TEST(SlotEval, Ps2RuleCountsBothEntrancePointsInEitherOrder) {
  SlotLabels gt, pred;
  gt.points = {{100, 100}, {100, 250}, {100, 400}};
  gt.entrances = {{gt.points[0], gt.points[1]}, {gt.points[1], gt.points[2]}};
  gt.occupied = {false, true};
  gt.occupancy_known = true;
  pred.points = {{105, 104}, {100, 262}, {300, 300}};
  pred.entrances = {{pred.points[1], pred.points[0]}, {pred.points[1], {100, 395}}};
  pred.occupied = {false, false};
  const auto c = evaluate_slots(pred, gt);
  EXPECT_EQ(c.point_tp, 1);  // 12 px is outside the 10 px rule
  EXPECT_EQ(c.slot_tp, 0);
  // The right point's localization: (5, 4) px at 60 px/m.
  EXPECT_NEAR(c.point_error_mean(), std::hypot(5.0, 4.0) / 60.0, 1e-12);
  EXPECT_NEAR(c.point_offset_sum.x(), 5.0 / 60.0, 1e-12);
  EXPECT_NEAR(c.point_offset_sum.y(), 4.0 / 60.0, 1e-12);
  ASSERT_EQ(c.matched_points.size(), 1u);
  EXPECT_EQ(c.matched_points[0][1], gt.points[0]);
  pred.entrances[0][0] = {100, 255};
  pred.entrances[1][0] = {100, 255};
  const auto c2 = evaluate_slots(pred, gt);
  EXPECT_EQ(c2.slot_tp, 2);
  EXPECT_EQ(c2.occupied_reported_empty, 1);
}

// PS2.0's labels do not say which bays are occupied: occupancy is then not judged (it was
// counted as "empty" before, so every occupied bay found read as a mistake).
TEST(SlotEval, LabelsWithoutOccupancyAreNotJudgedOnIt) {
  const auto gt =
      labels_from_json(nlohmann::json::parse(R"({"marking_points": [[100, 100], [100, 250]],
                                "slots": [{"points": [0, 1]}]})"),
                       "gt.json");
  EXPECT_FALSE(gt.occupancy_known);
  SlotLabels pred;
  pred.entrances = {{Vector2d(100, 100), Vector2d(100, 250)}};
  pred.occupied = {true};
  const auto c = evaluate_slots(pred, gt);
  EXPECT_EQ(c.slot_tp, 1);
  EXPECT_EQ(c.empty_reported_occupied, 0);
  EXPECT_EQ(c.occupancy_unknown, 1);
  const auto known =
      labels_from_json(nlohmann::json::parse(R"({"marking_points": [[100, 100], [100, 250]],
                                "slots": [{"points": [0, 1], "occupied": false}]})"),
                       "gt.json");
  EXPECT_TRUE(known.occupancy_known);
  EXPECT_EQ(evaluate_slots(pred, known).empty_reported_occupied, 1);
}

// Malformed slots are one error naming the file, never a read past the data (fuzz_slot_labels
// found an entrance of one point read as two).
TEST(SlotEval, MalformedSlotsAreAnErrorNamingTheFile) {
  for (const char* text :
       {R"({"marking_points": [], "slots": [{"entrance": [[300, 198]]}]})",
        R"({"marking_points": [], "slots": [{"entrance": [[300, 198], [300]]}]})",
        R"({"marking_points": [[1, 2]], "slots": [{"points": [0]}]})",
        R"({"marking_points": [[1, 2]], "slots": [{"points": [0, 3]}]})",
        R"({"marking_points": [["a", 2]], "slots": []})"}) {
    try {
      labels_from_json(nlohmann::json::parse(text), "bad.json");
      ADD_FAILURE() << "accepted: " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos) << e.what();
    }
  }
}

// Ignored labels (bays the image does not show): neither ground truth nor, when a prediction
// matches one, a false detection; the bays that count are matched first.
TEST(SlotEval, IgnoredLabelsAreNeitherMissedNorFalse) {
  SlotLabels gt, pred;
  gt.points = {{100, 100}, {100, 250}, {100, 400}, {100, 550}};
  gt.entrances = {
      {gt.points[0], gt.points[1]}, {gt.points[1], gt.points[2]}, {gt.points[2], gt.points[3]}};
  gt.occupied = {false, true, false};
  gt.occupancy_known = true;
  gt.ignored = {false, true, true};
  gt.point_ignored = {false, false, false, true};
  // The first bay, the (occupied, ignored) second one reported empty, and a bay that is none.
  pred.points = {{100, 102}, {100, 252}, {100, 398}, {300, 300}};
  pred.entrances = {{pred.points[0], pred.points[1]},
                    {pred.points[1], pred.points[2]},
                    {pred.points[3], {300, 450}}};
  pred.occupied = {false, false, false};
  const auto c = evaluate_slots(pred, gt);
  EXPECT_EQ(c.slot_gt, 1);
  EXPECT_EQ(c.slot_tp, 1);
  EXPECT_EQ(c.slot_pred, 2);  // the ignored bay's match is not counted
  EXPECT_EQ(c.slot_ignored, 1);
  EXPECT_EQ(c.false_slots, std::vector<int>{2});
  EXPECT_TRUE(c.missed_slots.empty());      // the third bay is ignored, so not missed
  EXPECT_EQ(c.occupied_reported_empty, 1);  // occupancy counts on ignored bays too
  EXPECT_EQ(c.point_gt, 3);
  EXPECT_EQ(c.point_tp, 3);
  EXPECT_EQ(c.point_pred, 4);
  // Without the flags the same predictions miss the third bay.
  gt.ignored.clear();
  gt.point_ignored.clear();
  const auto all = evaluate_slots(pred, gt);
  EXPECT_EQ(all.slot_gt, 3);
  EXPECT_EQ(all.slot_tp, 2);
  EXPECT_EQ(all.missed_slots, std::vector<int>{2});
}

TEST(Templates, SaveLoadRoundTripAndShippedDatabaseIsCurrent) {
  const auto db = TemplateDatabase::generate();
  ASSERT_GT(db.templates().size(), 100u);
  const auto dir = std::filesystem::temp_directory_path() / "valet_templates_test";
  std::filesystem::remove_all(dir);
  db.save(dir);
  const auto back = TemplateDatabase::load(dir);
  ASSERT_EQ(back.templates().size(), db.templates().size());
  for (size_t i = 0; i < db.templates().size(); ++i) {
    EXPECT_EQ(back.templates()[i].spec.name(), db.templates()[i].spec.name());
    EXPECT_LT(cv::norm(back.templates()[i].image, db.templates()[i].image, cv::NORM_INF),
              1.0 / 255 + 1e-6);
  }
  const auto shipped = TemplateDatabase::load(std::string(VALET_SOURCE_DIR) + "/data/templates");
  ASSERT_EQ(shipped.templates().size(), db.templates().size())
      << "data/templates is stale: run `valet detect templates --out data/templates`";
  // A bad stub length is an error naming the index; an index without the field is full depth.
  const auto index = dir / "index.json";
  nlohmann::json doc;
  std::ifstream(index) >> doc;
  for (const nlohmann::json& bad : {nlohmann::json(-1.0), nlohmann::json("x")}) {
    nlohmann::json d = doc;
    d["templates"][0]["split_m"] = bad;
    std::ofstream(index) << d.dump();
    try {
      TemplateDatabase::load(dir);
      ADD_FAILURE() << "split_m " << bad.dump() << " accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find("index.json"), std::string::npos) << e.what();
    }
  }
  for (auto& t : doc["templates"]) t.erase("split_m");
  std::ofstream(index) << doc.dump();
  const auto full_depth = TemplateDatabase::load(dir);
  for (const auto& t : full_depth.templates()) EXPECT_EQ(t.spec.split_m, 0.0);
  std::filesystem::remove_all(dir);
}

TEST(Templates, NccPrefersTheMatchingShape) {
  TemplateSpec perp;
  perp.family = "perpendicular";
  TemplateSpec angled = perp;
  angled.family = "angled";
  angled.angle_deg = 50;
  const cv::Mat a = render_template(perp), b = render_template(angled);
  const cv::Mat mask(a.size(), CV_8U, cv::Scalar(255));
  EXPECT_NEAR(masked_ncc(a, mask, a), 1.0, 1e-9);
  EXPECT_LT(masked_ncc(a, mask, b), 0.8);
}

TEST(Templates, ShortSeparatingMarksMatchTheStubTemplates) {
  // T marks: an entrance line and 0.8 m of each separating line, nothing deeper.
  const TemplateDatabase db = TemplateDatabase::generate();
  TemplateSpec marks;
  marks.family = "perpendicular";
  marks.base_line = false;
  marks.split_m = 0.8;
  const cv::Mat target = render_template(marks);
  const cv::Mat mask(target.size(), CV_8U, cv::Scalar(255));
  const auto m = db.best_match(target, mask, {"perpendicular", "angled"}, 90, 15);
  ASSERT_GE(m.index, 0);
  EXPECT_EQ(db.templates()[m.index].spec.split_m, kStubM);
  EXPECT_GT(m.score, 0.85);
  double best_full = -1;
  for (const auto& t : db.templates()) {
    if (t.spec.split_m == 0 && t.spec.family == "perpendicular") {
      best_full = std::max(best_full, masked_ncc(target, mask, t.image));
    }
  }
  EXPECT_LT(best_full, m.score - 0.2);
  // Without stubs (a bay not resting on two junctions of an entrance line): the full ones only.
  const auto full = db.best_match(target, mask, {"perpendicular", "angled"}, 90, 15, false);
  ASSERT_GE(full.index, 0);
  EXPECT_EQ(db.templates()[full.index].spec.split_m, 0.0);
  EXPECT_LT(full.score, m.score - 0.2);
}

TEST(Templates, BestMatchScoresAsMaskedNcc) {
  // best_match computes the target's statistics once; its score must be masked_ncc's.
  const TemplateDatabase db = TemplateDatabase::generate();
  TemplateSpec spec;
  spec.family = "perpendicular";
  spec.base_line = false;
  cv::Mat target = render_template(spec);
  cv::Mat noise(target.size(), CV_32F);
  cv::randn(noise, 0, 0.1);
  target += noise;
  cv::Mat mask(target.size(), CV_8U, cv::Scalar(255));
  mask(cv::Rect(0, 20, 32, 12)).setTo(0);  // the far part outside the image
  const auto m = db.best_match(target, mask, {"perpendicular", "angled"}, 90, 15);
  ASSERT_GE(m.index, 0);
  EXPECT_NEAR(m.score, masked_ncc(target, mask, db.templates()[m.index].image), 1e-6);
  double best = -1;
  for (const auto& t : db.templates()) {
    const bool considered = (t.spec.family == "perpendicular" || t.spec.family == "angled") &&
                            std::abs(t.spec.angle_deg - 90) <= 15;
    if (considered) best = std::max(best, masked_ncc(target, mask, t.image));
  }
  EXPECT_NEAR(m.score, best, 1e-6);
}

}  // namespace
}  // namespace valet::perception
