#include "valet/motion/reeds_shepp.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace valet::motion {
namespace {

constexpr double kEps = 1e-10;
constexpr double kHalfPi = M_PI / 2;

double mod2pi(double a) { return geometry::wrap_angle(a); }

void polar(double x, double y, double* r, double* theta) {
  *r = std::hypot(x, y);
  *theta = std::atan2(y, x);
}

// Formulas for the base words, each in the normalized frame (radius 1, start at the origin).
// They return the segment lengths; the callers apply the symmetries.

// 8.1: L+ S+ L+
bool lp_sp_lp(double x, double y, double phi, double* t, double* u, double* v) {
  polar(x - std::sin(phi), y - 1 + std::cos(phi), u, t);
  if (*t < -kEps) return false;
  *v = mod2pi(phi - *t);
  return *v >= -kEps;
}

// 8.2: L+ S+ R+
bool lp_sp_rp(double x, double y, double phi, double* t, double* u, double* v) {
  double u1, t1;
  polar(x + std::sin(phi), y - 1 - std::cos(phi), &u1, &t1);
  if (u1 * u1 < 4) return false;
  *u = std::sqrt(u1 * u1 - 4);
  *t = mod2pi(t1 + std::atan2(2.0, *u));
  *v = mod2pi(*t - phi);
  return *t >= -kEps && *v >= -kEps;
}

// 8.3: L+ R- L
bool lp_rm_l(double x, double y, double phi, double* t, double* u, double* v) {
  double u1, theta;
  polar(x - std::sin(phi), y - 1 + std::cos(phi), &u1, &theta);
  if (u1 > 4) return false;
  *u = -2 * std::asin(0.25 * u1);
  *t = mod2pi(theta + 0.5 * *u + M_PI);
  *v = mod2pi(phi - *t + *u);
  return *t >= -kEps && *u <= kEps;
}

void tau_omega(double u, double v, double xi, double eta, double phi, double* tau, double* omega) {
  const double delta = mod2pi(u - v);
  const double a = std::sin(u) - std::sin(delta);
  const double b = std::cos(u) - std::cos(delta) - 1;
  const double t1 = std::atan2(eta * a - xi * b, xi * a + eta * b);
  const double t2 = 2 * (std::cos(delta) - std::cos(v) - std::cos(u)) + 3;
  *tau = t2 < 0 ? mod2pi(t1 + M_PI) : mod2pi(t1);
  *omega = mod2pi(*tau - u + v - phi);
}

// 8.7: L+ R+ L- R-
bool lp_rup_lum_rm(double x, double y, double phi, double* t, double* u, double* v) {
  const double xi = x + std::sin(phi), eta = y - 1 - std::cos(phi);
  const double rho = 0.25 * (2 + std::hypot(xi, eta));
  if (rho > 1) return false;
  *u = std::acos(rho);
  tau_omega(*u, -*u, xi, eta, phi, t, v);
  return *t >= -kEps && *v <= kEps;
}

// 8.8: L+ R- L- R+
bool lp_rum_lum_rp(double x, double y, double phi, double* t, double* u, double* v) {
  const double xi = x + std::sin(phi), eta = y - 1 - std::cos(phi);
  const double rho = (20 - xi * xi - eta * eta) / 16;
  if (rho < 0 || rho > 1) return false;
  *u = -std::acos(rho);
  if (*u < -kHalfPi) return false;
  tau_omega(*u, *u, xi, eta, phi, t, v);
  return *t >= -kEps && *v >= -kEps;
}

// 8.9: L+ R-(pi/2) S- L-
bool lp_rm_sm_lm(double x, double y, double phi, double* t, double* u, double* v) {
  double rho, theta;
  polar(x - std::sin(phi), y - 1 + std::cos(phi), &rho, &theta);
  if (rho < 2) return false;
  const double r = std::sqrt(rho * rho - 4);
  *u = 2 - r;
  *t = mod2pi(theta + std::atan2(r, -2.0));
  *v = mod2pi(phi - kHalfPi - *t);
  return *t >= -kEps && *u <= kEps && *v <= kEps;
}

// 8.10: L+ R-(pi/2) S- R-
bool lp_rm_sm_rm(double x, double y, double phi, double* t, double* u, double* v) {
  const double xi = x + std::sin(phi), eta = y - 1 - std::cos(phi);
  double rho, theta;
  polar(-eta, xi, &rho, &theta);
  if (rho < 2) return false;
  *t = theta;
  *u = 2 - rho;
  *v = mod2pi(*t + kHalfPi - phi);
  return *t >= -kEps && *u <= kEps && *v <= kEps;
}

// 8.11: L+ R-(pi/2) S- L-(pi/2) R+
bool lp_rm_sm_lm_rp(double x, double y, double phi, double* t, double* u, double* v) {
  const double xi = x + std::sin(phi), eta = y - 1 - std::cos(phi);
  double rho, theta;
  polar(xi, eta, &rho, &theta);
  if (rho < 2) return false;
  *u = 4 - std::sqrt(rho * rho - 4);
  if (*u > kEps) return false;
  *t = mod2pi(std::atan2((4 - *u) * xi - 2 * eta, -2 * xi + (*u - 4) * eta));
  *v = mod2pi(*t - phi);
  return *t >= -kEps && *v >= -kEps;
}

using Formula = bool (*)(double, double, double, double*, double*, double*);

RsSeg mirror(RsSeg s) {
  if (s == RsSeg::kLeft) return RsSeg::kRight;
  if (s == RsSeg::kRight) return RsSeg::kLeft;
  return s;
}

// A base word: its segment types and where t, u, v and the fixed quarter turns go.
struct Pattern {
  std::vector<RsSeg> types;
  // Each entry: 0 = t, 1 = u, 2 = v, 3 = -pi/2, 4 = u again (the CCCC words), 5 = -u.
  std::vector<int> slots;
};

double slot_value(int slot, double t, double u, double v) {
  switch (slot) {
    case 0:
      return t;
    case 1:
      return u;
    case 2:
      return v;
    case 3:
      return -kHalfPi;
    case 4:
      return u;
    default:
      return -u;
  }
}

// Integrates a normalized word from the origin.
SE2 endpoint(const RsWord& w) {
  SE2 p;
  for (int i = 0; i < w.count; ++i) {
    const double k = w.types[i] == RsSeg::kLeft ? 1.0 : w.types[i] == RsSeg::kRight ? -1.0 : 0.0;
    p = arc_step(p, w.lengths[i], k);
  }
  return p;
}

class Collector {
 public:
  Collector(double x, double y, double phi, bool verify, std::vector<RsWord>* out)
      : x_(x), y_(y), phi_(phi), verify_(verify), out_(out) {
    xb_ = x * std::cos(phi) + y * std::sin(phi);
    yb_ = x * std::sin(phi) - y * std::cos(phi);
  }

  // The formula under the four symmetries: identity, time flip, reflection, both.
  // `backward` applies it to the reversed problem and reverses the word.
  void all(Formula f, const Pattern& p, bool backward) {
    const double x = backward ? xb_ : x_, y = backward ? yb_ : y_;
    for (int sym = 0; sym < 4; ++sym) {
      const bool flip = sym & 1, refl = sym & 2;
      double t, u, v;
      if (!f(flip ? -x : x, refl ? -y : y, (flip != refl) ? -phi_ : phi_, &t, &u, &v)) continue;
      RsWord w;
      w.count = static_cast<int>(p.types.size());
      for (int i = 0; i < w.count; ++i) {
        const int j = backward ? w.count - 1 - i : i;
        w.types[i] = refl ? mirror(p.types[j]) : p.types[j];
        const double l = slot_value(p.slots[j], t, u, v);
        w.lengths[i] = flip ? -l : l;
      }
      add(w);
    }
  }

 private:
  void add(const RsWord& w) {
    if (!verify_) {
      out_->push_back(w);
      return;
    }
    const SE2 e = endpoint(w);
    if (std::hypot(e.x() - x_, e.y() - y_) > 1e-6 ||
        std::abs(geometry::wrap_angle(e.theta() - phi_)) > 1e-6) {
      return;  // the formula's preconditions did not hold for this goal
    }
    out_->push_back(w);
  }

  double x_, y_, phi_, xb_, yb_;
  bool verify_;
  std::vector<RsWord>* out_;
};

}  // namespace

double RsWord::length() const {
  double l = 0;
  for (int i = 0; i < count; ++i) l += std::abs(lengths[i]);
  return l;
}

int RsWord::gear_changes() const {
  int n = 0, last = 0;
  for (int i = 0; i < count; ++i) {
    if (std::abs(lengths[i]) < 1e-9) continue;
    const int s = lengths[i] > 0 ? 1 : -1;
    if (last != 0 && s != last) ++n;
    last = s;
  }
  return n;
}

std::string RsWord::name() const {
  std::string s;
  for (int i = 0; i < count; ++i) {
    s += static_cast<char>(types[i]);
    s += lengths[i] >= 0 ? '+' : '-';
  }
  return s;
}

std::vector<RsWord> reeds_shepp_words(double x, double y, double phi, bool verify) {
  using S = RsSeg;
  static constexpr S L = S::kLeft, R = S::kRight, St = S::kStraight;
  std::vector<RsWord> out;
  out.reserve(16);
  Collector c(x, y, phi, verify, &out);
  // CSC
  c.all(lp_sp_lp, {{L, St, L}, {0, 1, 2}}, false);
  c.all(lp_sp_rp, {{L, St, R}, {0, 1, 2}}, false);
  // CCC, both ways round
  c.all(lp_rm_l, {{L, R, L}, {0, 1, 2}}, false);
  c.all(lp_rm_l, {{L, R, L}, {0, 1, 2}}, true);
  // CCCC
  c.all(lp_rup_lum_rm, {{L, R, L, R}, {0, 4, 5, 2}}, false);
  c.all(lp_rum_lum_rp, {{L, R, L, R}, {0, 4, 4, 2}}, false);
  // CCSC, both ways round
  c.all(lp_rm_sm_lm, {{L, R, St, L}, {0, 3, 1, 2}}, false);
  c.all(lp_rm_sm_rm, {{L, R, St, R}, {0, 3, 1, 2}}, false);
  c.all(lp_rm_sm_lm, {{L, R, St, L}, {0, 3, 1, 2}}, true);
  c.all(lp_rm_sm_rm, {{L, R, St, R}, {0, 3, 1, 2}}, true);
  // CCSCC
  c.all(lp_rm_sm_lm_rp, {{L, R, St, L, R}, {0, 3, 1, 3, 2}}, false);
  return out;
}

std::vector<RsWord> reeds_shepp_candidates(const SE2& start, const SE2& goal, double radius,
                                           double gear_change_cost) {
  const SE2 rel = start.inverse() * goal;
  auto words = reeds_shepp_words(rel.x() / radius, rel.y() / radius, rel.theta());
  const double gc = gear_change_cost / radius;
  std::sort(words.begin(), words.end(), [gc](const RsWord& a, const RsWord& b) {
    return a.length() + gc * a.gear_changes() < b.length() + gc * b.gear_changes();
  });
  return words;
}

double reeds_shepp_distance(const SE2& start, const SE2& goal, double radius) {
  const SE2 rel = start.inverse() * goal;
  double best = std::numeric_limits<double>::infinity();
  // Unverified: the test suite checks that verification never rejects a word.
  for (const auto& w : reeds_shepp_words(rel.x() / radius, rel.y() / radius, rel.theta(), false)) {
    best = std::min(best, w.length());
  }
  return best * radius;
}

Path sample_word(const SE2& start, const RsWord& word, double radius, double step) {
  Path path;
  SE2 pose = start;
  for (int i = 0; i < word.count; ++i) {
    const double len = word.lengths[i] * radius;
    if (std::abs(len) < 1e-9) continue;
    const double k = word.types[i] == RsSeg::kLeft    ? 1.0 / radius
                     : word.types[i] == RsSeg::kRight ? -1.0 / radius
                                                      : 0.0;
    PathSegment seg;
    seg.direction = len > 0 ? Direction::kForward : Direction::kReverse;
    const int n = std::max(1, static_cast<int>(std::ceil(std::abs(len) / step)));
    seg.points.push_back({pose, k, 0.0});
    for (int j = 1; j <= n; ++j) {
      const double ds = len * j / n;
      seg.points.push_back({arc_step(pose, ds, k), k, std::abs(ds)});
    }
    pose = seg.points.back().pose;
    path.segments.push_back(std::move(seg));
  }
  return normalize(path);
}

}  // namespace valet::motion
