#pragma once
// Parking-slot detection on an AVM image: ROI -> line filter -> line segments -> marking points
// (where a separating line meets an entrance line) -> slot hypotheses from neighbouring pairs
// of separating lines at a plausible spacing -> confirmation by template matching -> occupancy.
#include <Eigen/Core>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/perception/avm_frame.h"
#include "valet/perception/line_filter.h"
#include "valet/perception/lines.h"
#include "valet/perception/templates.h"

namespace valet::perception {

enum class SlotType { kPerpendicular, kParallel, kAngled };
const char* slot_type_name(SlotType t);
std::optional<SlotType> slot_type_from_name(const std::string& s);

struct MarkingPoint {
  Eigen::Vector2d px;             // AVM pixels
  Eigen::Vector2d split_dir;      // unit, along the separating line into the slot
  Eigen::Vector2d entrance_dir;   // unit, along the entrance line (arbitrary sign)
  bool has_entrance_line = true;  // false: inferred from the separating line's end alone
  // A painted entrance line ends at it where the image stops (the vehicle mask, PS2.0's black
  // box): the junction is hidden, not missing.
  bool hidden_junction = false;
  // From two line ends paired on looser terms (directions or end contrasts further apart):
  // its bays need a clearer template match.
  bool relaxed = false;
  int split = -1, entrance = -1;  // segment indices
};

struct Slot {
  // Entrance-left, entrance-right (as seen driving in), back-right, back-left, AVM pixels.
  std::array<Eigen::Vector2d, 4> corners;
  std::array<Eigen::Vector2d, 4> corners_m;  // the same in the vehicle frame, metres
  std::array<int, 2> points{-1, -1};         // indices into marking_points
  SlotType type = SlotType::kPerpendicular;
  bool occupied = false;
  bool base_line = false;  // a painted base line was seen (otherwise inferred)
  // The back was seen: a base line, or both separating lines ending at one depth. Otherwise
  // depth_m is the nominal depth of the options (a parking manoeuvre should look again).
  bool depth_measured = false;
  double score = 0;        // template-matching score, [0, 1]
  std::string template_name;
  bool stub = false;  // the best template is a stub one: only short separating marks were seen
  double width_m = 0, depth_m = 0, angle_deg = 90;  // angle between entrance and split lines
  // Not detected in this frame but carried from earlier ones (SlotTracker).
  bool tracked = false;
  // With SlotTracker: the bay's id over the frames (-1: not tracked) and its detections so far.
  int track_id = -1;
  int track_hits = 0;
};

// One slot hypothesis and what became of it (debugging: why a bay was not reported).
struct HypothesisLog {
  Eigen::Vector2d a, b;  // entrance points, px
  SlotType type = SlotType::kPerpendicular;
  double score = 0;
  std::string template_name;
  // "kept", "score", "overlap", "hidden", "double" (two bays), "unlike" (a bay whose
  // separating lines are painted far apart, or both far fainter than its row's)
  std::string outcome;
};

// One row-completion reading (debugging): where the next separating line was looked for, the
// share of paint read along the best line there, and whether that made a line.
struct RowReadLog {
  Eigen::Vector2d predicted;  // expected entrance point, px
  Eigen::Vector2d from;       // the kept bay's point it continues from, px
  double coverage = 0;
  bool found = false;
};

struct SlotDetection {
  std::vector<MarkingPoint> marking_points;
  std::vector<Slot> slots;
  std::vector<LineSegment> lines;         // fitted segments, then the lines row completion read
  std::vector<MarkingPoint> candidates;   // every junction before slot pairing (debugging)
  std::vector<HypothesisLog> hypotheses;  // every slot hypothesis scored (debugging)
  std::vector<RowReadLog> row_reads;      // every row-completion reading (debugging)
  int line_points = 0;
};

struct SlotDetectorOptions {
  // Window and widths are set from the metric values below. The threshold: twice the robust
  // noise level of the response (the line filter's default 1.5 lets more floor texture and
  // glare through; measured on the held-out set and the PS2.0 images, docs/perception.md).
  LineFilterOptions filter{.noise_k = 2.0};
  LineFitOptions fit;
  double line_width_m = 0.15;  // nominal painted line width
  double min_line_width_m = 0.04, max_line_width_m = 0.40;
  double min_segment_m = 0.45;  // shortest separating/entrance line piece
  // Pieces shorter than 1.5 m turned to the direction of the long lines nearest theirs, if
  // within this (worn paint fits a few degrees off; 0: off).
  double line_families_deg = 6.0;
  // The two separating lines of a bay carry paint (contrast times width) within this ratio of
  // each other, and the brighter within it of its row's brightest line, or the fainter lies
  // between two bright lines of its row: not an arrow's bright shaft beside a faint floor
  // joint, nor joints beyond a row's end (0: off).
  double min_paint_ratio = 0.25;
  // Slot spacing along the entrance: perpendicular/angled (measured across the bay) and
  // parallel bays.
  double min_bay_width_m = 1.9, max_bay_width_m = 3.6;
  double min_parallel_length_m = 4.2, max_parallel_length_m = 7.8;
  double perpendicular_depth_m = 5.0, parallel_depth_m = 2.4;  // when no base line is seen
  // Share of paint across a parallel bay's middle that makes it two perpendicular bays whose
  // middle line is worn (0: off).
  double parallel_middle_paint = 0.3;
  double min_split_angle_deg = 30;     // split lines meet the entrance at least this steeply
  double junction_tolerance_m = 0.35;  // split-line end to entrance-line distance
  int scan_step = 2;                   // line filter on every 2nd row/column (speed)
  double min_score = 0.45;             // template score to accept a slot
  bool use_templates = true;
  // Row completion: look on the image for the separating line one bay on from a kept bay.
  bool complete_rows = true;
  // L corners of a row whose separating line shows only as a stub this long (past the
  // entrance line's paint) at a painted entrance line's end (0: off).
  double corner_stub_m = 0.25;
  // Row alignment: an entrance point off the line the rest of its row lies on is moved onto it.
  bool align_rows = true;
  // A lone perpendicular or parallel bay (no neighbour sharing a point): an end short of the
  // square line through the other end, by at most this (full-size-lot metres), is moved out to
  // it (0: off).
  double lone_bay_square_m = 0.6;
  // Vehicle footprint in the AVM (px), masked out; empty: none.
  cv::Rect vehicle_mask;
  // The region searched: side strips of this width beside the vehicle mask (0: whole image).
  double roi_strip_m = 0;
  // Occupancy.
  double occupied_edge_density = 0.10;  // fraction of strong-gradient pixels inside the bay
  double occupied_edge_ratio = 2.5;     // ... relative to the floor just outside it
  double occupied_fraction = 0.10;      // share of bay pixels unlike the floor's colour
  double stain_max_m = 1.2;  // ... not counting compact blobs (stains) this wide at most (0: off)
  // Size of the lot relative to a full-size one (scaled_slot_options sets it).
  double lot_scale = 1.0;
};

// The metric options scaled to a vehicle: the defaults are for a full-size lot (PS2.0's); a
// smaller vehicle (the ride-on car) parks in a lot scaled to it, so every size (bays, painted
// lines, tolerances) follows its width against a PS2.0-class car's 1.85 m.
SlotDetectorOptions scaled_slot_options(double vehicle_length_m, double vehicle_width_m,
                                        SlotDetectorOptions base = {});

class SlotDetector {
 public:
  explicit SlotDetector(SlotDetectorOptions opt = {}, const TemplateDatabase* db = nullptr);
  // `image`: BGR or grey AVM image; `frame`: its metric definition.
  SlotDetection detect(const cv::Mat& image, const AvmFrame& frame) const;
  const SlotDetectorOptions& options() const { return opt_; }
  // A second look at a bay found earlier: the back of the bay with entrance corners `a`, `b`
  // (AVM pixels) and unit direction `axis` into it, read on `det`, this detector's detection on
  // `image` (from inside the bay, where its own entrance line is under the car). The distance of
  // the back from the entrance line, across it, in metres: a painted base line across the bay or
  // its row's neighbours, else two or more of the row's separating lines ending in view at one
  // depth, else the foot of a wall across the row; nullopt when none is seen (then the depth is
  // only the nominal one). An angled bay's depth is across its entrance line, as detect()'s.
  std::optional<double> measure_back(const cv::Mat& image, const AvmFrame& frame,
                                     const SlotDetection& det, const Eigen::Vector2d& a,
                                     const Eigen::Vector2d& b, const Eigen::Vector2d& axis,
                                     SlotType type) const;
  // The same for a bay given in the vehicle frame (metres): entrance corners first, then the
  // back corners going round (its axis from the entrance's middle to the back's).
  std::optional<double> measure_back(const cv::Mat& image, const AvmFrame& frame,
                                     const SlotDetection& det,
                                     const std::array<Eigen::Vector2d, 4>& corners_m,
                                     SlotType type) const;
  // From inside the same bay (vehicle frame, as above): the direction its row's separating
  // lines run in, read on `det` — the bay's own two, beside the car, and its neighbours' — as
  // a unit vector in the vehicle frame pointing into the bay. The looks from the aisle see the
  // bay obliquely and from afar; beside it, its lines' direction is good to a fraction of a
  // degree. Long lines only (0.4 of the nominal depth), within 6 degrees of the bay's axis;
  // nullopt unless two or more agree (length-weighted spread within 0.75 degrees) or one of the
  // bay's own two is 0.8 of the nominal depth long.
  std::optional<Eigen::Vector2d> measure_axis(const AvmFrame& frame, const SlotDetection& det,
                                              const std::array<Eigen::Vector2d, 4>& corners_m,
                                              SlotType type) const;

 private:
  SlotDetectorOptions opt_;
  const TemplateDatabase* db_;
  TemplateDatabase own_db_;
};

// The region of interest: everything except the vehicle mask, or the strips beside it.
cv::Mat slot_roi_mask(const cv::Size& size, const cv::Rect& vehicle, double strip_px);

// Draws lines, marking points and slots on a copy of the image.
cv::Mat draw_slots(const cv::Mat& image, const SlotDetection& det);

}  // namespace valet::perception
