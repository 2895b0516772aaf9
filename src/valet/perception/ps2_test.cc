// Regression floor on the ten real PS2.0 development images: precision and recall of marking
// points and slots must not fall below what the method measured (docs/perception.md) minus a
// margin. The detector runs for real; nothing here knows the answers.
#include <gtest/gtest.h>

#include <filesystem>

#include <opencv2/imgcodecs.hpp>

#include "valet/perception/slot_eval.h"
#include "valet/perception/slots.h"

namespace valet::perception {
namespace {

// Measured and floors (measured minus about one image's worth), updated with the method.
// Measured 2026-12-14 (twelfth session): points 1.00 (19/19) / 0.79 (19/24), slots 1.00 (11/11)
// / 0.79 (11/14) (ninth session: slots 1.00 / 0.71; second session: 1.00 / 0.71, 1.00 / 0.64).
constexpr double PS2_POINT_PRECISION_FLOOR = 0.90, PS2_POINT_RECALL_FLOOR = 0.70;
constexpr double PS2_SLOT_PRECISION_FLOOR = 0.90, PS2_SLOT_RECALL_FLOOR = 0.71;

TEST(Ps2Dev, PrecisionRecallFloor) {
  const std::filesystem::path dir = std::string(VALET_SHARED_DIR) + "/data/ps2-dev";
  if (!std::filesystem::exists(dir)) GTEST_SKIP() << dir << " not present";
  const SlotDetector det;
  SlotEvalCounts total;
  int images = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".jpg") continue;
    const cv::Mat img = cv::imread(e.path().string());
    ASSERT_FALSE(img.empty()) << e.path();
    AvmFrame f;
    f.width = img.cols;
    f.height = img.rows;
    f.px_per_m = 60.0;
    const auto d = det.detect(img, f);
    auto json_path = e.path();
    json_path.replace_extension(".json");
    total.add(
        evaluate_slots(labels_from_json(slots_to_json(d, f), "pred"), read_slot_labels(json_path)));
    ++images;
  }
  ASSERT_EQ(images, 10);
  RecordProperty("point_precision", std::to_string(total.point_precision()));
  RecordProperty("point_recall", std::to_string(total.point_recall()));
  RecordProperty("slot_precision", std::to_string(total.slot_precision()));
  RecordProperty("slot_recall", std::to_string(total.slot_recall()));
  EXPECT_GE(total.point_precision(), PS2_POINT_PRECISION_FLOOR);
  EXPECT_GE(total.point_recall(), PS2_POINT_RECALL_FLOOR);
  EXPECT_GE(total.slot_precision(), PS2_SLOT_PRECISION_FLOOR);
  EXPECT_GE(total.slot_recall(), PS2_SLOT_RECALL_FLOOR);
}

}  // namespace
}  // namespace valet::perception
