#pragma once
// A look-up table (LUT) from target pixels to source-camera pixels: one mechanism for the AVM
// bird's-eye view, its ROI tables, the cubemap and perspective undistortion. Built once per rig
// (see views.h), applied every frame with fixed-point bilinear sampling, saved to a versioned file.
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "valet/camera/rig.h"

namespace valet::surround {

// Source positions are stored as an integer pixel plus an 8-bit fraction (1/256 px).
inline constexpr int kSubpixelBits = 8;
inline constexpr int kSubpixelOne = 1 << kSubpixelBits;
// Blend weights of one target pixel sum to exactly this (Q14), so blending never overflows.
inline constexpr int kWeightBits = 14;
inline constexpr int kWeightOne = 1 << kWeightBits;
// A target pixel blends at most this many cameras (builders keep the strongest two).
inline constexpr int kMaxContributors = 2;

enum class ViewKind : std::uint32_t { kAvm = 1, kRoi = 2, kCubemap = 3, kPerspective = 4 };
const char* view_kind_name(ViewKind kind);

struct LutSource {
  std::string name;  // rig camera name
  int width = 0, height = 0;
};

// What a table was built for; written in the file header and checked before use.
struct LutHeader {
  ViewKind kind = ViewKind::kAvm;
  std::string rig_name;
  std::uint64_t rig_hash = 0;   // rig_hash() of the rig it was built from
  std::string description;      // the view's parameters in words, for humans
  int width = 0, height = 0;    // target image size
  std::vector<LutSource> sources;   // entry camera index → camera
  std::vector<cv::Rect> rois;       // ROI tables: the target rectangles covered
};

// Builder input: one contribution of one camera to one target pixel.
struct LutSample {
  std::uint32_t target;  // y * width + x
  std::uint8_t camera;   // index into LutHeader::sources
  float x, y;            // source position, pixels (pixel centres at integers)
  float weight;          // relative blend weight (> 0); normalized per target pixel
};

struct ApplyOptions {
  bool parallel = false;         // split rows across threads (TBB)
  bool clear = true;             // fill pixels the table does not cover with `fill`
  cv::Scalar fill{0, 0, 0, 0};
  std::vector<double> gains;  // per-source gain (empty: none), e.g. from estimate_gains
};

class Lut {
 public:
  Lut() = default;
  // Quantizes, sorts (by target, then camera) and normalizes the samples. Samples whose source
  // position lies outside [0, w-1] x [0, h-1] are dropped.
  static Lut build(LutHeader header, std::vector<LutSample> samples);

  const LutHeader& header() const { return header_; }
  int width() const { return header_.width; }
  int height() const { return header_.height; }
  std::size_t size() const { return target_.size(); }  // number of entries
  std::size_t covered_pixels() const { return solo_.src.size() + pair_.a.size(); }

  // Entry i (sorted by target, then camera).
  std::uint32_t target(std::size_t i) const { return target_[i]; }
  int camera(std::size_t i) const { return camera_[i]; }
  double source_x(std::size_t i) const;
  double source_y(std::size_t i) const;
  double weight(std::size_t i) const { return blend_[i] / double(kWeightOne); }
  // Fixed-point parts: integer pixel index y0 * width + x0 and the 1/256 fractions.
  std::uint32_t source_index(std::size_t i) const { return src_[i]; }
  int fraction_x(std::size_t i) const { return fx_[i]; }
  int fraction_y(std::size_t i) const { return fy_[i]; }

  // Samples `sources` (indexed like header().sources; CV_8UC1 or CV_8UC3, all the same type)
  // into `out` (width x height, same type). Throws InputError on missing or mis-sized sources.
  void apply(std::span<const cv::Mat> sources, cv::Mat* out, const ApplyOptions& opt = {}) const;
  cv::Mat apply(std::span<const cv::Mat> sources, const ApplyOptions& opt = {}) const;

  // Throws InputError("<what>: ...") unless the table was built from this rig (name and hash).
  void check_rig(const camera::Rig& rig, const std::string& what) const;
  // Throws InputError unless the images have the sizes the table was built for.
  void check_sources(std::span<const cv::Mat> sources, const std::string& what) const;

  void save(const std::filesystem::path& path) const;
  // Throws InputError("<file>: <problem>") for missing, foreign, old or corrupt files.
  static Lut load(const std::filesystem::path& path);

  // Version of the file format written by save().
  static constexpr std::uint32_t kFileVersion = 1;

 private:
  void compile();  // derives the apply-time tables from the entries
  template <int C>
  void apply_impl(std::span<const cv::Mat> sources, cv::Mat* out, const ApplyOptions& opt) const;

  LutHeader header_;
  // Entries, structure of arrays.
  std::vector<std::uint32_t> target_;
  std::vector<std::uint8_t> camera_;
  std::vector<std::uint32_t> src_;  // y0 * source_width + x0
  std::vector<std::uint8_t> fx_, fy_;
  std::vector<std::uint16_t> blend_;  // Q14

  // Apply-time tables: bilinear weights premultiplied by the blend weight.
  struct Taps {
    std::vector<std::uint32_t> dst, src;
    // Q14 weight pairs (low 16 bits: left tap) of the top and bottom source rows.
    std::vector<std::uint32_t> top, bottom;
    void resize(std::size_t n);
    std::size_t size() const { return dst.size(); }
  };
  struct PairTaps {
    Taps a, b;
    std::vector<std::uint8_t> cam_a, cam_b;
  };
  // Pixels seen by one camera: grouped by camera, in runs of consecutive target pixels, with
  // the weights computed from the fractions while applying (6 bytes per pixel to stream).
  struct Solo {
    std::vector<std::uint32_t> src;
    std::vector<std::uint8_t> fx, fy;
    std::vector<std::uint32_t> run_dst, run_first, run_len;
    std::vector<std::size_t> cam_runs;  // per camera its first run; size sources + 1
  };
  Solo solo_;
  PairTaps pair_;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> holes_;  // uncovered (start, length)                      // pixels blended from two cameras, by target

};

// Hash of everything in a rig that changes a table: camera names, models, sizes, intrinsics,
// extrinsics and ground homographies.
std::uint64_t rig_hash(const camera::Rig& rig);

// Per-source gains that equalize brightness where cameras overlap (least squares on the mean
// intensities of each overlap, pulled towards 1). Returns 1 for sources without overlaps.
std::vector<double> estimate_gains(const Lut& lut, std::span<const cv::Mat> sources);

}  // namespace valet::surround
