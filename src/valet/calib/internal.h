#pragma once
// Helpers shared by the calib module's sources (not part of its interface).
#include <string>
#include <vector>

#include "valet/camera/models.h"

namespace valet::calib {

// Full field of view (degrees) up to which a Kannala-Brandt lens is trusted: the angle where its
// image radius reaches the image corner farthest from the centre, or where the polynomial stops
// increasing, whichever comes first, capped at cap_deg.
double kb_max_fov_deg(const camera::KannalaBrandtParams& p, int width, int height,
                      double cap_deg = 220.0);

// Least-squares Kannala-Brandt focal length and k1..k4 from samples of the image radius ρ(θ):
// ρ = f (θ + k1 θ³ + k2 θ⁵ + k3 θ⁷ + k4 θ⁹). Returns {f, k1, k2, k3, k4}. minimax: reweight
// (Lawson's iteration) towards the smallest worst-case error instead of the least squares.
std::vector<double> fit_kb_radial(const std::vector<double>& theta, const std::vector<double>& rho,
                                  bool minimax = false);

// "1.23" style figure for messages.
std::string format_px(double v);

}  // namespace valet::calib
