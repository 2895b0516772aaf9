#pragma once
// Slot JSON (the detector's output) and the PS2.0 evaluation rule: a predicted marking point is
// right within 10 px of a labelled one at 60 px/m (scaled with the resolution), a slot when both
// its entrance points are (in either order). Matching is one-to-one, closest pairs first.
#include <Eigen/Core>
#include <array>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "valet/perception/avm_frame.h"
#include "valet/perception/slots.h"

namespace valet::perception {

// {"marking_points": [[x, y], ...], "slots": [{"entrance": [[x, y], [x, y]], "corners": [...],
//  "corners_m": [...], "type": "...", "occupied": false, "score": 0.0, ...}], "px_per_m": ...}
nlohmann::json slots_to_json(const SlotDetection& det, const AvmFrame& frame);

// The labels of one image, whatever the source: our own output, PS2.0-style labels
// (marking_points + slots with "points" indices), or a projection of simulator ground truth.
struct SlotLabels {
  std::vector<Eigen::Vector2d> points;
  std::vector<std::array<Eigen::Vector2d, 2>> entrances;
  std::vector<bool> occupied;  // per entrance; false when unknown
  // Whether the labels say which bays are occupied (PS2.0's do not): else occupancy is not
  // judged.
  bool occupancy_known = false;
  // "Don't care" labels (a bay or point the image does not show, see surround/visibility.h):
  // not counted as ground truth, and a prediction matching one is counted neither right nor
  // false. Per entrance / per point; empty: none ignored.
  std::vector<bool> ignored;
  std::vector<bool> point_ignored;
  double px_per_m = 60.0;
};
// Reads either format; throws InputError naming the file on bad content.
SlotLabels read_slot_labels(const std::filesystem::path& path);
SlotLabels labels_from_json(const nlohmann::json& j, const std::string& source);

struct SlotEvalCounts {
  int point_tp = 0, point_pred = 0, point_gt = 0;
  int slot_tp = 0, slot_pred = 0, slot_gt = 0;
  int slot_ignored = 0;   // predictions matching an ignored bay (in neither count)
  int point_ignored = 0;  // predicted points matching an ignored point
  // Occupancy is judged on every matched bay, ignored ones included.
  int occupied_reported_empty = 0;  // GT occupied bays matched by a prediction marked empty
  int empty_reported_occupied = 0;  // GT empty bays matched by a prediction marked occupied
  int occupancy_unknown = 0;        // matched bays whose labels do not say (not judged)
  // Localization of the right marking points, metres (pixels over the label's px_per_m):
  // sum of distances, of squared distances, and of offsets (prediction - label, AVM axes).
  double point_err_sum = 0, point_err_sq = 0;
  Eigen::Vector2d point_offset_sum = Eigen::Vector2d::Zero();
  double point_error_mean() const { return point_tp ? point_err_sum / point_tp : 0.0; }
  double point_error_rms() const { return point_tp ? std::sqrt(point_err_sq / point_tp) : 0.0; }
  // Per image only (add() does not merge them): which labels went unmatched, for diagnosis.
  std::vector<int> missed_slots;  // indices into gt.entrances (ignored ones not listed)
  std::vector<int> false_slots;   // indices into pred.entrances
  std::vector<int> occupied_empty_slots;  // pred.entrances of empty bays marked occupied
  std::vector<std::array<Eigen::Vector2d, 2>> matched_points;  // {prediction, label}, px
  void add(const SlotEvalCounts& o);
  double point_precision() const { return point_pred ? double(point_tp) / point_pred : 1.0; }
  double point_recall() const { return point_gt ? double(point_tp) / point_gt : 1.0; }
  double slot_precision() const { return slot_pred ? double(slot_tp) / slot_pred : 1.0; }
  double slot_recall() const { return slot_gt ? double(slot_tp) / slot_gt : 1.0; }
};

// pred.occupied (per predicted entrance, may be empty) feeds the occupancy counts.
SlotEvalCounts evaluate_slots(const SlotLabels& pred, const SlotLabels& gt,
                              double tolerance_px_at_60 = 10.0);

}  // namespace valet::perception
