#include "valet/common/progress.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <string>

namespace valet {
namespace {

int count_lines(const std::string& s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

// Off a terminal (as under ctest) progress is plain lines: about one per 10 %, the last one once.
TEST(Progress, PlainLinesAboutEveryTenPercentAndNoDuplicateLastLine) {
  testing::internal::CaptureStderr();
  {
    Progress p("work", 100);
    for (int i = 0; i < 100; ++i) p.tick();
    p.done();
  }
  const std::string out = testing::internal::GetCapturedStderr();
  EXPECT_EQ(count_lines(out), 11) << out;  // 0 %, 10 %, ..., 100 %
  EXPECT_NE(out.find("work: 100/100 (100%)"), std::string::npos) << out;
  EXPECT_EQ(out.find("100/100"), out.rfind("100/100")) << out;
}

TEST(Progress, StoppedEarlyStillReportsWhereItStopped) {
  testing::internal::CaptureStderr();
  { Progress p("early", 10); p.tick(3); }
  const std::string out = testing::internal::GetCapturedStderr();
  EXPECT_NE(out.find("early: 3/10"), std::string::npos) << out;
}

TEST(Progress, DisabledPrintsNothing) {
  Progress::set_enabled(false);
  testing::internal::CaptureStderr();
  { Progress p("quiet", 10); p.tick(10); }
  EXPECT_TRUE(testing::internal::GetCapturedStderr().empty());
  Progress::set_enabled(true);
}

}  // namespace
}  // namespace valet
