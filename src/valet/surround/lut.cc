#include "valet/surround/lut.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <map>
#include <numeric>
#include <sstream>

#include <Eigen/Dense>
#include <oneapi/tbb/blocked_range.h>
#include <oneapi/tbb/parallel_for.h>

#include "valet/common/error.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace valet::surround {

const char* view_kind_name(ViewKind kind) {
  switch (kind) {
    case ViewKind::kAvm: return "avm";
    case ViewKind::kRoi: return "roi";
    case ViewKind::kCubemap: return "cubemap";
    case ViewKind::kPerspective: return "perspective";
  }
  return "unknown";
}

namespace {

// FNV-1a, 64 bit: small, stable across platforms, good enough to tell rigs and files apart.
struct Fnv {
  std::uint64_t h = 1469598103934665603ull;
  void add(const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) {
      h ^= p[i];
      h *= 1099511628211ull;
    }
  }
  void add(const std::string& s) { add(s.data(), s.size() + 1); }
  // Numbers go in as text rounded to 12 digits, so a rig written to YAML and read back (which may
  // change the last bits) still hashes the same.
  void add(double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.12g", v == 0.0 ? 0.0 : v);
    add(std::string(buf));
  }
};

}  // namespace

std::uint64_t rig_hash(const camera::Rig& rig) {
  std::vector<const camera::RigCamera*> cams;
  for (const auto& c : rig.cameras) cams.push_back(&c);
  std::sort(cams.begin(), cams.end(), [](auto* a, auto* b) { return a->name < b->name; });
  Fnv f;
  for (const camera::RigCamera* c : cams) {
    f.add(c->name);
    if (c->model) {
      f.add(c->model->model_name());
      f.add(double(c->model->width()));
      f.add(double(c->model->height()));
      f.add(c->model->max_angle());
      for (const auto& [name, value] : c->model->parameters()) {
        f.add(name);
        f.add(value);
      }
    }
    Eigen::Quaterniond q = c->T_vehicle_camera.quaternion();
    if (q.w() < 0) q.coeffs() = -q.coeffs();  // q and -q are the same rotation
    for (int i = 0; i < 4; ++i) f.add(q.coeffs()[i]);
    for (int i = 0; i < 3; ++i) f.add(c->T_vehicle_camera.translation()[i]);
    if (c->ground_homography) {
      const Eigen::Matrix3d H = *c->ground_homography / c->ground_homography->norm();
      for (int i = 0; i < 9; ++i) f.add(H(i / 3, i % 3));
    }
  }
  return f.h;
}

// ---------------------------------------------------------------------------------------------
// Building

void Lut::Taps::resize(std::size_t n) {
  dst.resize(n);
  src.resize(n);
  top.resize(n);
  bottom.resize(n);
}

Lut Lut::build(LutHeader header, std::vector<LutSample> samples) {
  const std::size_t n_src = header.sources.size();
  if (n_src == 0 || n_src > 255) throw InputError("lut: need 1..255 source cameras");
  if (header.width <= 0 || header.height <= 0 ||
      std::uint64_t(header.width) * std::uint64_t(header.height) > 0xFFFFFFFFull) {
    throw InputError("lut: bad target size");
  }
  for (const LutSource& s : header.sources) {
    if (s.width < 2 || s.height < 2) throw InputError("lut: source '" + s.name + "' too small");
  }
  const std::uint32_t n_target = std::uint32_t(header.width) * std::uint32_t(header.height);

  // Drop what cannot be sampled; bilinear needs the pixel to the right and below.
  std::erase_if(samples, [&](const LutSample& s) {
    if (s.camera >= n_src || s.target >= n_target || !(s.weight > 0.0f)) return true;
    const LutSource& src = header.sources[s.camera];
    return !(s.x >= 0.0f && s.y >= 0.0f && s.x <= float(src.width - 1) &&
             s.y <= float(src.height - 1));
  });
  // Strongest contributions first within a target, keep kMaxContributors.
  std::sort(samples.begin(), samples.end(), [](const LutSample& a, const LutSample& b) {
    return a.target != b.target ? a.target < b.target : a.weight > b.weight;
  });

  Lut lut;
  lut.header_ = std::move(header);
  const auto& sources = lut.header_.sources;
  lut.target_.reserve(samples.size());
  lut.camera_.reserve(samples.size());
  lut.src_.reserve(samples.size());
  lut.fx_.reserve(samples.size());
  lut.fy_.reserve(samples.size());
  lut.blend_.reserve(samples.size());

  auto quantize = [](float v, int size, int* i0, std::uint8_t* frac) {
    // Integer part in [0, size-2], fraction in 1/256: the last column samples at 255/256.
    int q = int(std::lround(double(v) * kSubpixelOne));
    q = std::clamp(q, 0, (size - 1) * kSubpixelOne - 1);
    *i0 = q >> kSubpixelBits;
    *frac = std::uint8_t(q & (kSubpixelOne - 1));
  };

  std::size_t i = 0;
  while (i < samples.size()) {
    std::size_t j = i;
    while (j < samples.size() && samples[j].target == samples[i].target) ++j;
    const std::size_t n = std::min<std::size_t>(j - i, kMaxContributors);
    // A camera appearing twice for one target (should not happen) keeps its first sample.
    std::array<std::size_t, kMaxContributors> idx{};
    std::size_t m = 0;
    for (std::size_t k = i; k < j && m < n; ++k) {
      bool dup = false;
      for (std::size_t t = 0; t < m; ++t) dup |= samples[idx[t]].camera == samples[k].camera;
      if (!dup) idx[m++] = k;
    }
    double sum = 0;
    for (std::size_t t = 0; t < m; ++t) sum += samples[idx[t]].weight;
    std::array<int, kMaxContributors> q{};
    int qsum = 0;
    for (std::size_t t = 0; t < m; ++t) {
      q[t] = int(std::lround(samples[idx[t]].weight / sum * kWeightOne));
      qsum += q[t];
    }
    q[0] += kWeightOne - qsum;  // exact sum; idx[0] is the strongest
    // Store in camera order.
    if (m == 2 && samples[idx[0]].camera > samples[idx[1]].camera) {
      std::swap(idx[0], idx[1]);
      std::swap(q[0], q[1]);
    }
    for (std::size_t t = 0; t < m; ++t) {
      if (q[t] <= 0) continue;
      const LutSample& s = samples[idx[t]];
      int x0, y0;
      std::uint8_t fx, fy;
      quantize(s.x, sources[s.camera].width, &x0, &fx);
      quantize(s.y, sources[s.camera].height, &y0, &fy);
      lut.target_.push_back(s.target);
      lut.camera_.push_back(s.camera);
      lut.src_.push_back(std::uint32_t(y0) * std::uint32_t(sources[s.camera].width) +
                         std::uint32_t(x0));
      lut.fx_.push_back(fx);
      lut.fy_.push_back(fy);
      lut.blend_.push_back(std::uint16_t(q[t]));
    }
    i = j;
  }
  lut.compile();
  return lut;
}

double Lut::source_x(std::size_t i) const {
  const int w = header_.sources[camera_[i]].width;
  return double(src_[i] % std::uint32_t(w)) + fx_[i] / double(kSubpixelOne);
}

double Lut::source_y(std::size_t i) const {
  const int w = header_.sources[camera_[i]].width;
  return double(src_[i] / std::uint32_t(w)) + fy_[i] / double(kSubpixelOne);
}

namespace {

// Bilinear × blend weights of one target pixel's n entries (n <= 2), 4 taps each in Q14,
// summing to exactly kWeightOne (the rounding residue goes to the largest tap).
void tap_weights(const std::uint16_t* blend, const std::uint8_t* fx, const std::uint8_t* fy,
                 int n, int (*w)[4]) {
  double exact[kMaxContributors][4];
  int sum = 0, bi = 0, bk = 0;
  for (int e = 0; e < n; ++e) {
    const double ax = fx[e] / double(kSubpixelOne), ay = fy[e] / double(kSubpixelOne);
    const double b = blend[e];
    exact[e][0] = b * (1 - ax) * (1 - ay);
    exact[e][1] = b * ax * (1 - ay);
    exact[e][2] = b * (1 - ax) * ay;
    exact[e][3] = b * ax * ay;
    for (int k = 0; k < 4; ++k) {
      w[e][k] = int(std::lround(exact[e][k]));
      sum += w[e][k];
      if (exact[e][k] > exact[bi][bk]) {
        bi = e;
        bk = k;
      }
    }
  }
  w[bi][bk] += kWeightOne - sum;
}

}  // namespace

void Lut::compile() {
  const std::size_t n_src = header_.sources.size();
  solo_ = {};
  pair_ = {};
  // Solo entries per camera, in target order; pairs in target order.
  std::vector<std::vector<std::size_t>> by_cam(n_src);
  std::size_t n_pairs = 0;
  for (std::size_t i = 0; i < target_.size();) {
    if (i + 1 < target_.size() && target_[i + 1] == target_[i]) {
      ++n_pairs;
      i += 2;
    } else {
      by_cam[camera_[i]].push_back(i);
      i += 1;
    }
  }
  // Runs of consecutive target pixels, capped so threads can share a camera's work.
  constexpr std::uint32_t kMaxRun = 1024;
  solo_.cam_runs.push_back(0);
  for (std::size_t c = 0; c < n_src; ++c) {
    for (std::size_t k = 0; k < by_cam[c].size(); ++k) {
      const std::size_t e = by_cam[c][k];
      const bool extend = k > 0 && target_[e] == target_[by_cam[c][k - 1]] + 1 &&
                          solo_.run_len.back() < kMaxRun;
      if (extend) {
        ++solo_.run_len.back();
      } else {
        solo_.run_dst.push_back(target_[e]);
        solo_.run_first.push_back(std::uint32_t(solo_.src.size()));
        solo_.run_len.push_back(1);
      }
      solo_.src.push_back(src_[e]);
      solo_.fx.push_back(fx_[e]);
      solo_.fy.push_back(fy_[e]);
    }
    solo_.cam_runs.push_back(solo_.run_dst.size());
  }

  // Runs of target pixels no entry covers: the only ones clearing has to touch.
  holes_.clear();
  const std::uint32_t n_target = std::uint32_t(header_.width) * std::uint32_t(header_.height);
  std::uint32_t next = 0;
  for (std::size_t i = 0; i <= target_.size(); ++i) {
    const std::uint32_t t = i < target_.size() ? target_[i] : n_target;
    if (t > next) holes_.push_back({next, t - next});
    next = std::max(next, t + 1);
  }

  pair_.a.resize(n_pairs);
  pair_.b.resize(n_pairs);
  pair_.cam_a.resize(n_pairs);
  pair_.cam_b.resize(n_pairs);
  auto put = [&](Taps& t, std::size_t k, std::size_t e, const int* w) {
    t.dst[k] = target_[e];
    t.src[k] = src_[e];
    t.top[k] = std::uint32_t(w[0]) | (std::uint32_t(w[1]) << 16);
    t.bottom[k] = std::uint32_t(w[2]) | (std::uint32_t(w[3]) << 16);
  };
  std::size_t p = 0;
  int w[kMaxContributors][4];
  for (std::size_t i = 0; i < target_.size();) {
    if (i + 1 < target_.size() && target_[i + 1] == target_[i]) {
      tap_weights(&blend_[i], &fx_[i], &fy_[i], 2, w);
      put(pair_.a, p, i, w[0]);
      put(pair_.b, p, i + 1, w[1]);
      pair_.cam_a[p] = camera_[i];
      pair_.cam_b[p] = camera_[i + 1];
      ++p;
      i += 2;
    } else {
      i += 1;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Applying

namespace {

struct TapPtrs {
  const std::uint32_t* __restrict dst;
  const std::uint32_t* __restrict src;
  const std::uint32_t* __restrict top;     // Q14 weights of the top-left, top-right taps
  const std::uint32_t* __restrict bottom;  // bottom-left, bottom-right
};

struct SoloPtrs {
  const std::uint32_t* __restrict src;
  const std::uint8_t* __restrict fx;
  const std::uint8_t* __restrict fy;
  const std::uint32_t* __restrict run_dst;
  const std::uint32_t* __restrict run_first;
  const std::uint32_t* __restrict run_len;
};

struct Source {
  const std::uint8_t* base;
  std::size_t stride;  // bytes per row
  std::uint32_t safe;  // entries with src < safe may use the SIMD loads (which read ahead)
  std::uint32_t gain;  // Q8
};

// Scalar bilinear of channel ch at p, Q14. The portable path, used for gray images, for the
// last pixels of an image and where SSE2 is missing.
template <int C>
inline std::uint32_t scalar_sample(const std::uint8_t* p, std::size_t stride, int ch,
                                   std::uint32_t top, std::uint32_t bottom) {
  return (top & 0xFFFFu) * p[ch] + (top >> 16) * p[ch + C] + (bottom & 0xFFFFu) * p[stride + ch] +
         (bottom >> 16) * p[stride + ch + C];
}

#if defined(__SSE2__)
// One BGR row of a 2 x 2 sample: the two neighbouring pixels interleaved per channel
// (B0 B1 G0 G1 R0 R1 ..) and multiplied-and-added with the pair of weights in one pmaddwd, so
// the three channels take a handful of instructions instead of twelve scalar loads.
inline __m128i bgr_row(const std::uint8_t* p, std::uint32_t w) {
  const __m128i x0 = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(p));
  const __m128i x1 = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(p + 3));
  const __m128i il = _mm_unpacklo_epi8(_mm_unpacklo_epi8(x0, x1), _mm_setzero_si128());
  return _mm_madd_epi16(il, _mm_set1_epi32(int(w)));
}
// SSE2 loads read 11 bytes from a row start.
constexpr std::size_t kReadAhead = 11;
#else
constexpr std::size_t kReadAhead = 0;
#endif

// Q14 sample of all channels of the 2 x 2 taps at source pixel index src into v.
template <int C>
inline void sample(const Source& s, std::uint32_t src, std::uint32_t top, std::uint32_t bottom,
                   std::uint32_t v[C]) {
  const std::uint8_t* p = s.base + std::size_t(src) * C;
#if defined(__SSE2__)
  if constexpr (C == 3) {
    if (src < s.safe) {
      const __m128i r = _mm_add_epi32(bgr_row(p, top), bgr_row(p + s.stride, bottom));
      alignas(16) std::uint32_t lanes[4];
      _mm_store_si128(reinterpret_cast<__m128i*>(lanes), r);
      v[0] = lanes[0];
      v[1] = lanes[1];
      v[2] = lanes[2];
      return;
    }
  }
#endif
  for (int ch = 0; ch < C; ++ch) v[ch] = scalar_sample<C>(p, s.stride, ch, top, bottom);
}

// Q14 tap weights from the 1/256 fractions of a solo pixel (blend weight 1), exact sum.
inline void solo_weights(std::uint32_t fx, std::uint32_t fy, std::uint32_t* top,
                         std::uint32_t* bottom) {
  const std::uint32_t wy1 = fy << (kWeightBits - kSubpixelBits), wy0 = kWeightOne - wy1;
  const std::uint32_t a = ((kSubpixelOne - fx) * wy0) >> kSubpixelBits;
  const std::uint32_t c = ((kSubpixelOne - fx) * wy1) >> kSubpixelBits;
  *top = a | ((wy0 - a) << 16);
  *bottom = c | ((wy1 - c) << 16);
}

inline std::uint8_t q14_to_u8(std::uint32_t v) { return std::uint8_t((v + (1u << 13)) >> 14); }
// Q14 value times Q8 gain → 8 bit, saturated. 255 · 2^14 · 1021 still fits 32 bits.
inline std::uint8_t q22_to_u8(std::uint32_t v) {
  return std::uint8_t(std::min<std::uint32_t>((v + (1u << 21)) >> 22, 255u));
}

#if defined(__SSE2__)
// Q14 BGR sum of the 2 x 2 taps at p (lanes 0..2).
inline __m128i bgr_sum(const std::uint8_t* p, std::size_t stride, std::uint32_t top,
                       std::uint32_t bottom) {
  return _mm_add_epi32(bgr_row(p, top), bgr_row(p + stride, bottom));
}
// Rounded and saturated to bytes: B | G << 8 | R << 16.
inline std::uint32_t pack_q14(__m128i r) {
  r = _mm_srli_epi32(_mm_add_epi32(r, _mm_set1_epi32(1 << (kWeightBits - 1))), kWeightBits);
  r = _mm_packs_epi32(r, r);
  return std::uint32_t(_mm_cvtsi128_si32(_mm_packus_epi16(r, r)));
}
#endif

// A pair of Q14 weights times a Q8 gain. Stays within pmaddwd's signed 16 bits for gains below 2
// (kSimdGainLimit); larger gains take the scalar path.
constexpr std::uint32_t kSimdGainLimit = 512;
inline std::uint32_t scale_weights(std::uint32_t w, std::uint32_t gain) {
  return (((w & 0xFFFFu) * gain) >> 8) | ((((w >> 16) * gain) >> 8) << 16);
}

template <int C, bool kGain>
void run_solo(const Source& s, const SoloPtrs& t, std::uint8_t* __restrict out,
              std::size_t run_begin, std::size_t run_end) {
  std::uint32_t v[C], top, bottom;
  for (std::size_t r = run_begin; r < run_end; ++r) {
    std::uint8_t* __restrict o = out + std::size_t(t.run_dst[r]) * C;
    const std::size_t first = t.run_first[r], n = t.run_len[r];
    const std::uint32_t* __restrict src = t.src + first;
    const std::uint8_t* __restrict fx = t.fx + first;
    const std::uint8_t* __restrict fy = t.fy + first;
    std::size_t k = 0;
#if defined(__SSE2__)
    if constexpr (C == 3) {
      if (!kGain || s.gain < kSimdGainLimit) {
        // Within a run the target pixels are consecutive: a 4-byte store whose last byte the
        // next pixel overwrites; the run's last pixel takes the general path below.
        for (; k + 1 < n && src[k] < s.safe; ++k) {
          solo_weights(fx[k], fy[k], &top, &bottom);
          if constexpr (kGain) {
            top = scale_weights(top, s.gain);
            bottom = scale_weights(bottom, s.gain);
          }
          const std::uint32_t px = pack_q14(bgr_sum(s.base + std::size_t(src[k]) * 3, s.stride,
                                                    top, bottom));
          std::memcpy(o + k * 3, &px, 4);
        }
      }
    }
#endif
    for (; k < n; ++k) {
      solo_weights(fx[k], fy[k], &top, &bottom);
      sample<C>(s, src[k], top, bottom, v);
      for (int ch = 0; ch < C; ++ch) {
        o[k * C + ch] = kGain ? q22_to_u8(v[ch] * s.gain) : q14_to_u8(v[ch]);
      }
    }
  }
}

template <int C, bool kGain>
void run_pairs(const Source* srcs, const std::uint8_t* __restrict cam_a,
               const std::uint8_t* __restrict cam_b, const TapPtrs& a, const TapPtrs& b,
               std::uint8_t* __restrict out, std::size_t begin, std::size_t end) {
  std::uint32_t va[C], vb[C];
  for (std::size_t i = begin; i < end; ++i) {
    const Source& sa = srcs[cam_a[i]];
    const Source& sb = srcs[cam_b[i]];
    std::uint8_t* o = out + std::size_t(a.dst[i]) * C;
#if defined(__SSE2__)
    if constexpr (C == 3) {
      if (a.src[i] < sa.safe && b.src[i] < sb.safe &&
          (!kGain || (sa.gain < kSimdGainLimit && sb.gain < kSimdGainLimit))) {
        std::uint32_t ta = a.top[i], ba = a.bottom[i], tb = b.top[i], bb = b.bottom[i];
        if constexpr (kGain) {
          ta = scale_weights(ta, sa.gain);
          ba = scale_weights(ba, sa.gain);
          tb = scale_weights(tb, sb.gain);
          bb = scale_weights(bb, sb.gain);
        }
        const __m128i r =
            _mm_add_epi32(bgr_sum(sa.base + std::size_t(a.src[i]) * 3, sa.stride, ta, ba),
                          bgr_sum(sb.base + std::size_t(b.src[i]) * 3, sb.stride, tb, bb));
        const std::uint32_t px = pack_q14(r);
        o[0] = std::uint8_t(px);
        o[1] = std::uint8_t(px >> 8);
        o[2] = std::uint8_t(px >> 16);
        continue;
      }
    }
#endif
    sample<C>(sa, a.src[i], a.top[i], a.bottom[i], va);
    sample<C>(sb, b.src[i], b.top[i], b.bottom[i], vb);
    for (int ch = 0; ch < C; ++ch) {
      o[ch] = kGain ? q22_to_u8(va[ch] * sa.gain + vb[ch] * sb.gain) : q14_to_u8(va[ch] + vb[ch]);
    }
  }
}

// Calls f(begin, end) over [begin, end), split across threads in row-sized chunks.
template <typename F>
void for_range(std::size_t begin, std::size_t end, bool parallel, std::size_t grain, F&& f) {
  if (begin >= end) return;
  if (!parallel || end - begin < 2 * grain) {
    f(begin, end);
    return;
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(begin, end, grain),
                    [&](const tbb::blocked_range<std::size_t>& r) { f(r.begin(), r.end()); });
}

}  // namespace

void Lut::check_sources(std::span<const cv::Mat> sources, const std::string& what) const {
  if (sources.size() != header_.sources.size()) {
    throw InputError(what + ": table needs " + std::to_string(header_.sources.size()) +
                     " images, got " + std::to_string(sources.size()));
  }
  for (std::size_t c = 0; c < sources.size(); ++c) {
    const LutSource& s = header_.sources[c];
    const cv::Mat& m = sources[c];
    if (m.empty()) throw InputError(what + ": image for camera '" + s.name + "' is empty");
    if (m.cols != s.width || m.rows != s.height) {
      throw InputError(what + ": camera '" + s.name + "' image is " + std::to_string(m.cols) +
                       "x" + std::to_string(m.rows) + " but the table was built for " +
                       std::to_string(s.width) + "x" + std::to_string(s.height));
    }
    if (m.depth() != CV_8U || (m.channels() != 1 && m.channels() != 3) ||
        m.type() != sources[0].type()) {
      throw InputError(what + ": camera '" + s.name +
                       "' image must be 8-bit gray or BGR, like the others");
    }
  }
}

void Lut::check_rig(const camera::Rig& rig, const std::string& what) const {
  const std::uint64_t h = rig_hash(rig);
  if (rig.name != header_.rig_name || h != header_.rig_hash) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
    char mine[64];
    std::snprintf(mine, sizeof mine, "%016llx",
                  static_cast<unsigned long long>(header_.rig_hash));
    throw InputError(what + ": table was built for rig '" + header_.rig_name + "' (hash " +
                     mine + "), not for rig '" + rig.name + "' (hash " + buf +
                     "); rebuild it");
  }
  for (const LutSource& s : header_.sources) {
    const camera::RigCamera* c = rig.find(s.name);
    if (!c || !c->model || c->model->width() != s.width || c->model->height() != s.height) {
      throw InputError(what + ": camera '" + s.name + "' of the table does not match the rig");
    }
  }
}

template <int C>
void Lut::apply_impl(std::span<const cv::Mat> sources, cv::Mat* out,
                     const ApplyOptions& opt) const {
  const std::size_t n_src = sources.size();
  const bool use_gain = !opt.gains.empty();
  if (use_gain && opt.gains.size() != n_src) {
    throw InputError("lut: need one gain per camera (" + std::to_string(n_src) + ")");
  }
  // The tables index pixels as y * width + x, which needs continuous rows.
  std::vector<cv::Mat> owned;
  owned.reserve(n_src);
  std::vector<Source> src(n_src);
  for (std::size_t c = 0; c < n_src; ++c) {
    const cv::Mat* m = &sources[c];
    if (!m->isContinuous()) {
      owned.push_back(m->clone());
      m = &owned.back();
    }
    const std::size_t stride = std::size_t(m->cols) * C;
    const std::size_t bytes = stride * std::size_t(m->rows);
    // The SIMD path reads kReadAhead bytes from offset src * C + stride.
    const std::size_t safe =
        bytes > stride + kReadAhead ? (bytes - stride - kReadAhead) / C + 1 : 0;
    const double g = use_gain ? std::clamp(opt.gains[c], 0.0, 3.99) : 1.0;
    src[c] = {m->ptr<std::uint8_t>(), stride, std::uint32_t(std::min<std::size_t>(safe, 0xFFFFFFFFu)),
              std::uint32_t(std::lround(g * 256.0))};
  }

  // The output is addressed as one block too; a view into a larger image gets its own buffer.
  if (!out->isContinuous()) out->release();
  out->create(header_.height, header_.width, CV_8UC(C));
  if (opt.clear) {
    // Only the uncovered pixels; every covered one is written below.
    std::uint8_t fill[4];
    for (int ch = 0; ch < C; ++ch) fill[ch] = cv::saturate_cast<std::uint8_t>(opt.fill[ch]);
    std::uint8_t* base = out->ptr<std::uint8_t>();
    for (const auto& [start, len] : holes_) {
      std::uint8_t* q = base + std::size_t(start) * C;
      if (C == 1 || (fill[0] == fill[1] && fill[1] == fill[2])) {
        std::memset(q, fill[0], std::size_t(len) * C);
      } else {
        for (std::uint32_t k = 0; k < len; ++k) std::memcpy(q + std::size_t(k) * C, fill, C);
      }
    }
  }
  std::uint8_t* o = out->ptr<std::uint8_t>();
  const std::size_t grain = std::max<std::size_t>(std::size_t(header_.width), 1024);

  const SoloPtrs solo{solo_.src.data(),     solo_.fx.data(),        solo_.fy.data(),
                      solo_.run_dst.data(), solo_.run_first.data(), solo_.run_len.data()};
  for (std::size_t c = 0; c < n_src; ++c) {
    // Runs are at most 1024 pixels: a few rows' worth of work per chunk.
    for_range(solo_.cam_runs[c], solo_.cam_runs[c + 1], opt.parallel, 16,
              [&](std::size_t b, std::size_t e) {
                if (use_gain) {
                  run_solo<C, true>(src[c], solo, o, b, e);
                } else {
                  run_solo<C, false>(src[c], solo, o, b, e);
                }
              });
  }
  const Taps& A = pair_.a;
  const Taps& B = pair_.b;
  const TapPtrs pa{A.dst.data(), A.src.data(), A.top.data(), A.bottom.data()};
  const TapPtrs pb{B.dst.data(), B.src.data(), B.top.data(), B.bottom.data()};
  for_range(0, A.size(), opt.parallel, grain, [&](std::size_t b, std::size_t e) {
    if (use_gain) {
      run_pairs<C, true>(src.data(), pair_.cam_a.data(), pair_.cam_b.data(), pa, pb, o, b, e);
    } else {
      run_pairs<C, false>(src.data(), pair_.cam_a.data(), pair_.cam_b.data(), pa, pb, o, b, e);
    }
  });
}

void Lut::apply(std::span<const cv::Mat> sources, cv::Mat* out, const ApplyOptions& opt) const {
  if (header_.sources.empty()) throw InputError("lut apply: empty table (build or load one)");
  check_sources(sources, "lut apply");
  if (sources[0].channels() == 1) {
    apply_impl<1>(sources, out, opt);
  } else {
    apply_impl<3>(sources, out, opt);
  }
}

cv::Mat Lut::apply(std::span<const cv::Mat> sources, const ApplyOptions& opt) const {
  cv::Mat out;
  apply(sources, &out, opt);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Gains

std::vector<double> estimate_gains(const Lut& lut, std::span<const cv::Mat> sources) {
  lut.check_sources(sources, "estimate_gains");
  const std::size_t n = sources.size();
  auto sample = [&](std::size_t e) {
    const cv::Mat& m = sources[lut.camera(e)];
    const int ch = m.channels();
    const int w = m.cols;
    const std::uint32_t s = lut.source_index(e);
    const int x0 = int(s % std::uint32_t(w)), y0 = int(s / std::uint32_t(w));
    const double fx = lut.fraction_x(e) / double(kSubpixelOne);
    const double fy = lut.fraction_y(e) / double(kSubpixelOne);
    double v = 0;
    for (int c = 0; c < ch; ++c) {
      auto at = [&](int x, int y) { return double(m.ptr<std::uint8_t>(y)[x * ch + c]); };
      v += (1 - fy) * ((1 - fx) * at(x0, y0) + fx * at(x0 + 1, y0)) +
           fy * ((1 - fx) * at(x0, y0 + 1) + fx * at(x0 + 1, y0 + 1));
    }
    return v / ch;
  };
  // Mean intensity of each camera in each pairwise overlap.
  struct Acc {
    double si = 0, sj = 0, cnt = 0;
  };
  std::map<std::pair<int, int>, Acc> acc;
  for (std::size_t e = 0; e + 1 < lut.size(); ++e) {
    if (lut.target(e + 1) != lut.target(e)) continue;
    Acc& a = acc[{lut.camera(e), lut.camera(e + 1)}];
    a.si += sample(e);
    a.sj += sample(e + 1);
    a.cnt += 1;
    ++e;
  }
  // Brown & Lowe's gain compensation: overlap means should agree, gains stay near 1. Their
  // sigma_g = 0.1 would undo a third of a real exposure difference; 1.0 only fixes the scale.
  constexpr double kSigmaN = 10.0, kSigmaG = 1.0;
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(Eigen::Index(n), Eigen::Index(n));
  Eigen::VectorXd b = Eigen::VectorXd::Zero(Eigen::Index(n));
  for (const auto& [key, a] : acc) {
    const auto [i, j] = key;
    const double mi = a.si / a.cnt, mj = a.sj / a.cnt, N = a.cnt;
    A(i, i) += N * mi * mi / (kSigmaN * kSigmaN) + N / (kSigmaG * kSigmaG);
    A(j, j) += N * mj * mj / (kSigmaN * kSigmaN) + N / (kSigmaG * kSigmaG);
    A(i, j) -= N * mi * mj / (kSigmaN * kSigmaN);
    A(j, i) -= N * mi * mj / (kSigmaN * kSigmaN);
    b(i) += N / (kSigmaG * kSigmaG);
    b(j) += N / (kSigmaG * kSigmaG);
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (A(Eigen::Index(i), Eigen::Index(i)) == 0.0) {
      A(Eigen::Index(i), Eigen::Index(i)) = 1.0;
      b(Eigen::Index(i)) = 1.0;
    }
  }
  const Eigen::VectorXd g = A.ldlt().solve(b);
  std::vector<double> out(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = std::clamp(g(Eigen::Index(i)), 0.25, 3.99);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Files: little-endian, see docs/surround.md.

namespace {

constexpr char kMagic[8] = {'V', 'A', 'L', 'E', 'T', 'L', 'U', 'T'};

class Writer {
 public:
  template <typename T>
  void pod(const T& v) {
    raw(&v, sizeof v);
  }
  void str(const std::string& s) {
    pod(std::uint32_t(s.size()));
    raw(s.data(), s.size());
  }
  template <typename T>
  void vec(const std::vector<T>& v) {
    raw(v.data(), v.size() * sizeof(T));
  }
  void raw(const void* p, std::size_t n) {
    const auto* c = static_cast<const char*>(p);
    buf_.insert(buf_.end(), c, c + n);
  }
  const std::vector<char>& buffer() const { return buf_; }

 private:
  std::vector<char> buf_;
};

class Reader {
 public:
  Reader(const std::vector<char>& buf, std::string what) : buf_(buf), what_(std::move(what)) {}
  template <typename T>
  T pod() {
    T v;
    raw(&v, sizeof v);
    return v;
  }
  std::string str() {
    const auto n = pod<std::uint32_t>();
    if (n > 4096) fail("corrupt header (string length " + std::to_string(n) + ")");
    std::string s(n, '\0');
    raw(s.data(), n);
    return s;
  }
  template <typename T>
  void vec(std::vector<T>* v, std::size_t n) {
    v->resize(n);
    raw(v->data(), n * sizeof(T));
  }
  void raw(void* p, std::size_t n) {
    if (n > buf_.size() - pos_) fail("truncated file");
    std::memcpy(p, buf_.data() + pos_, n);
    pos_ += n;
  }
  std::size_t pos() const { return pos_; }
  [[noreturn]] void fail(const std::string& msg) const { throw InputError(what_ + ": " + msg); }

 private:
  const std::vector<char>& buf_;
  std::string what_;
  std::size_t pos_ = 0;
};

}  // namespace

void Lut::save(const std::filesystem::path& path) const {
  Writer w;
  w.raw(kMagic, sizeof kMagic);
  w.pod(kFileVersion);
  w.pod(std::uint32_t(header_.kind));
  w.str(header_.rig_name);
  w.pod(header_.rig_hash);
  w.str(header_.description);
  w.pod(std::int32_t(header_.width));
  w.pod(std::int32_t(header_.height));
  w.pod(std::uint32_t(header_.sources.size()));
  for (const LutSource& s : header_.sources) {
    w.str(s.name);
    w.pod(std::int32_t(s.width));
    w.pod(std::int32_t(s.height));
  }
  w.pod(std::uint32_t(header_.rois.size()));
  for (const cv::Rect& r : header_.rois) {
    for (int v : {r.x, r.y, r.width, r.height}) w.pod(std::int32_t(v));
  }
  w.pod(std::uint64_t(size()));
  w.vec(target_);
  w.vec(camera_);
  w.vec(src_);
  w.vec(fx_);
  w.vec(fy_);
  w.vec(blend_);
  Fnv f;
  f.add(w.buffer().data(), w.buffer().size());
  w.pod(f.h);

  std::ofstream os(path, std::ios::binary | std::ios::trunc);
  if (!os) throw InputError(path.string() + ": cannot open for writing");
  os.write(w.buffer().data(), std::streamsize(w.buffer().size()));
  if (!os) throw InputError(path.string() + ": write failed");
}

Lut Lut::load(const std::filesystem::path& path) {
  const std::string what = path.string();
  std::ifstream is(path, std::ios::binary);
  if (!is) throw InputError(what + ": cannot open LUT file");
  std::vector<char> buf((std::istreambuf_iterator<char>(is)), std::istreambuf_iterator<char>());
  Reader r(buf, what);
  char magic[8];
  r.raw(magic, sizeof magic);
  if (std::memcmp(magic, kMagic, sizeof magic) != 0) r.fail("not a valet LUT file (bad magic)");
  const auto version = r.pod<std::uint32_t>();
  if (version != kFileVersion) {
    r.fail("LUT file version " + std::to_string(version) + ", this build reads version " +
           std::to_string(kFileVersion) + "; rebuild the table");
  }
  if (buf.size() < 8 + sizeof(std::uint64_t)) r.fail("truncated file");
  {
    Fnv f;
    f.add(buf.data(), buf.size() - sizeof(std::uint64_t));
    std::uint64_t stored;
    std::memcpy(&stored, buf.data() + buf.size() - sizeof stored, sizeof stored);
    if (stored != f.h) r.fail("checksum mismatch (corrupt or truncated file)");
  }
  LutHeader h;
  const auto kind = r.pod<std::uint32_t>();
  if (kind < 1 || kind > 4) r.fail("unknown view kind " + std::to_string(kind));
  h.kind = ViewKind(kind);
  h.rig_name = r.str();
  h.rig_hash = r.pod<std::uint64_t>();
  h.description = r.str();
  h.width = r.pod<std::int32_t>();
  h.height = r.pod<std::int32_t>();
  if (h.width <= 0 || h.height <= 0 || h.width > 32768 || h.height > 32768) {
    r.fail("bad target size");
  }
  const auto n_src = r.pod<std::uint32_t>();
  if (n_src == 0 || n_src > 255) r.fail("bad number of sources");
  for (std::uint32_t i = 0; i < n_src; ++i) {
    LutSource s;
    s.name = r.str();
    s.width = r.pod<std::int32_t>();
    s.height = r.pod<std::int32_t>();
    if (s.width < 2 || s.height < 2 || s.width > 32768 || s.height > 32768) {
      r.fail("bad size of source '" + s.name + "'");
    }
    h.sources.push_back(s);
  }
  const auto n_roi = r.pod<std::uint32_t>();
  if (n_roi > 4096) r.fail("bad number of ROIs");
  for (std::uint32_t i = 0; i < n_roi; ++i) {
    cv::Rect rc;
    rc.x = r.pod<std::int32_t>();
    rc.y = r.pod<std::int32_t>();
    rc.width = r.pod<std::int32_t>();
    rc.height = r.pod<std::int32_t>();
    h.rois.push_back(rc);
  }
  const auto n = r.pod<std::uint64_t>();
  const std::uint64_t n_target = std::uint64_t(h.width) * std::uint64_t(h.height);
  if (n > n_target * kMaxContributors) r.fail("bad number of entries");
  Lut lut;
  lut.header_ = std::move(h);
  r.vec(&lut.target_, n);
  r.vec(&lut.camera_, n);
  r.vec(&lut.src_, n);
  r.vec(&lut.fx_, n);
  r.vec(&lut.fy_, n);
  r.vec(&lut.blend_, n);
  if (r.pos() + sizeof(std::uint64_t) != buf.size()) r.fail("unexpected data after the table");
  // Every index is checked once here so apply() can trust them.
  std::uint32_t sum = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (lut.target_[i] >= n_target || (i > 0 && lut.target_[i] < lut.target_[i - 1])) {
      r.fail("entry " + std::to_string(i) + ": bad target index");
    }
    if (lut.camera_[i] >= n_src) r.fail("entry " + std::to_string(i) + ": bad camera index");
    const LutSource& s = lut.header_.sources[lut.camera_[i]];
    const std::uint32_t x0 = lut.src_[i] % std::uint32_t(s.width);
    const std::uint32_t y0 = lut.src_[i] / std::uint32_t(s.width);
    if (x0 + 1 >= std::uint32_t(s.width) || y0 + 1 >= std::uint32_t(s.height)) {
      r.fail("entry " + std::to_string(i) + ": source position outside the image");
    }
    const bool first = i == 0 || lut.target_[i] != lut.target_[i - 1];
    sum = first ? lut.blend_[i] : sum + lut.blend_[i];
    const bool last = i + 1 == n || lut.target_[i + 1] != lut.target_[i];
    if (i >= 2 && lut.target_[i - 2] == lut.target_[i]) {
      r.fail("entry " + std::to_string(i) + ": more than two cameras for one pixel");
    }
    if (last && sum != kWeightOne) {
      r.fail("entry " + std::to_string(i) + ": weights do not sum to 1");
    }
  }
  lut.compile();
  return lut;
}

}  // namespace valet::surround
