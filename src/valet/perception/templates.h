#pragma once
// The parking-space template database: small images of bay entrances of many shapes
// (perpendicular, parallel, angled; T, L or no entrance line; with or without a base line;
// several line widths), rendered procedurally in the bay's normalized frame, and the masked
// normalized cross-correlation that compares a rectified target patch against them.
//
// Normalized bay frame: u along the entrance (0 and 1 at the two entrance points), v across it
// into the bay (0 at the entrance, 1 at the back, measured perpendicular to the entrance); the
// patch covers u, v in [-kMargin, 1 + kMargin] with kPatch x kPatch pixels.
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace valet::perception {

constexpr int kPatch = 32;
constexpr double kMargin = 0.2;
// Length of the separating lines of the "stub" templates (T and L marks), m.
constexpr double kStubM = 1.0;

struct TemplateSpec {
  std::string family;       // perpendicular | parallel | angled
  double width_m = 2.5;     // entrance spacing (between the two entrance points)
  double depth_m = 5.0;     // perpendicular depth
  double angle_deg = 90.0;  // between the entrance line and the separating lines
  double line_width_m = 0.15;
  std::string entrance = "T";  // T (line runs on past the bay), L (ends at the bay), none
  bool base_line = true;
  double split_m = 0;  // separating lines drawn this long from the entrance (0: full depth)
  std::string name() const;
};

struct SlotTemplate {
  TemplateSpec spec;
  cv::Mat image;  // CV_32F, kPatch x kPatch, values in [0, 1] (line coverage)
};

// Renders a spec in the normalized bay frame.
cv::Mat render_template(const TemplateSpec& spec);

// Masked NCC in [-1, 1]: only where mask != 0 (target pixels inside the image).
double masked_ncc(const cv::Mat& target, const cv::Mat& mask, const cv::Mat& templ);

class TemplateDatabase {
 public:
  // The project's standard set (deterministic).
  static TemplateDatabase generate();
  // Reads index.json and the PNGs it names; throws InputError naming the bad file.
  static TemplateDatabase load(const std::filesystem::path& dir);
  // Writes <name>.png (8-bit) for each template and index.json.
  void save(const std::filesystem::path& dir) const;

  const std::vector<SlotTemplate>& templates() const { return templates_; }
  bool empty() const { return templates_.empty(); }
  void add(SlotTemplate t) { templates_.push_back(std::move(t)); }

  struct Match {
    double score = -1;
    int index = -1;
  };
  // Best template among those of the given families whose angle is within angle_tol_deg;
  // without `stubs`, the stub templates (split_m > 0) are left out.
  Match best_match(const cv::Mat& target, const cv::Mat& mask,
                   const std::vector<std::string>& families, double angle_deg, double angle_tol_deg,
                   bool stubs = true) const;

 private:
  std::vector<SlotTemplate> templates_;
};

}  // namespace valet::perception
