#pragma once
// Reeds-Shepp curves: the shortest paths of a car with a minimum turning radius that may drive
// forwards and backwards. Our own implementation of the word families of Reeds and Shepp (1990):
// CSC, CCC, CCCC, CCSC and CCSCC with their time-flip, reflection and backward symmetries.
// Every candidate is integrated and checked against the goal before it is returned, so a
// formula that does not apply can never produce a wrong path.
#include <array>
#include <vector>

#include "valet/motion/path.h"

namespace valet::motion {

enum class RsSeg : char { kLeft = 'L', kStraight = 'S', kRight = 'R' };

// A word of up to five segments. Lengths are signed (negative: reverse) and normalized by the
// turning radius: radians for arcs, distance / radius for straights.
struct RsWord {
  std::array<RsSeg, 5> types{};
  std::array<double, 5> lengths{};
  int count = 0;
  double length() const;     // normalized total length
  int gear_changes() const;  // sign changes between non-empty segments
  std::string name() const;  // e.g. "L+S+R-"
};

// All feasible words from the origin (heading 0) to (x, y, phi), normalized by the radius,
// verified by integration unless `verify` is false; unsorted, duplicates possible.
std::vector<RsWord> reeds_shepp_words(double x, double y, double phi, bool verify = true);

// Words from `start` to `goal` for turning radius `radius`, sorted by
// length + gear_change_cost * gear changes (cost in metres).
std::vector<RsWord> reeds_shepp_candidates(const SE2& start, const SE2& goal, double radius,
                                           double gear_change_cost = 0.0);

// The shortest path length (m); the heuristic of the Hybrid A* search.
double reeds_shepp_distance(const SE2& start, const SE2& goal, double radius);

// Samples a word into a path with points at most `step` metres apart (ends exact).
Path sample_word(const SE2& start, const RsWord& word, double radius, double step);

}  // namespace valet::motion
