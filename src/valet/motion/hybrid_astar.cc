#include "valet/motion/hybrid_astar.h"

#include <algorithm>
#include <cmath>
#include <queue>
#include <unordered_map>
#include <vector>

#include "valet/motion/reeds_shepp.h"

namespace valet::motion {
namespace {

struct Node {
  SE2 pose;
  double g = 0;
  int parent = -1;
  int dir = 0;       // +1 / -1 on the edge into this node, 0 at the start
  double kappa = 0;  // curvature of that edge
  double steer = 0;
};

}  // namespace

SearchResult hybrid_astar(const SE2& start, const SE2& goal, const camera::VehicleGeometry& g,
                          const CollisionChecker& checker, double radius, double sample_step,
                          const HybridAStarConfig& config) {
  HybridAStarConfig c = config;
  if (c.xy_resolution <= 0) c.xy_resolution = g.width / 6.0;
  if (c.step <= 0) c.step = 1.6 * c.xy_resolution;
  if (c.gear_change_cost <= 0) c.gear_change_cost = g.length;
  if (c.bound_margin <= 0) c.bound_margin = 3.0 * radius;
  SearchResult res;
  if (checker.collides(start) || checker.collides(goal)) return res;

  const Eigen::Vector2d lo =
      start.translation().cwiseMin(goal.translation()).array() - c.bound_margin;
  const Eigen::Vector2d hi =
      start.translation().cwiseMax(goal.translation()).array() + c.bound_margin;
  const int nx = static_cast<int>((hi.x() - lo.x()) / c.xy_resolution) + 1;
  const int ny = static_cast<int>((hi.y() - lo.y()) / c.xy_resolution) + 1;
  auto cell = [&](const SE2& p) -> long {
    const int ix = static_cast<int>((p.x() - lo.x()) / c.xy_resolution);
    const int iy = static_cast<int>((p.y() - lo.y()) / c.xy_resolution);
    if (ix < 0 || iy < 0 || ix >= nx || iy >= ny) return -1;
    int ih = static_cast<int>(std::floor((p.theta() + M_PI) / (2 * M_PI) * c.heading_bins));
    ih = std::clamp(ih, 0, c.heading_bins - 1);
    return (static_cast<long>(iy) * nx + ix) * c.heading_bins + ih;
  };

  const double max_kappa = 1.0 / radius;
  std::vector<double> kappas;
  for (int i = 0; i < c.steer_samples; ++i) {
    kappas.push_back(c.steer_samples == 1 ? 0.0
                                          : max_kappa * (2.0 * i / (c.steer_samples - 1) - 1.0));
  }
  auto heuristic = [&](const SE2& p) {
    return c.heuristic_weight * reeds_shepp_distance(p, goal, radius);
  };

  std::vector<Node> nodes;
  nodes.push_back({start, 0.0, -1, 0, 0.0, 0.0});
  std::unordered_map<long, double> best_g;
  best_g[cell(start)] = 0.0;
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
  open.push({heuristic(start), 0});

  auto finish = [&](int last, const Path& tail) {
    std::vector<int> chain;
    for (int i = last; i >= 0; i = nodes[i].parent) chain.push_back(i);
    std::reverse(chain.begin(), chain.end());
    Path path;
    for (size_t k = 1; k < chain.size(); ++k) {
      const Node& from = nodes[chain[k - 1]];
      const Node& to = nodes[chain[k]];
      PathSegment seg;
      seg.direction = to.dir > 0 ? Direction::kForward : Direction::kReverse;
      const int n = std::max(1, static_cast<int>(std::ceil(c.step / sample_step)));
      seg.points.push_back({from.pose, to.kappa, 0.0});
      for (int j = 1; j <= n; ++j) {
        const double ds = c.step * j / n;
        seg.points.push_back({arc_step(from.pose, to.dir * ds, to.kappa), to.kappa, ds});
      }
      path.segments.push_back(std::move(seg));
    }
    for (const auto& s : tail.segments) path.segments.push_back(s);
    res.ok = true;
    res.path = normalize(path);
  };

  int expansions = 0;
  while (!open.empty() && expansions < c.max_expansions) {
    const auto [f, idx] = open.top();
    open.pop();
    const Node cur = nodes[idx];
    const long key = cell(cur.pose);
    if (auto it = best_g.find(key); it != best_g.end() && it->second < cur.g - 1e-9) continue;
    ++expansions;

    // Analytic expansion, more often as the goal gets near.
    const double h = reeds_shepp_distance(cur.pose, goal, radius);
    if (expansions % c.analytic_interval == 0 || h < 2.0 * radius || idx == 0) {
      const auto words = reeds_shepp_candidates(cur.pose, goal, radius, c.gear_change_cost);
      const int n = std::min<int>(c.analytic_candidates, static_cast<int>(words.size()));
      for (int i = 0; i < n; ++i) {
        const Path tail = sample_word(cur.pose, words[i], radius, sample_step);
        if (!checker.collides(tail, sample_step)) {
          finish(idx, tail);
          res.expansions = expansions;
          return res;
        }
      }
    }

    for (int dir : {1, -1}) {
      for (double k : kappas) {
        // Integrate the edge in sub-steps so thin obstacles are not jumped over.
        const int sub = std::max(1, static_cast<int>(std::ceil(c.step / (0.5 * c.xy_resolution))));
        SE2 p = cur.pose;
        bool hit = false;
        for (int j = 1; j <= sub && !hit; ++j) {
          p = arc_step(cur.pose, dir * c.step * j / sub, k);
          hit = checker.collides(p);
        }
        if (hit) continue;
        const long nk = cell(p);
        if (nk < 0) continue;
        const double steer = std::atan(g.wheelbase * k);
        double cost =
            c.step * (dir < 0 ? c.reverse_cost : 1.0) +
            c.steer_cost * c.step * std::abs(k) / max_kappa +
            c.steer_change_cost * std::abs(steer - cur.steer) / std::max(g.max_steer, 1e-6);
        if (cur.dir != 0 && dir != cur.dir) cost += c.gear_change_cost;
        const double ng = cur.g + cost;
        auto it = best_g.find(nk);
        if (it != best_g.end() && it->second <= ng) continue;
        best_g[nk] = ng;
        nodes.push_back({p, ng, idx, dir, k, steer});
        open.push({ng + heuristic(p), static_cast<int>(nodes.size()) - 1});
      }
    }
  }
  res.expansions = expansions;
  return res;
}

}  // namespace valet::motion
