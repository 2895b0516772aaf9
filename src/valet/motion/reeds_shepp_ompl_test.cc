// Our Reeds-Shepp words against OMPL's independent implementation: equal shortest lengths.
#include <gtest/gtest.h>

#include <ompl/base/spaces/ReedsSheppStateSpace.h>

#include <random>

#include "valet/motion/reeds_shepp.h"

namespace valet::motion {
namespace {

TEST(ReedsSheppOmpl, SameShortestLength) {
  const double r = 1.7;
  ompl::base::ReedsSheppStateSpace space(r);
  ompl::base::State* s1 = space.allocState();
  ompl::base::State* s2 = space.allocState();
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> pos(-8, 8), ang(-M_PI, M_PI);
  int worse = 0;
  for (int i = 0; i < 20000; ++i) {
    const SE2 a(pos(rng), pos(rng), ang(rng)), b(pos(rng), pos(rng), ang(rng));
    auto* x1 = s1->as<ompl::base::ReedsSheppStateSpace::StateType>();
    auto* x2 = s2->as<ompl::base::ReedsSheppStateSpace::StateType>();
    x1->setXY(a.x(), a.y());
    x1->setYaw(a.theta());
    x2->setXY(b.x(), b.y());
    x2->setYaw(b.theta());
    const double ours = reeds_shepp_distance(a, b, r);
    const double theirs = space.distance(s1, s2);
    EXPECT_NEAR(ours, theirs, 1e-6) << i;
    if (ours > theirs + 1e-6) ++worse;
  }
  EXPECT_EQ(worse, 0);
  space.freeState(s1);
  space.freeState(s2);
}

}  // namespace
}  // namespace valet::motion
