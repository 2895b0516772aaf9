#pragma once
// Perturbed copies of labelled AVM images, and the slot figures over them: how far a detector's
// precision and recall hold when the same scenes are seen turned, mirrored, brighter, darker,
// noisier, blurred or compressed harder. Ten labelled images say little about other images on
// their own; a method fitted to them loses bays under small changes that a sound one keeps.
#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/perception/slot_eval.h"
#include "valet/perception/slots.h"

namespace valet::perception {

struct Perturbation {
  enum class Kind { kNone, kRotate, kFlip, kGain, kGamma, kNoise, kBlur, kContrast, kJpeg };
  Kind kind = Kind::kNone;
  // kRotate: degrees, counter-clockwise on the image about its centre; kFlip: unused (mirrored
  // left to right); kGain: factor on every channel; kGamma: exponent on [0, 1] levels; kNoise:
  // Gaussian sigma, grey levels; kBlur: Gaussian sigma, px; kContrast: factor about the mean
  // level; kJpeg: quality, 1-100.
  double value = 0;
  std::string name() const;  // e.g. "rotate +15", "gain 1.3"
};

// The standard set: the image itself first, then 4 rotations each way (5, 15, 30 degrees and
// one of 45), a mirror, and 10 photometric changes.
std::vector<Perturbation> standard_perturbations();

// The perturbed image (BGR, CV_8UC3). Pixels no camera saw (black in every channel, as PS2.0's
// box under the car) stay black under the photometric changes; a rotation fills the corners it
// uncovers with black. `seed` drives the noise.
cv::Mat perturb_image(const cv::Mat& bgr, const Perturbation& p, uint64_t seed);

// Where a pixel position goes under p on an image of `size`.
Eigen::Vector2d perturb_point(const Eigen::Vector2d& px, const Perturbation& p, cv::Size size);

// The labels moved with the image. A point that leaves the image is dropped, and so is a bay
// with an entrance point outside it.
SlotLabels perturb_labels(const SlotLabels& labels, const Perturbation& p, cv::Size size);

struct LabelledImage {
  std::string name;
  cv::Mat image;  // BGR
  SlotLabels labels;
};

struct RobustnessRow {
  Perturbation perturbation;
  SlotEvalCounts counts;
  std::vector<int> slots_found;     // per image, labelled bays found
  std::vector<int> slots_labelled;  // per image, labelled bays in the perturbed copy
};

// Called with each perturbed image and what was detected on it (for drawing).
using RobustnessVisitor = std::function<void(const Perturbation&, const LabelledImage&,
                                             const cv::Mat& perturbed, const SlotDetection&)>;

// Runs `det` on every image under every perturbation (seeded per image and perturbation) and
// evaluates with the PS2.0 rule.
std::vector<RobustnessRow> evaluate_robustness(const std::vector<LabelledImage>& images,
                                               const SlotDetector& det, double px_per_m,
                                               const std::vector<Perturbation>& perturbations,
                                               uint64_t seed, const RobustnessVisitor& visit = {});

}  // namespace valet::perception
