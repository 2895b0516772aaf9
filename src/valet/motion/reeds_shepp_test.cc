#include "valet/motion/reeds_shepp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace valet::motion {
namespace {

TEST(ReedsShepp, StraightAheadIsOneStraight) {
  const auto w = reeds_shepp_candidates(SE2(0, 0, 0), SE2(3, 0, 0), 1.0);
  ASSERT_FALSE(w.empty());
  EXPECT_NEAR(w.front().length(), 3.0, 1e-9);
  EXPECT_EQ(w.front().gear_changes(), 0);
}

TEST(ReedsShepp, StraightBehindIsReversing) {
  const auto w = reeds_shepp_candidates(
      SE2(1, 1, 0.3), SE2(1 - 2 * std::cos(0.3), 1 - 2 * std::sin(0.3), 0.3), 1.5);
  ASSERT_FALSE(w.empty());
  EXPECT_NEAR(w.front().length() * 1.5, 2.0, 1e-9);
  const Path p = sample_word(SE2(1, 1, 0.3), w.front(), 1.5, 0.1);
  ASSERT_EQ(p.segments.size(), 1u);
  EXPECT_EQ(p.segments[0].direction, Direction::kReverse);
}

TEST(ReedsShepp, QuarterCircle) {
  // A left quarter turn of radius 2 ends at (2, 2) facing north.
  EXPECT_NEAR(reeds_shepp_distance(SE2(0, 0, 0), SE2(2, 2, M_PI / 2), 2.0), M_PI, 1e-9);
}

TEST(ReedsShepp, SidewaysShiftNeedsGearChanges) {
  // One radius to the left with the same heading: no forward-only path is as short.
  const auto w = reeds_shepp_candidates(SE2(0, 0, 0), SE2(0, 0.5, 0), 1.0);
  ASSERT_FALSE(w.empty());
  EXPECT_GE(w.front().gear_changes(), 1);
}

TEST(ReedsShepp, RandomGoalsAreReachedAndSymmetric) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> pos(-6, 6), ang(-M_PI, M_PI);
  for (int i = 0; i < 2000; ++i) {
    const SE2 a(pos(rng), pos(rng), ang(rng)), b(pos(rng), pos(rng), ang(rng));
    const double r = 0.5 + std::abs(pos(rng)) / 3;
    const auto words = reeds_shepp_candidates(a, b, r);
    ASSERT_FALSE(words.empty()) << i;
    const Path p = sample_word(a, words.front(), r, 0.05);
    EXPECT_NEAR(p.end().x(), b.x(), 1e-6);
    EXPECT_NEAR(p.end().y(), b.y(), 1e-6);
    EXPECT_NEAR(geometry::wrap_angle(p.end().theta() - b.theta()), 0.0, 1e-6);
    EXPECT_NEAR(p.length(), words.front().length() * r, 1e-6);
    // Driving the reversed path backwards is a path from b to a of the same length.
    EXPECT_NEAR(reeds_shepp_distance(b, a, r), p.length(), 1e-6) << i;
    // Never longer than the trivial bound turn-straight-turn.
    EXPECT_LE(p.length(), (b.translation() - a.translation()).norm() + 2 * M_PI * r + 1e-9);
  }
}

TEST(ReedsShepp, VerificationNeverRejectsAWord) {
  // So the unverified fast path (the search heuristic) is exact too.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> pos(-5, 5), ang(-M_PI, M_PI);
  for (int i = 0; i < 20000; ++i) {
    const double x = pos(rng), y = pos(rng), phi = ang(rng);
    EXPECT_EQ(reeds_shepp_words(x, y, phi, true).size(), reeds_shepp_words(x, y, phi, false).size())
        << x << " " << y << " " << phi;
  }
}

}  // namespace
}  // namespace valet::motion
