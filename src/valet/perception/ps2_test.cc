// Regression floor on the ten real PS2.0 development images: precision and recall of marking
// points and slots must not fall below what the method measured (docs/perception.md) minus a
// margin. The detector runs for real; nothing here knows the answers.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>

#include <opencv2/imgcodecs.hpp>

#include "valet/perception/perturb.h"
#include "valet/perception/slot_eval.h"
#include "valet/perception/slots.h"

namespace valet::perception {
namespace {

// Measured and floors (measured minus about one image's worth), updated with the method.
// Measured 2026-12-15 (fourteenth session): points 1.00 (21/21) / 0.88 (21/24), slots 1.00
// (12/12) / 0.86 (12/14) (twelfth session: points 1.00 (19/19) / 0.79 (19/24), slots 1.00 /
// 0.79; ninth: slots 1.00 / 0.71; second: 1.00 / 0.64).
constexpr double PS2_POINT_PRECISION_FLOOR = 0.90, PS2_POINT_RECALL_FLOOR = 0.80;
constexpr double PS2_SLOT_PRECISION_FLOOR = 0.90, PS2_SLOT_RECALL_FLOOR = 0.78;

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

// Occupancy on the real images, against the project's own by-eye labels
// (data/ps2-dev-occupancy.json; PS2.0's do not say it): a bay found that holds a car (or the own
// car) is never reported empty, and of the empty bays found at least 6 are reported empty
// (measured 2026-12-15, thirteenth session: 2 occupied found, both occupied; 7 of the 9 empty
// found reported empty, 4 at the session's start).
TEST(Ps2Dev, OccupancyAgainstTheProjectsByEyeLabels) {
  const std::filesystem::path dir = std::string(VALET_SHARED_DIR) + "/data/ps2-dev";
  if (!std::filesystem::exists(dir)) GTEST_SKIP() << dir << " not present";
  std::ifstream in(std::string(VALET_SOURCE_DIR) + "/data/ps2-dev-occupancy.json");
  ASSERT_TRUE(in);
  const auto labels = nlohmann::json::parse(in);
  // The by-eye labels per image, occupied and empty bays apart, for the PS2.0 rule of
  // evaluate_slots: its matches then count the bays found of each kind.
  std::map<std::string, std::array<SlotLabels, 2>> by_image;  // [0]: empty, [1]: occupied
  for (const auto& b : labels.at("bays")) {
    const bool occupied = b.at("occupied").get<bool>();
    SlotLabels& l = by_image[b.at("image").get<std::string>()][occupied ? 1 : 0];
    const auto& e = b.at("entrance");
    l.entrances.push_back({Eigen::Vector2d(e[0][0].get<double>(), e[0][1].get<double>()),
                           Eigen::Vector2d(e[1][0].get<double>(), e[1][1].get<double>())});
    l.occupied.push_back(occupied);
    l.occupancy_known = true;
  }
  const SlotDetector det;
  int occupied_found = 0, occupied_reported_empty = 0, empty_found = 0, empty_reported_empty = 0;
  for (const auto& [image, gt] : by_image) {
    const cv::Mat img = cv::imread((dir / (image + ".jpg")).string());
    ASSERT_FALSE(img.empty()) << image;
    AvmFrame f;
    f.width = img.cols;
    f.height = img.rows;
    const SlotLabels pred = labels_from_json(slots_to_json(det.detect(img, f), f), "pred");
    const SlotEvalCounts empty = evaluate_slots(pred, gt[0]),
                         occupied = evaluate_slots(pred, gt[1]);
    empty_found += empty.slot_tp;
    empty_reported_empty += empty.slot_tp - empty.empty_reported_occupied;
    occupied_found += occupied.slot_tp;
    occupied_reported_empty += occupied.occupied_reported_empty;
  }
  RecordProperty("occupied_found", occupied_found);
  RecordProperty("empty_found_reported_empty", empty_reported_empty);
  EXPECT_GE(occupied_found, 1);
  EXPECT_EQ(occupied_reported_empty, 0);
  EXPECT_GE(empty_found, 8);
  EXPECT_GE(empty_reported_empty, 6);
}

// The same images turned (5 to 45 degrees), mirrored, and changed in brightness, gamma,
// noise, blur, contrast and compression (standard_perturbations, the figures of `valet eval
// slots-robustness`): over the 18 perturbed copies of each, precision and recall must hold
// above floors. Measured 2026-12-15: slots 0.980 (195/199) / 0.774 (195/252) with the stub
// templates; 0.980 (191/195) / 0.758 without; the fourteenth session's start 0.978 / 0.702.
constexpr double PS2_PERTURBED_PRECISION_FLOOR = 0.95, PS2_PERTURBED_RECALL_FLOOR = 0.75;

TEST(Ps2Dev, FiguresHoldOnPerturbedCopies) {
  const std::filesystem::path dir = std::string(VALET_SHARED_DIR) + "/data/ps2-dev";
  if (!std::filesystem::exists(dir)) GTEST_SKIP() << dir << " not present";
  std::vector<LabelledImage> images;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() != ".jpg") continue;
    auto json_path = e.path();
    json_path.replace_extension(".json");
    images.push_back(
        {e.path().stem().string(), cv::imread(e.path().string()), read_slot_labels(json_path)});
    ASSERT_FALSE(images.back().image.empty()) << e.path();
  }
  ASSERT_EQ(images.size(), 10u);
  const auto rows = evaluate_robustness(images, SlotDetector(), 60.0, standard_perturbations(), 1);
  ASSERT_EQ(rows.size(), 19u);
  SlotEvalCounts perturbed;
  for (size_t k = 1; k < rows.size(); ++k) perturbed.add(rows[k].counts);
  RecordProperty("perturbed_slot_precision", std::to_string(perturbed.slot_precision()));
  RecordProperty("perturbed_slot_recall", std::to_string(perturbed.slot_recall()));
  EXPECT_GE(perturbed.slot_precision(), PS2_PERTURBED_PRECISION_FLOOR);
  EXPECT_GE(perturbed.slot_recall(), PS2_PERTURBED_RECALL_FLOOR);
  // The unperturbed row is the plain figure of PrecisionRecallFloor.
  EXPECT_GE(rows[0].counts.slot_recall(), PS2_SLOT_RECALL_FLOOR);
}

}  // namespace
}  // namespace valet::perception
