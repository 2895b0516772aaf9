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
  w00.resize(n);
  w01.resize(n);
  w10.resize(n);
  w11.resize(n);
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

// Bilinear weights times the blend weight, in Q14, summing exactly to `blend`.
std::array<std::uint16_t, 4> tap_weights(int blend, int fx, int fy) {
  const int gx = kSubpixelOne - fx, gy = kSubpixelOne - fy;
  const std::array<int, 4> bil{gx * gy, fx * gy, gx * fy, fx * fy};  // sum 65536
  std::array<int, 4> w{};
  int sum = 0, big = 0;
  for (int k = 0; k < 4; ++k) {
    w[k] = int((std::int64_t(bil[k]) * blend + (1 << 15)) >> 16);
    sum += w[k];
    if (bil[k] > bil[big]) big = k;
  }
  w[big] += blend - sum;
  return {std::uint16_t(w[0]), std::uint16_t(w[1]), std::uint16_t(w[2]), std::uint16_t(w[3])};
}

}  // namespace

void Lut::compile() {
  const std::size_t n_src = header_.sources.size();
  solo_ = {};
  pair_ = {};
  solo_begin_.assign(n_src + 1, 0);
  // Count solo pixels per camera and pairs.
  std::size_t n_pairs = 0;
  for (std::size_t i = 0; i < target_.size();) {
    if (i + 1 < target_.size() && target_[i + 1] == target_[i]) {
      ++n_pairs;
      i += 2;
    } else {
      ++solo_begin_[camera_[i] + 1];
      i += 1;
    }
  }
  std::partial_sum(solo_begin_.begin(), solo_begin_.end(), solo_begin_.begin());
  solo_.resize(solo_begin_.back());
  pair_.a.resize(n_pairs);
  pair_.b.resize(n_pairs);
  pair_.cam_a.resize(n_pairs);
  pair_.cam_b.resize(n_pairs);

  auto put = [&](Taps& t, std::size_t k, std::size_t e) {
    const auto w = tap_weights(blend_[e], fx_[e], fy_[e]);
    t.dst[k] = target_[e];
    t.src[k] = src_[e];
    t.w00[k] = w[0];
    t.w01[k] = w[1];
    t.w10[k] = w[2];
    t.w11[k] = w[3];
  };
  std::vector<std::size_t> fill(solo_begin_.begin(), solo_begin_.end() - 1);
  std::size_t p = 0;
  for (std::size_t i = 0; i < target_.size();) {
    if (i + 1 < target_.size() && target_[i + 1] == target_[i]) {
      put(pair_.a, p, i);
      put(pair_.b, p, i + 1);
      pair_.cam_a[p] = camera_[i];
      pair_.cam_b[p] = camera_[i + 1];
      ++p;
      i += 2;
    } else {
      put(solo_, fill[camera_[i]]++, i);
      i += 1;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Applying

namespace {

// The inner loops. Plain indexed loops over structure-of-arrays with restrict pointers and a
// compile-time channel count, so the compiler unrolls the channels and keeps everything in
// registers; the source reads are gathers, which bound the speed.
template <int C, bool kGain>
void run_solo(const std::uint8_t* __restrict s, std::size_t stride, const std::uint32_t* __restrict dst,
              const std::uint32_t* __restrict src, const std::uint16_t* __restrict w00,
              const std::uint16_t* __restrict w01, const std::uint16_t* __restrict w10,
              const std::uint16_t* __restrict w11, std::uint32_t gain, std::uint8_t* __restrict out,
              std::size_t begin, std::size_t end) {
  for (std::size_t i = begin; i < end; ++i) {
    const std::uint8_t* p = s + std::size_t(src[i]) * C;
    std::uint8_t* o = out + std::size_t(dst[i]) * C;
    const std::uint32_t a = w00[i], b = w01[i], c = w10[i], d = w11[i];
    for (int ch = 0; ch < C; ++ch) {
      const std::uint32_t v =
          a * p[ch] + b * p[ch + C] + c * p[stride + ch] + d * p[stride + ch + C];
      if constexpr (kGain) {
        o[ch] = std::uint8_t(std::min<std::uint32_t>((v * gain + (1u << 21)) >> 22, 255u));
      } else {
        o[ch] = std::uint8_t((v + (1u << 13)) >> 14);
      }
    }
  }
}

template <int C, bool kGain>
void run_pairs(const std::uint8_t* const* base, const std::size_t* stride,
               const std::uint32_t* gains, const std::uint8_t* __restrict cam_a,
               const std::uint8_t* __restrict cam_b, const std::uint32_t* __restrict dst,
               const std::uint32_t* __restrict src_a, const std::uint16_t* __restrict a00,
               const std::uint16_t* __restrict a01, const std::uint16_t* __restrict a10,
               const std::uint16_t* __restrict a11, const std::uint32_t* __restrict src_b,
               const std::uint16_t* __restrict b00, const std::uint16_t* __restrict b01,
               const std::uint16_t* __restrict b10, const std::uint16_t* __restrict b11,
               std::uint8_t* __restrict out, std::size_t begin, std::size_t end) {
  for (std::size_t i = begin; i < end; ++i) {
    const std::size_t sa = stride[cam_a[i]], sb = stride[cam_b[i]];
    const std::uint8_t* p = base[cam_a[i]] + std::size_t(src_a[i]) * C;
    const std::uint8_t* q = base[cam_b[i]] + std::size_t(src_b[i]) * C;
    std::uint8_t* o = out + std::size_t(dst[i]) * C;
    for (int ch = 0; ch < C; ++ch) {
      std::uint32_t va = a00[i] * p[ch] + a01[i] * p[ch + C] + a10[i] * p[sa + ch] +
                         a11[i] * p[sa + ch + C];
      std::uint32_t vb = b00[i] * q[ch] + b01[i] * q[ch + C] + b10[i] * q[sb + ch] +
                         b11[i] * q[sb + ch + C];
      if constexpr (kGain) {
        // Q14 * Q8 each; the sum of both fits 32 bits for gains up to 4.
        const std::uint32_t v = va * gains[cam_a[i]] + vb * gains[cam_b[i]];
        o[ch] = std::uint8_t(std::min<std::uint32_t>((v + (1u << 21)) >> 22, 255u));
      } else {
        o[ch] = std::uint8_t((va + vb + (1u << 13)) >> 14);
      }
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
  // The tables index pixels as y * width + x, which needs continuous rows.
  std::vector<cv::Mat> owned;
  std::vector<const std::uint8_t*> base(n_src);
  std::vector<std::size_t> stride(n_src);
  for (std::size_t c = 0; c < n_src; ++c) {
    const cv::Mat* m = &sources[c];
    if (!m->isContinuous()) {
      owned.push_back(m->clone());
      m = &owned.back();
    }
    base[c] = m->ptr<std::uint8_t>();
    stride[c] = std::size_t(m->cols) * C;
  }
  const bool use_gain = !opt.gains.empty();
  if (use_gain && opt.gains.size() != n_src) {
    throw InputError("lut: need one gain per camera (" + std::to_string(n_src) + ")");
  }
  std::vector<std::uint32_t> gq(n_src, 256);
  for (std::size_t c = 0; use_gain && c < n_src; ++c) {
    gq[c] = std::uint32_t(std::lround(std::clamp(opt.gains[c], 0.0, 3.99) * 256.0));
  }

  out->create(header_.height, header_.width, CV_8UC(C));
  if (opt.clear) out->setTo(opt.fill);
  std::uint8_t* o = out->ptr<std::uint8_t>();
  const std::size_t grain = std::max<std::size_t>(std::size_t(header_.width), 1024);

  for (std::size_t c = 0; c < n_src; ++c) {
    for_range(solo_begin_[c], solo_begin_[c + 1], opt.parallel, grain,
              [&](std::size_t b, std::size_t e) {
                if (use_gain) {
                  run_solo<C, true>(base[c], stride[c], solo_.dst.data(), solo_.src.data(),
                                    solo_.w00.data(), solo_.w01.data(), solo_.w10.data(),
                                    solo_.w11.data(), gq[c], o, b, e);
                } else {
                  run_solo<C, false>(base[c], stride[c], solo_.dst.data(), solo_.src.data(),
                                     solo_.w00.data(), solo_.w01.data(), solo_.w10.data(),
                                     solo_.w11.data(), 256, o, b, e);
                }
              });
  }
  const PairTaps& P = pair_;
  for_range(0, P.a.size(), opt.parallel, grain, [&](std::size_t b, std::size_t e) {
    auto run = use_gain ? &run_pairs<C, true> : &run_pairs<C, false>;
    run(base.data(), stride.data(), gq.data(), P.cam_a.data(), P.cam_b.data(), P.a.dst.data(),
        P.a.src.data(), P.a.w00.data(), P.a.w01.data(), P.a.w10.data(), P.a.w11.data(),
        P.b.src.data(), P.b.w00.data(), P.b.w01.data(), P.b.w10.data(), P.b.w11.data(), o, b, e);
  });
}

void Lut::apply(std::span<const cv::Mat> sources, cv::Mat* out, const ApplyOptions& opt) const {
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
