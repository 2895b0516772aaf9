#include "valet/perception/line_filter.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include <opencv2/core.hpp>

namespace valet::perception {
namespace {

// One extremum of the response: sign, magnitude, the sample where it peaks and the run of
// samples above the threshold it belongs to; its position (the centroid of its upper half, in
// "boundary" coordinates, b = index - 0.5 where the two windows meet) is computed only for
// extrema that pair up (most do not: floor texture).
struct Extremum {
  int sign;
  int arg;
  float magnitude;
};

// Centroid of the part of the extremum above half its magnitude: symmetric for peak and
// valley, so the midpoint of a pair is unbiased even when the window and line width differ.
float extremum_position(const float* r, int n, const Extremum& e) {
  const float half = 0.5f * e.magnitude;
  int lo = e.arg, hi = e.arg;
  while (lo > 0 && e.sign * r[lo - 1] >= half) --lo;
  while (hi + 1 < n && e.sign * r[hi + 1] >= half) ++hi;
  double wsum = 0, xsum = 0;
  for (int i = lo; i <= hi; ++i) {
    const double wt = e.sign * r[i] - half;
    wsum += wt;
    xsum += wt * i;
  }
  const double c = wsum > 0 ? xsum / wsum : e.arg;
  return static_cast<float>(c - 0.5);
}

// Fills r for one scan line using prefix sums; invalid samples poison every window touching
// them, so the vehicle mask's border never reads as a line edge.
void response_row(const unsigned char* s, const unsigned char* valid, int n, int w, float* r,
                  std::vector<int>& sum, std::vector<int>& bad) {
  sum.resize(n + 1);
  sum[0] = 0;
  for (int i = 0; i < n; ++i) sum[i + 1] = sum[i] + s[i];
  bool any_bad = false;
  if (valid) any_bad = std::memchr(valid, 0, n) != nullptr;
  const float inv = 1.0f / w;
  const int lo = std::min(w, n), hi = std::max(lo, n - w + 1);
  std::fill(r, r + lo, 0.f);
  std::fill(r + hi, r + n, 0.f);
  for (int x = lo; x < hi; ++x) {
    r[x] = static_cast<float>(sum[x + w] - 2 * sum[x] + sum[x - w]) * inv;
  }
  if (any_bad) {
    bad.resize(n + 1);
    bad[0] = 0;
    for (int i = 0; i < n; ++i) bad[i + 1] = bad[i] + (valid[i] ? 0 : 1);
    for (int x = lo; x < hi; ++x) {
      if (bad[x + w] - bad[x - w] > 0) r[x] = 0.f;
    }
  }
}

// Extrema of r above a per-sample threshold, in order along the scan line.
// side[i] = +1 above thr[i], -1 below -thr[i], else 0. Restrict pointers: a char store may
// alias anything, and without them the compiler keeps this loop scalar.
void threshold_sides(const float* __restrict r, const float* __restrict thr, int n,
                     signed char* __restrict side) {
  for (int i = 0; i < n; ++i) {
    const float a = r[i], t = thr[i];
    side[i] = static_cast<signed char>((a > t) - (a < -t));
  }
}

void find_extrema(const float* r, const float* thr, int n, std::vector<Extremum>& out) {
  out.clear();
  // Which side of the threshold each sample is on (+1, -1, 0), in one pass the compiler
  // vectorizes; then most samples (below the threshold) are skipped eight at a time.
  thread_local std::vector<signed char> side;
  side.resize(n + 8);
  threshold_sides(r, thr, n, side.data());
  std::fill(side.begin() + n, side.end(), 0);
  const signed char* sd = side.data();
  int x = 0;
  while (x < n) {
    uint64_t block;
    std::memcpy(&block, sd + x, 8);
    if (block == 0) {
      x += 8;
      continue;
    }
    const int sign = sd[x];
    if (sign == 0) {
      ++x;
      continue;
    }
    int end = x;
    int arg = x;
    float best = 0.f;
    while (end < n && sd[end] == sign) {
      if (sign * r[end] > best) {
        best = sign * r[end];
        arg = end;
      }
      ++end;
    }
    out.push_back({sign, arg, best});
    // Past the extremum's upper half too (its centroid's support), as the position uses it.
    const float half = 0.5f * best;
    int hi = std::max(arg, end - 1);
    while (hi + 1 < n && sign * r[hi + 1] >= half) ++hi;
    x = hi + 1;
  }
}

void pair_extrema(const float* r, int n, const std::vector<Extremum>& ext,
                  const LineFilterOptions& opt, std::vector<ScanHit>& hits) {
  hits.clear();
  for (size_t i = 0; i + 1 < ext.size(); ++i) {
    const Extremum& p = ext[i];
    const Extremum& v = ext[i + 1];
    if (p.sign != 1 || v.sign != -1) continue;
    const float lo = std::min(p.magnitude, v.magnitude);
    const float hi = std::max(p.magnitude, v.magnitude);
    if (hi > opt.max_asymmetry * lo) continue;
    // The peaks' samples bound the centroids' distance loosely; refine only plausible pairs.
    const int d = v.arg - p.arg;
    if (d < opt.min_width - opt.max_width || d > 2.0 * opt.max_width + 2) continue;
    const float pb = extremum_position(r, n, p), vb = extremum_position(r, n, v);
    const float width = vb - pb;
    if (width < opt.min_width || width > opt.max_width) continue;
    hits.push_back({0.5f * (pb + vb), width, lo});
  }
}

// The horizontal filter over all rows of `img` (CV_8U); `transposed` swaps x and y of the
// reported points so the same code serves the vertical filter. The threshold is adaptive per
// tile: a multiple of the robust noise level (MAD) of the response over a subsample of the
// tile, so it follows glare and shadow across the image. Row buffers only: no image-sized
// temporaries.
double scan(const cv::Mat& image, const cv::Mat& mask_image, const LineFilterOptions& opt,
            bool transposed, std::vector<LinePoint>& out) {
  // Scan line y: row y of the image, or of its transpose for the vertical filter (one
  // cache-friendly transpose instead of gathering every column).
  // Fresh buffers for the transpose: `img = image` would share the caller's data, and for a
  // square image cv::transpose would then transpose the caller's image (and mask) in place.
  // Per-thread buffers: reused across calls (page faults on fresh ones cost more).
  thread_local cv::Mat img_t, msk_t;
  cv::Mat img, msk;
  if (transposed) {
    cv::transpose(image, img_t);
    img = img_t;
    if (!mask_image.empty()) {
      cv::transpose(mask_image, msk_t);
      msk = msk_t;
    }
  } else {
    img = image;
    msk = mask_image;
  }
  const int rows = img.rows, cols = img.cols;
  auto line = [&](int y) -> const unsigned char* { return img.ptr<unsigned char>(y); };
  auto mline = [&](int y) -> const unsigned char* {
    return msk.empty() ? nullptr : msk.ptr<unsigned char>(y);
  };
  const int tile = std::max(32, std::min(rows, cols) / 4);
  const int tx_n = (cols + tile - 1) / tile, ty_n = (rows + tile - 1) / tile;
  std::vector<float> r(cols), thr(cols);
  std::vector<int> sum, bad;
  std::vector<std::vector<float>> samples(tx_n * ty_n);
  const int step = std::max(1, opt.step);
  for (int y = 0; y < rows; y += 8 * step) {
    response_row(line(y), mline(y), cols, opt.window, r.data(), sum, bad);
    for (int x = 0; x < cols; x += 3) {
      if (r[x] != 0.f) samples[(y / tile) * tx_n + x / tile].push_back(std::abs(r[x]));
    }
  }
  std::vector<float> tile_thr(tx_n * ty_n, static_cast<float>(opt.min_contrast));
  double mean_thr = 0;
  for (size_t t = 0; t < samples.size(); ++t) {
    auto& v = samples[t];
    if (v.size() > 20) {
      auto mid = v.begin() + v.size() / 2;
      std::nth_element(v.begin(), mid, v.end());
      tile_thr[t] = static_cast<float>(std::max(opt.min_contrast, opt.noise_k * 1.4826 * *mid));
    }
    mean_thr += tile_thr[t];
  }
  std::vector<Extremum> ext;
  std::vector<ScanHit> hits;
  int thr_row = -1;  // the tile row thr[] holds
  for (int y = 0; y < rows; y += step) {
    response_row(line(y), mline(y), cols, opt.window, r.data(), sum, bad);
    if (y / tile != thr_row) {
      thr_row = y / tile;
      for (int t = 0; t < tx_n; ++t) {
        const float v = tile_thr[thr_row * tx_n + t];
        std::fill(thr.begin() + t * tile, thr.begin() + std::min(cols, (t + 1) * tile), v);
      }
    }
    find_extrema(r.data(), thr.data(), cols, ext);
    pair_extrema(r.data(), cols, ext, opt, hits);
    for (const ScanHit& h : hits) {
      LinePoint p;
      p.width = h.width;
      p.contrast = h.contrast;
      if (transposed) {
        p.x = static_cast<float>(y);
        p.y = h.center;
        p.axis = ScanAxis::kCols;
      } else {
        p.x = h.center;
        p.y = static_cast<float>(y);
        p.axis = ScanAxis::kRows;
      }
      out.push_back(p);
    }
  }
  return mean_thr / tile_thr.size();
}

}  // namespace

std::vector<float> line_filter_response(const float* signal, const unsigned char* valid, int n,
                                        int window) {
  // The float version of response_row, for tests and 1-D use.
  std::vector<float> r(n, 0.f);
  std::vector<double> sum(n + 1, 0.0);
  std::vector<int> bad(n + 1, 0);
  for (int i = 0; i < n; ++i) {
    sum[i + 1] = sum[i] + signal[i];
    bad[i + 1] = bad[i] + ((valid && !valid[i]) ? 1 : 0);
  }
  for (int x = window; x + window <= n; ++x) {
    if (bad[x + window] - bad[x - window] > 0) continue;
    r[x] = static_cast<float>((sum[x + window] - 2.0 * sum[x] + sum[x - window]) / window);
  }
  return r;
}

std::vector<ScanHit> find_line_centers(const std::vector<float>& response, double threshold,
                                       const LineFilterOptions& opt) {
  const std::vector<float> thr(response.size(), static_cast<float>(threshold));
  std::vector<Extremum> ext;
  std::vector<ScanHit> hits;
  find_extrema(response.data(), thr.data(), static_cast<int>(response.size()), ext);
  pair_extrema(response.data(), static_cast<int>(response.size()), ext, opt, hits);
  return hits;
}

LineFilterResult detect_line_points(const cv::Mat& gray, const cv::Mat& roi_mask,
                                    const LineFilterOptions& opt) {
  CV_Assert(gray.type() == CV_8UC1);
  CV_Assert(roi_mask.empty() || (roi_mask.type() == CV_8UC1 && roi_mask.size() == gray.size()));
  LineFilterResult res;
  res.points.reserve(8192);
  res.threshold_rows = scan(gray, roi_mask, opt, false, res.points);
  res.threshold_cols = scan(gray, roi_mask, opt, true, res.points);
  return res;
}

}  // namespace valet::perception
