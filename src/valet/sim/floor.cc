#include "valet/sim/floor.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>

namespace valet::sim {
namespace {

// Smooth noise with features about `cell` texels wide: a random grid upsampled bicubically.
cv::Mat smooth_noise(int w, int h, double cell, cv::RNG& rng) {
  const int gw = std::max(2, static_cast<int>(w / cell) + 3);
  const int gh = std::max(2, static_cast<int>(h / cell) + 3);
  cv::Mat g(gh, gw, CV_32F);
  rng.fill(g, cv::RNG::NORMAL, 0.0, 1.0);
  cv::Mat up;
  cv::resize(g, up, cv::Size(static_cast<int>((gw - 1) * cell), static_cast<int>((gh - 1) * cell)),
             0, 0, cv::INTER_CUBIC);
  return up(cv::Rect(static_cast<int>(cell), static_cast<int>(cell), w, h)).clone();
}

// Sum of octaves from `coarse` down to `fine` texels; roughly unit variance.
cv::Mat fbm(int w, int h, double coarse, double fine, cv::RNG& rng) {
  cv::Mat acc = cv::Mat::zeros(h, w, CV_32F);
  double amp = 1.0, total = 0.0;
  for (double cell = coarse; cell >= fine; cell /= 2.0) {
    acc += smooth_noise(w, h, std::max(1.0, cell), rng) * amp;
    total += amp * amp;
    amp *= 0.6;
  }
  return acc / std::sqrt(total);
}

cv::Vec3f base_color(const FloorSpec& f) {
  if (f.color.minCoeff() >= 0) return cv::Vec3f(f.color.x(), f.color.y(), f.color.z());
  if (f.material == "concrete") return {0.60f, 0.59f, 0.56f};
  if (f.material == "epoxy") return {0.55f, 0.58f, 0.56f};
  if (f.material == "pavers") return {0.56f, 0.46f, 0.41f};
  return {0.32f, 0.32f, 0.33f};  // asphalt
}

}  // namespace

FloorTexture::FloorTexture(const World& world) {
  const Scenario& s = world.scenario;
  const double scale = std::clamp(s.car_size.y() / 1.8, 0.3, 2.0);
  const double margin =
      std::clamp(0.25 * std::max(s.extent[2] - s.extent[0], s.extent[3] - s.extent[1]), 2.0, 12.0);
  x0_ = s.extent[0] - margin;
  y0_ = s.extent[1] - margin;
  const double w_m = s.extent[2] - s.extent[0] + 2 * margin;
  const double h_m = s.extent[3] - s.extent[1] + 2 * margin;
  texel_ = s.floor.texel > 0 ? s.floor.texel : 0.012 * scale;
  texel_ = std::max(texel_, std::sqrt(w_m * h_m / 6.0e6));  // memory cap
  inv_texel_ = static_cast<float>(1.0 / texel_);
  for (int i = 0; i < 256; ++i) lin_[i] = static_cast<float>(std::pow(i / 255.0, 2.2));
  const int W = static_cast<int>(std::ceil(w_m / texel_));
  const int H = static_cast<int>(std::ceil(h_m / texel_));
  albedo_.create(H, W, CV_8UC3);
  irr_.create(H, W, CV_32F);
  bake_albedo(world);
  bake_light(world);
  // Pack albedo and irradiance (0..2 in alpha) and build the mip chain.
  cv::Mat a8;
  irr_.convertTo(a8, CV_8U, 127.5);
  std::vector<cv::Mat> ch;
  cv::split(albedo_, ch);
  ch.push_back(a8);
  cv::Mat l0;
  cv::merge(ch, l0);
  levels_.push_back(l0);
  while (levels_.back().cols > 8 && levels_.back().rows > 8) {
    cv::Mat next;
    cv::pyrDown(levels_.back(), next);
    levels_.push_back(next);
  }
  albedo_.release();
  irr_.release();
}

void FloorTexture::bake_albedo(const World& world) {
  const Scenario& s = world.scenario;
  const FloorSpec& f = s.floor;
  const double scale = std::clamp(s.car_size.y() / 1.8, 0.3, 2.0);
  const int W = albedo_.cols, H = albedo_.rows;
  const double t = texel_;
  cv::RNG rng(static_cast<uint64_t>(s.seed) * 1000003ull + 11);
  const float k = static_cast<float>(f.texture);
  const cv::Vec3f base = base_color(f);
  // Luminance modulation: broad mottling plus grain at the texel scale.
  cv::Mat lum = fbm(W, H, 2.5 / t, std::max(2.0, 0.15 / t), rng);
  float mottle = 0.07f, grain = 0.05f;
  if (f.material == "asphalt") mottle = 0.09f, grain = 0.14f;
  if (f.material == "concrete") mottle = 0.07f, grain = 0.04f;
  if (f.material == "epoxy") mottle = 0.04f, grain = 0.012f;
  if (f.material == "pavers") mottle = 0.05f, grain = 0.05f;
  lum = 1.0f + lum * (mottle * k);
  cv::Mat g(H, W, CV_32F);
  rng.fill(g, cv::RNG::NORMAL, 0.0, 1.0);
  lum += g * (grain * k);
  if (f.material == "asphalt") {
    // Light aggregate specks.
    cv::Mat u(H, W, CV_32F);
    rng.fill(u, cv::RNG::UNIFORM, 0.0, 1.0);
    cv::Mat specks = (u > 0.985f) / 255.0f;
    specks.convertTo(specks, CV_32F, 0.35 * k);
    lum += specks;
  }
  cv::Mat tint = cv::Mat::zeros(H, W, CV_32F);  // -1 cooler .. +1 warmer
  if (f.material == "concrete" || f.material == "epoxy") {
    // Slab joints (concrete saw cuts, epoxy bay seams).
    const double tile = f.tile > 0 ? f.tile : (f.material == "concrete" ? 4.0 : 8.0) * scale;
    const int lw = std::max(1, static_cast<int>(std::round(0.008 / t)));
    const float dark = f.material == "concrete" ? 0.55f : 0.8f;
    for (double x = std::fmod(s.extent[0] - x0_, tile); x < W * t; x += tile) {
      const int px = static_cast<int>(x / t);
      cv::Mat col = lum.colRange(std::max(0, px), std::min(W, px + lw));
      col *= dark;
    }
    for (double y = std::fmod(s.extent[1] - y0_, tile); y < H * t; y += tile) {
      const int py = static_cast<int>(y / t);
      cv::Mat row = lum.rowRange(std::max(0, py), std::min(H, py + lw));
      row *= dark;
    }
  }
  if (f.material == "pavers") {
    // Running-bond bricks, each with its own tone, separated by dark joints.
    const double bw = (f.tile > 0 ? f.tile : 0.22 * scale), bh = bw / 2;
    const double joint = std::max(t, 0.006 * scale);
    std::mt19937 r(static_cast<uint32_t>(s.seed) + 99);
    std::normal_distribution<float> N(0, 1);
    const int nx = static_cast<int>(W * t / bw) + 2, ny = static_cast<int>(H * t / bh) + 2;
    cv::Mat tone(ny, nx, CV_32F), warm(ny, nx, CV_32F);
    for (int i = 0; i < ny * nx; ++i) {
      tone.at<float>(i) = 1.0f + 0.12f * k * N(r);
      warm.at<float>(i) = 0.5f * N(r);
    }
    for (int y = 0; y < H; ++y) {
      float* L = lum.ptr<float>(y);
      float* T = tint.ptr<float>(y);
      const double wy = y * t;
      const int row = static_cast<int>(wy / bh);
      const double fy = wy - row * bh;
      const double shift = (row % 2) * bw / 2;
      for (int x = 0; x < W; ++x) {
        const double wx = x * t + shift;
        const int col = static_cast<int>(wx / bw);
        const double fx = wx - col * bw;
        const bool j = fx < joint || fy < joint;
        const int idx = std::min(ny - 1, row) * nx + std::min(nx - 1, col);
        L[x] *= j ? 0.55f : tone.at<float>(idx);
        T[x] = j ? 0.0f : warm.at<float>(idx);
      }
    }
  }
  const double area_scale = scale * scale;
  const double area = W * t * H * t;
  // Repair patches: rectangles of fresher or older material with a dark seam.
  std::mt19937 r(static_cast<uint32_t>(s.seed) * 31u + 5);
  std::uniform_real_distribution<double> U(0, 1);
  const int npatch = static_cast<int>(f.patches * area / (25.0 * area_scale));
  for (int i = 0; i < npatch; ++i) {
    const double cx = s.extent[0] + U(r) * (s.extent[2] - s.extent[0]);
    const double cy = s.extent[1] + U(r) * (s.extent[3] - s.extent[1]);
    const double hw = (0.3 + U(r) * 1.4) * scale, hh = (0.3 + U(r) * 1.0) * scale;
    const double a = (U(r) - 0.5) * 0.2;
    cv::RotatedRect rr(cv::Point2f(float((cx - x0_) / t), float((cy - y0_) / t)),
                       cv::Size2f(float(2 * hw / t), float(2 * hh / t)), float(a * 57.3));
    cv::Point2f p4[4];
    rr.points(p4);
    std::vector<cv::Point> poly(p4, p4 + 4);
    const cv::Rect roi = cv::boundingRect(poly) & cv::Rect(0, 0, W, H);
    if (roi.empty()) continue;
    for (auto& p : poly) p -= roi.tl();
    cv::Mat mask = cv::Mat::zeros(roi.size(), CV_8U);
    cv::fillConvexPoly(mask, poly, 255, cv::LINE_AA);  // soft edges: no stair steps up close
    const double factor = U(r) < 0.6 ? 0.78 + 0.1 * U(r) : 1.1 + 0.1 * U(r);
    cv::Mat area_lum = lum(roi), weight;
    mask.convertTo(weight, CV_32F, (factor - 1.0) / 255.0);
    area_lum = area_lum.mul(1.0f + weight);
    cv::polylines(area_lum, poly, true, cv::Scalar(0.6 * factor), std::max(1, int(0.01 / t)),
                  cv::LINE_AA);
  }
  // Oil stains and tyre scuffs: soft dark blobs and streaks.
  cv::Mat stain = cv::Mat::zeros(H, W, CV_32F);
  const int nstain = static_cast<int>(f.stains * area / (3.0 * area_scale));
  for (int i = 0; i < nstain; ++i) {
    const cv::Point c(int((s.extent[0] - x0_ + U(r) * (s.extent[2] - s.extent[0])) / t),
                      int((s.extent[1] - y0_ + U(r) * (s.extent[3] - s.extent[1])) / t));
    const double rad = (0.08 + 0.4 * U(r) * U(r)) * scale / t;
    if (U(r) < 0.9) {
      cv::ellipse(stain, c, cv::Size(int(rad), int(rad * (0.4 + 0.6 * U(r)))), U(r) * 180, 0, 360,
                  cv::Scalar(0.25 + 0.35 * U(r)), -1);
    } else {
      const double ang = U(r) * M_PI;
      const cv::Point d(int(std::cos(ang) * rad * 6), int(std::sin(ang) * rad * 6));
      cv::line(stain, c - d, c + d, cv::Scalar(0.06 + 0.08 * U(r)),
               std::max(1, int(0.18 * scale / t)));
    }
  }
  cv::GaussianBlur(stain, stain, cv::Size(), std::max(1.0, 0.04 * scale / t));
  cv::Mat breakup = smooth_noise(W, H, 0.15 * scale / t, rng);
  stain = stain.mul(0.7f + 0.3f * breakup);
  stain = cv::max(stain, 0.0f);
  lum = lum.mul(1.0f - cv::min(stain, 0.85f));

  // Surroundings outside the lot: grass and earth outdoors behind a kerb; indoors the floor.
  const bool outdoor = s.lighting.kind != "indoor";
  cv::Mat grass = outdoor ? fbm(W, H, 1.5 / t, std::max(1.0, 0.03 / t), rng) : cv::Mat();
  const int e0 = int((s.extent[0] - x0_) / t), e1 = int((s.extent[1] - y0_) / t);
  const int e2 = int((s.extent[2] - x0_) / t), e3 = int((s.extent[3] - y0_) / t);
  const int kerb = std::max(1, int(0.15 * scale / t));
  for (int y = 0; y < H; ++y) {
    const float* L = lum.ptr<float>(y);
    const float* T = tint.ptr<float>(y);
    const float* G = outdoor ? grass.ptr<float>(y) : nullptr;
    cv::Vec3b* out = albedo_.ptr<cv::Vec3b>(y);
    for (int x = 0; x < W; ++x) {
      cv::Vec3f c = base * L[x];
      c[0] *= 1.0f + 0.06f * T[x];
      c[2] *= 1.0f - 0.06f * T[x];
      if (outdoor) {
        const int dx = std::max(e0 - x, x - e2), dy = std::max(e1 - y, y - e3);
        const int d = std::max(dx, dy);
        if (d > 0 && d <= kerb) {
          c = cv::Vec3f(0.62f, 0.61f, 0.58f) * (0.95f + 0.05f * L[x]);
        } else if (d > kerb) {
          const float gg = G[x];
          c = cv::Vec3f(0.28f + 0.06f * gg, 0.33f + 0.08f * gg, 0.17f + 0.03f * gg) *
              (0.9f + 0.2f * L[x]);
        }
      }
      // OpenCV order: B, G, R.
      out[x] = cv::Vec3b(cv::saturate_cast<uchar>(c[2] * 255), cv::saturate_cast<uchar>(c[1] * 255),
                         cv::saturate_cast<uchar>(c[0] * 255));
    }
  }
  outside_albedo_ =
      outdoor ? Eigen::Vector3f(0.06f, 0.09f, 0.03f) : to_linear(Color(base[0], base[1], base[2]));
}

void FloorTexture::bake_light(const World& world) {
  const Scenario& s = world.scenario;
  const LightingSpec& L = s.lighting;
  const int W = irr_.cols, H = irr_.rows;
  const double t = texel_;
  const double scale = std::clamp(s.car_size.y() / 1.8, 0.3, 2.0);
  auto to_px = [&](const Eigen::Vector2d& p) {
    return cv::Point2f(float((p.x() - x0_) / t), float((p.y() - y0_) / t));
  };
  // Footprints of everything standing on the ground, for ambient occlusion (at 1/4 resolution).
  const int q = 4;
  cv::Mat foot = cv::Mat::zeros(H / q + 1, W / q + 1, CV_32F);
  for (const Box& b : world.boxes) {
    if (b.z0 > 0.05 && b.kind != BoxKind::kCarBody) continue;
    const Eigen::Vector2d u(b.c, b.s), n(-b.s, b.c);
    std::vector<cv::Point> poly;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector2d p = b.center + u * b.half.x() * ((i == 0 || i == 3) ? 1 : -1) +
                                n * b.half.y() * (i < 2 ? 1 : -1);
      const cv::Point2f px = to_px(p);
      poly.emplace_back(int(px.x / q), int(px.y / q));
    }
    const double strength = b.kind == BoxKind::kCarBody ? 0.9 : 1.0;
    cv::fillConvexPoly(foot, poly, cv::Scalar(strength));
  }
  cv::Mat ao;
  cv::GaussianBlur(foot, ao, cv::Size(), std::max(1.0, 0.35 * scale / (t * q)));
  cv::resize(ao, ao, irr_.size(), 0, 0, cv::INTER_LINEAR);
  const double ao_k = L.kind == "sun" ? 0.35 : 0.6;
  ao = 1.0 - ao * ao_k;

  irr_ = ao * L.ambient;
  if (L.sun > 0 && L.kind != "indoor") {
    // Shadow of each box: hull of its base and its top pushed away from the sun.
    cv::Mat shadow = cv::Mat::zeros(H, W, CV_8U);
    const Eigen::Vector2d away = -Eigen::Vector2d(std::cos(L.sun_azimuth), std::sin(L.sun_azimuth));
    const double cot = 1.0 / std::tan(L.sun_elevation);
    for (const Box& b : world.boxes) {
      const Eigen::Vector2d u(b.c, b.s), n(-b.s, b.c);
      std::vector<cv::Point2f> pts;
      for (int i = 0; i < 4; ++i) {
        const Eigen::Vector2d p = b.center + u * b.half.x() * ((i == 0 || i == 3) ? 1 : -1) +
                                  n * b.half.y() * (i < 2 ? 1 : -1);
        pts.push_back(to_px(p + away * (b.z0 * cot)));
        pts.push_back(to_px(p + away * (b.z1 * cot)));
      }
      std::vector<cv::Point2f> hull;
      cv::convexHull(pts, hull);
      std::vector<cv::Point> ip;
      for (const auto& p : hull)
        ip.emplace_back(int(std::lround(p.x * 4)), int(std::lround(p.y * 4)));
      cv::fillConvexPoly(shadow, ip, 255, cv::LINE_AA, 2);
    }
    cv::Mat sh;
    shadow.convertTo(sh, CV_32F, 1.0 / 255);
    cv::GaussianBlur(sh, sh, cv::Size(), std::max(0.7, 0.015 * scale / t));
    irr_ += (1.0 - sh) * (L.sun * std::sin(L.sun_elevation));
  }
  if (L.kind == "indoor" && !world.lamps.empty()) {
    // Pools of light: each lamp as a point source, E = I h / r^3, at 1/8 resolution.
    const int r8 = 8;
    cv::Mat pool = cv::Mat::zeros(H / r8 + 1, W / r8 + 1, CV_32F);
    for (int y = 0; y < pool.rows; ++y) {
      float* P = pool.ptr<float>(y);
      for (int x = 0; x < pool.cols; ++x) {
        const double wx = x0_ + (x + 0.5) * r8 * t, wy = y0_ + (y + 0.5) * r8 * t;
        double e = 0;
        for (const Lamp& l : world.lamps) {
          const double dx = wx - l.position.x(), dy = wy - l.position.y(), h = l.position.z();
          const double r2 = dx * dx + dy * dy + h * h;
          e += h * h * h / (r2 * std::sqrt(r2));
        }
        P[x] = static_cast<float>(e * L.light * 0.7);
      }
    }
    // Normalised so the lot's mean lamp light is `light` whatever the lamp density.
    const double mean = cv::mean(pool)[0];
    if (mean > 0) pool *= 0.55 * L.light / (mean / 0.7);
    cv::resize(pool, pool, irr_.size(), 0, 0, cv::INTER_LINEAR);
    irr_ += pool.mul(0.6 + 0.4 * ao);
  }
  irr_ = cv::min(irr_, 1.99f);
  outside_irr_ = static_cast<float>(
      L.ambient + (L.kind == "indoor" ? 0.3 * L.light : L.sun * std::sin(L.sun_elevation)));
}

void FloorTexture::sample(float x, float y, float footprint, Eigen::Vector3f* albedo,
                          float* irradiance) const {
  float lod = std::log2(std::max(1.0f, footprint * inv_texel_));
  int li = std::min(levels() - 1, static_cast<int>(lod + 0.5f));
  const cv::Mat& m = levels_[li];
  const float s = inv_texel_ / static_cast<float>(1 << li);
  const float fx = (x - static_cast<float>(x0_)) * s - 0.5f;
  const float fy = (y - static_cast<float>(y0_)) * s - 0.5f;
  const int ix = static_cast<int>(std::floor(fx)), iy = static_cast<int>(std::floor(fy));
  if (ix < 0 || iy < 0 || ix + 1 >= m.cols || iy + 1 >= m.rows) {
    *albedo = outside_albedo_;
    *irradiance = outside_irr_;
    return;
  }
  const float ax = fx - ix, ay = fy - iy;
  const uchar* r0 = m.ptr<uchar>(iy) + 4 * ix;
  const uchar* r1 = m.ptr<uchar>(iy + 1) + 4 * ix;
  const float w00 = (1 - ax) * (1 - ay), w01 = ax * (1 - ay), w10 = (1 - ax) * ay, w11 = ax * ay;
  float c[4];
  for (int k = 0; k < 3; ++k) {
    c[k] = w00 * lin_[r0[k]] + w01 * lin_[r0[4 + k]] + w10 * lin_[r1[k]] + w11 * lin_[r1[4 + k]];
  }
  c[3] = w00 * r0[3] + w01 * r0[7] + w10 * r1[3] + w11 * r1[7];
  *albedo = Eigen::Vector3f(c[2], c[1], c[0]);
  *irradiance = c[3] * (1.0f / 127.5f);
}

}  // namespace valet::sim
