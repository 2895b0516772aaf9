#include "valet/perception/slot_eval.h"

#include <algorithm>
#include <fstream>

#include "valet/common/error.h"

namespace valet::perception {
namespace {

nlohmann::json pt(const Eigen::Vector2d& p) { return {p.x(), p.y()}; }

Eigen::Vector2d read_pt(const nlohmann::json& j) {
  if (!j.is_array() || j.size() < 2) throw std::runtime_error("a point is not [x, y]");
  return {j[0].get<double>(), j[1].get<double>()};
}

// One-to-one greedy matching of a to b within tol, closest pairs first; returns b's index
// matched to each a (-1: none).
std::vector<int> match_points(const std::vector<Eigen::Vector2d>& a,
                              const std::vector<Eigen::Vector2d>& b, double tol) {
  struct Pair {
    double d;
    int i, j;
  };
  std::vector<Pair> pairs;
  for (int i = 0; i < static_cast<int>(a.size()); ++i) {
    for (int j = 0; j < static_cast<int>(b.size()); ++j) {
      const double d = (a[i] - b[j]).norm();
      if (d <= tol) pairs.push_back({d, i, j});
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& x, const Pair& y) { return x.d < y.d; });
  std::vector<int> ma(a.size(), -1), mb(b.size(), -1);
  for (const auto& p : pairs) {
    if (ma[p.i] < 0 && mb[p.j] < 0) {
      ma[p.i] = p.j;
      mb[p.j] = p.i;
    }
  }
  return ma;
}

}  // namespace

nlohmann::json slots_to_json(const SlotDetection& det, const AvmFrame& frame) {
  nlohmann::json j;
  j["px_per_m"] = frame.px_per_m;
  j["marking_points"] = nlohmann::json::array();
  for (const auto& m : det.marking_points) j["marking_points"].push_back(pt(m.px));
  j["slots"] = nlohmann::json::array();
  for (const auto& s : det.slots) {
    nlohmann::json o;
    o["entrance"] = {pt(s.corners[0]), pt(s.corners[1])};
    o["corners"] = nlohmann::json::array();
    o["corners_m"] = nlohmann::json::array();
    for (int c = 0; c < 4; ++c) {
      o["corners"].push_back(pt(s.corners[c]));
      o["corners_m"].push_back(pt(s.corners_m[c]));
    }
    o["points"] = {s.points[0], s.points[1]};
    o["type"] = slot_type_name(s.type);
    o["occupied"] = s.occupied;
    o["score"] = s.score;
    o["base_line"] = s.base_line;
    o["depth_measured"] = s.depth_measured;
    o["width_m"] = s.width_m;
    o["depth_m"] = s.depth_m;
    o["angle_deg"] = s.angle_deg;
    o["template"] = s.template_name;
    if (s.track_id >= 0) {
      o["track"] = s.track_id;
      o["detections"] = s.track_hits;
      o["tracked"] = s.tracked;
    }
    j["slots"].push_back(o);
  }
  return j;
}

SlotLabels labels_from_json(const nlohmann::json& j, const std::string& source) {
  SlotLabels l;
  try {
    if (j.contains("px_per_m")) l.px_per_m = j.at("px_per_m").get<double>();
    for (const auto& p : j.at("marking_points")) l.points.push_back(read_pt(p));
    for (const auto& s : j.at("slots")) {
      std::array<Eigen::Vector2d, 2> e;
      if (s.contains("entrance")) {
        e = {read_pt(s.at("entrance").at(0)), read_pt(s.at("entrance").at(1))};
      } else {
        const auto& ids = s.at("points");
        const int a = ids.at(0).get<int>(), b = ids.at(1).get<int>();
        if (a < 0 || b < 0 || a >= static_cast<int>(l.points.size()) ||
            b >= static_cast<int>(l.points.size())) {
          throw std::runtime_error("slot point index out of range");
        }
        e = {l.points[a], l.points[b]};
      }
      l.entrances.push_back(e);
      l.occupied.push_back(s.contains("occupied") && s.at("occupied").get<bool>());
      l.occupancy_known = l.occupancy_known || s.contains("occupied");
    }
  } catch (const std::exception& e) {
    throw InputError(source + ": " + e.what());
  }
  return l;
}

SlotLabels read_slot_labels(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path.string() + ": cannot read");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    throw InputError(path.string() + ": not JSON: " + e.what());
  }
  return labels_from_json(j, path.string());
}

void SlotEvalCounts::add(const SlotEvalCounts& o) {
  point_tp += o.point_tp;
  point_pred += o.point_pred;
  point_gt += o.point_gt;
  slot_tp += o.slot_tp;
  slot_pred += o.slot_pred;
  slot_gt += o.slot_gt;
  slot_ignored += o.slot_ignored;
  point_ignored += o.point_ignored;
  occupied_reported_empty += o.occupied_reported_empty;
  empty_reported_occupied += o.empty_reported_occupied;
  occupancy_unknown += o.occupancy_unknown;
  point_err_sum += o.point_err_sum;
  point_err_sq += o.point_err_sq;
  point_offset_sum += o.point_offset_sum;
}

SlotEvalCounts evaluate_slots(const SlotLabels& pred, const SlotLabels& gt,
                              double tolerance_px_at_60) {
  const double tol = tolerance_px_at_60 * gt.px_per_m / 60.0;
  auto point_ign = [&](int k) {
    return k < static_cast<int>(gt.point_ignored.size()) && gt.point_ignored[k];
  };
  auto slot_ign = [&](size_t k) { return k < gt.ignored.size() && gt.ignored[k]; };
  SlotEvalCounts c;
  c.point_pred = static_cast<int>(pred.points.size());
  for (int k = 0; k < static_cast<int>(gt.points.size()); ++k) c.point_gt += point_ign(k) ? 0 : 1;
  const auto mp = match_points(pred.points, gt.points, tol);
  for (size_t i = 0; i < mp.size(); ++i) {
    const int m = mp[i];
    if (m >= 0 && point_ign(m)) {
      --c.point_pred;
      ++c.point_ignored;
    } else if (m >= 0) {
      ++c.point_tp;
      const Eigen::Vector2d d = (pred.points[i] - gt.points[m]) / gt.px_per_m;
      c.point_err_sum += d.norm();
      c.point_err_sq += d.squaredNorm();
      c.point_offset_sum += d;
      c.matched_points.push_back({pred.points[i], gt.points[m]});
    }
  }
  c.slot_pred = static_cast<int>(pred.entrances.size());
  for (size_t k = 0; k < gt.entrances.size(); ++k) c.slot_gt += slot_ign(k) ? 0 : 1;
  std::vector<char> used(gt.entrances.size(), 0);
  for (size_t i = 0; i < pred.entrances.size(); ++i) {
    const auto& p = pred.entrances[i];
    // A bay that counts first, then an ignored one.
    int hit = -1;
    for (int pass = 0; pass < 2 && hit < 0; ++pass) {
      for (size_t k = 0; k < gt.entrances.size() && hit < 0; ++k) {
        if (used[k] || slot_ign(k) != (pass == 1)) continue;
        const auto& g = gt.entrances[k];
        const bool same = (p[0] - g[0]).norm() <= tol && (p[1] - g[1]).norm() <= tol;
        const bool swapped = (p[0] - g[1]).norm() <= tol && (p[1] - g[0]).norm() <= tol;
        if (same || swapped) hit = static_cast<int>(k);
      }
    }
    if (hit < 0) {
      c.false_slots.push_back(static_cast<int>(i));
      continue;
    }
    used[hit] = 1;
    if (slot_ign(hit)) {
      --c.slot_pred;
      ++c.slot_ignored;
    } else {
      ++c.slot_tp;
    }
    if (!gt.occupancy_known) {
      ++c.occupancy_unknown;
      continue;
    }
    const bool pred_occ = i < pred.occupied.size() && pred.occupied[i];
    if (gt.occupied[hit] && !pred_occ) ++c.occupied_reported_empty;
    if (!gt.occupied[hit] && pred_occ) {
      ++c.empty_reported_occupied;
      c.occupied_empty_slots.push_back(static_cast<int>(i));
    }
  }
  for (size_t k = 0; k < used.size(); ++k) {
    if (!used[k] && !slot_ign(k)) c.missed_slots.push_back(static_cast<int>(k));
  }
  return c;
}

}  // namespace valet::perception
