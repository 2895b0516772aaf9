#include "valet/perception/perturb.h"

#include <fmt/core.h>

#include <algorithm>
#include <cmath>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace valet::perception {
namespace {

using Kind = Perturbation::Kind;

// The 2 x 3 map of a rotation about the image centre (pixel centres at integers, as the labels
// and cv::warpAffine have them).
cv::Mat rotation(double deg, cv::Size size) {
  return cv::getRotationMatrix2D(cv::Point2f(0.5f * (size.width - 1), 0.5f * (size.height - 1)),
                                 deg, 1.0);
}

// Pixels no camera saw: black in every channel. Eroded by one pixel so that a dark pixel of a
// shadow next to the region's edge is not taken for it.
cv::Mat unseen_mask(const cv::Mat& bgr) {
  std::vector<cv::Mat> ch;
  cv::split(bgr, ch);
  cv::Mat mx = cv::max(cv::max(ch[0], ch[1]), ch[2]);
  cv::Mat black = mx <= 2;
  cv::erode(black, black, cv::Mat::ones(3, 3, CV_8U));
  return black;
}

}  // namespace

std::string Perturbation::name() const {
  switch (kind) {
    case Kind::kNone:
      return "none";
    case Kind::kRotate:
      return fmt::format("rotate {:+g}", value);
    case Kind::kFlip:
      return "mirror";
    case Kind::kGain:
      return fmt::format("gain {:g}", value);
    case Kind::kGamma:
      return fmt::format("gamma {:g}", value);
    case Kind::kNoise:
      return fmt::format("noise {:g}", value);
    case Kind::kBlur:
      return fmt::format("blur {:g}", value);
    case Kind::kContrast:
      return fmt::format("contrast {:g}", value);
    case Kind::kJpeg:
      return fmt::format("jpeg {:g}", value);
  }
  return "?";
}

std::vector<Perturbation> standard_perturbations() {
  std::vector<Perturbation> v = {{Kind::kNone, 0}};
  for (double a : {5.0, -5.0, 15.0, -15.0, 30.0, -30.0, 45.0}) v.push_back({Kind::kRotate, a});
  v.push_back({Kind::kFlip, 0});
  for (double g : {0.7, 1.3}) v.push_back({Kind::kGain, g});
  for (double g : {0.7, 1.5}) v.push_back({Kind::kGamma, g});
  for (double s : {4.0, 8.0}) v.push_back({Kind::kNoise, s});
  for (double s : {1.0, 1.5}) v.push_back({Kind::kBlur, s});
  v.push_back({Kind::kContrast, 0.6});
  v.push_back({Kind::kJpeg, 40});
  return v;
}

cv::Mat perturb_image(const cv::Mat& bgr, const Perturbation& p, uint64_t seed) {
  CV_Assert(bgr.type() == CV_8UC3);
  cv::Mat out;
  switch (p.kind) {
    case Kind::kNone:
      return bgr.clone();
    case Kind::kRotate:
      cv::warpAffine(bgr, out, rotation(p.value, bgr.size()), bgr.size(), cv::INTER_LINEAR,
                     cv::BORDER_CONSTANT, cv::Scalar::all(0));
      return out;
    case Kind::kFlip:
      cv::flip(bgr, out, 1);
      return out;
    default:
      break;
  }
  const cv::Mat black = unseen_mask(bgr);
  switch (p.kind) {
    case Kind::kGain:
      bgr.convertTo(out, CV_8UC3, p.value);
      break;
    case Kind::kGamma: {
      cv::Mat lut(1, 256, CV_8U);
      for (int i = 0; i < 256; ++i) {
        lut.at<unsigned char>(i) =
            cv::saturate_cast<unsigned char>(255.0 * std::pow(i / 255.0, p.value));
      }
      cv::LUT(bgr, lut, out);
      break;
    }
    case Kind::kNoise: {
      cv::Mat noise(bgr.size(), CV_32FC3);
      cv::RNG rng(seed);
      rng.fill(noise, cv::RNG::NORMAL, 0.0, p.value);
      cv::Mat f;
      bgr.convertTo(f, CV_32FC3);
      f += noise;
      f.convertTo(out, CV_8UC3);
      break;
    }
    case Kind::kBlur:
      cv::GaussianBlur(bgr, out, cv::Size(0, 0), p.value);
      break;
    case Kind::kContrast: {
      const cv::Scalar m = cv::mean(bgr, ~black);
      const double mean = (m[0] + m[1] + m[2]) / 3.0;
      bgr.convertTo(out, CV_8UC3, p.value, (1.0 - p.value) * mean);
      break;
    }
    case Kind::kJpeg: {
      std::vector<unsigned char> buf;
      cv::imencode(".jpg", bgr, buf, {cv::IMWRITE_JPEG_QUALITY, static_cast<int>(p.value)});
      out = cv::imdecode(buf, cv::IMREAD_COLOR);
      break;
    }
    default:
      out = bgr.clone();
  }
  out.setTo(cv::Scalar::all(0), black);
  return out;
}

Eigen::Vector2d perturb_point(const Eigen::Vector2d& px, const Perturbation& p, cv::Size size) {
  if (p.kind == Kind::kFlip) return {size.width - 1 - px.x(), px.y()};
  if (p.kind != Kind::kRotate) return px;
  const cv::Mat R = rotation(p.value, size);
  return {R.at<double>(0, 0) * px.x() + R.at<double>(0, 1) * px.y() + R.at<double>(0, 2),
          R.at<double>(1, 0) * px.x() + R.at<double>(1, 1) * px.y() + R.at<double>(1, 2)};
}

SlotLabels perturb_labels(const SlotLabels& labels, const Perturbation& p, cv::Size size) {
  auto in_image = [&](const Eigen::Vector2d& q) {
    return q.x() >= 0 && q.y() >= 0 && q.x() <= size.width - 1 && q.y() <= size.height - 1;
  };
  SlotLabels out;
  out.px_per_m = labels.px_per_m;
  out.occupancy_known = labels.occupancy_known;
  for (size_t i = 0; i < labels.points.size(); ++i) {
    const Eigen::Vector2d q = perturb_point(labels.points[i], p, size);
    if (!in_image(q)) continue;
    out.points.push_back(q);
    if (!labels.point_ignored.empty()) out.point_ignored.push_back(labels.point_ignored[i]);
  }
  for (size_t i = 0; i < labels.entrances.size(); ++i) {
    const std::array<Eigen::Vector2d, 2> e = {perturb_point(labels.entrances[i][0], p, size),
                                              perturb_point(labels.entrances[i][1], p, size)};
    if (!in_image(e[0]) || !in_image(e[1])) continue;
    out.entrances.push_back(e);
    out.occupied.push_back(i < labels.occupied.size() && labels.occupied[i]);
    if (!labels.ignored.empty()) out.ignored.push_back(labels.ignored[i]);
  }
  return out;
}

std::vector<RobustnessRow> evaluate_robustness(const std::vector<LabelledImage>& images,
                                               const SlotDetector& det, double px_per_m,
                                               const std::vector<Perturbation>& perturbations,
                                               uint64_t seed, const RobustnessVisitor& visit) {
  std::vector<RobustnessRow> rows;
  for (size_t k = 0; k < perturbations.size(); ++k) {
    RobustnessRow row;
    row.perturbation = perturbations[k];
    for (size_t i = 0; i < images.size(); ++i) {
      const LabelledImage& li = images[i];
      const cv::Mat img = perturb_image(li.image, row.perturbation, seed + 1000 * k + i);
      AvmFrame f;
      f.width = img.cols;
      f.height = img.rows;
      f.px_per_m = px_per_m;
      const SlotDetection d = det.detect(img, f);
      if (visit) visit(row.perturbation, li, img, d);
      const SlotLabels gt = perturb_labels(li.labels, row.perturbation, img.size());
      const SlotEvalCounts c = evaluate_slots(labels_from_json(slots_to_json(d, f), li.name), gt);
      row.counts.add(c);
      row.slots_found.push_back(c.slot_tp);
      row.slots_labelled.push_back(static_cast<int>(gt.entrances.size()));
    }
    rows.push_back(std::move(row));
  }
  return rows;
}

}  // namespace valet::perception
