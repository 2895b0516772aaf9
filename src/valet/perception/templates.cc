#include "valet/perception/templates.h"

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "valet/common/error.h"

namespace valet::perception {
std::string TemplateSpec::name() const {
  std::string n = fmt::format("{}_a{:03.0f}_w{:03.0f}_e{}_b{}", family, angle_deg,
                              line_width_m * 100, entrance, base_line ? 1 : 0);
  if (split_m > 0) n += fmt::format("_s{:03.0f}", split_m * 100);
  return n;
}

cv::Mat render_template(const TemplateSpec& s) {
  // Metric geometry: entrance along x, bay along +y; split lines slanted by the angle.
  const double W = s.width_m, D = s.depth_m;
  const double shift = D / std::tan(s.angle_deg * M_PI / 180.0);
  std::vector<std::pair<cv::Point2d, cv::Point2d>> segs;
  const double f = s.split_m > 0 ? std::min(1.0, s.split_m / D) : 1.0;
  segs.push_back({{0, 0}, {f * shift, f * D}});
  segs.push_back({{W, 0}, {W + f * shift, f * D}});
  const double ext = kMargin * W + 1.0;
  if (s.entrance == "T") segs.push_back({{-ext, 0}, {W + ext, 0}});
  if (s.entrance == "L") segs.push_back({{0, 0}, {W, 0}});
  if (s.base_line) segs.push_back({{shift, D}, {W + shift, D}});
  // Drawn on a supersampled canvas and averaged down: anti-aliased line coverage.
  const int ss = 8;
  const double span = 1.0 + 2.0 * kMargin;
  const double sx = kPatch * ss / (span * W), sy = kPatch * ss / (span * D);
  cv::Mat big(kPatch * ss, kPatch * ss, CV_8U, cv::Scalar(0));
  auto to_canvas = [&](const cv::Point2d& p) {
    return cv::Point2d((p.x / W + kMargin) * W * sx, (p.y / D + kMargin) * D * sy);
  };
  for (const auto& [a, b] : segs) {
    const cv::Point2d d = b - a;
    const double len = std::hypot(d.x, d.y);
    const cv::Point2d n = cv::Point2d(-d.y, d.x) * (0.5 * s.line_width_m / len);
    const cv::Point2d e = d * (0.5 * s.line_width_m / len);
    std::vector<cv::Point> quad;
    for (const auto& q : {a - e + n, b + e + n, b + e - n, a - e - n}) {
      const cv::Point2d c = to_canvas(q);
      quad.emplace_back(cvRound(c.x), cvRound(c.y));
    }
    cv::fillConvexPoly(big, quad, cv::Scalar(255));
  }
  cv::Mat img;
  cv::resize(big, img, cv::Size(kPatch, kPatch), 0, 0, cv::INTER_AREA);
  img.convertTo(img, CV_32F, 1.0 / 255.0);
  // The same mild blur is applied to targets: tolerance to a pixel of misalignment.
  cv::GaussianBlur(img, img, cv::Size(3, 3), 0.8);
  return img;
}

double masked_ncc(const cv::Mat& target, const cv::Mat& mask, const cv::Mat& templ) {
  CV_Assert(target.type() == CV_32F && templ.type() == CV_32F && mask.type() == CV_8U);
  double n = 0, st = 0, sm = 0;
  for (int r = 0; r < target.rows; ++r) {
    const float* a = target.ptr<float>(r);
    const float* b = templ.ptr<float>(r);
    const unsigned char* m = mask.ptr<unsigned char>(r);
    for (int c = 0; c < target.cols; ++c) {
      if (!m[c]) continue;
      n += 1;
      st += a[c];
      sm += b[c];
    }
  }
  if (n < 16) return -1;
  const double mt = st / n, mm = sm / n;
  double num = 0, dt = 0, dm = 0;
  for (int r = 0; r < target.rows; ++r) {
    const float* a = target.ptr<float>(r);
    const float* b = templ.ptr<float>(r);
    const unsigned char* m = mask.ptr<unsigned char>(r);
    for (int c = 0; c < target.cols; ++c) {
      if (!m[c]) continue;
      const double x = a[c] - mt, y = b[c] - mm;
      num += x * y;
      dt += x * x;
      dm += y * y;
    }
  }
  if (dt <= 1e-9 || dm <= 1e-9) return -1;
  return num / std::sqrt(dt * dm);
}

TemplateDatabase TemplateDatabase::generate() {
  TemplateDatabase db;
  const std::vector<double> widths = {0.08, 0.15, 0.25};
  const std::vector<std::string> entrances = {"T", "L", "none"};
  auto add_family = [&](const std::string& family, double W, double D,
                        const std::vector<double>& angles) {
    for (double a : angles) {
      for (double lw : widths) {
        for (const auto& e : entrances) {
          for (bool base : {true, false}) {
            TemplateSpec s;
            s.family = family;
            s.width_m = W;
            s.depth_m = D;
            s.angle_deg = a;
            s.line_width_m = lw;
            s.entrance = e;
            s.base_line = base;
            db.templates_.push_back({s, render_template(s)});
          }
        }
      }
    }
  };
  add_family("perpendicular", 2.5, 5.0, {90});
  add_family("parallel", 6.0, 2.4, {90});
  add_family("angled", 2.8, 5.0, {40, 50, 60, 70, 80, 100, 110, 120, 130, 140});
  // Separating lines painted as short marks off the entrance line (T or L marks), or hidden
  // past their first metre by the cars parked beside: no base line to see.
  const size_t full = db.templates_.size();
  for (size_t i = 0; i < full; ++i) {
    TemplateSpec s = db.templates_[i].spec;
    if (s.base_line || s.entrance == "none") continue;
    s.split_m = kStubM;
    db.templates_.push_back({s, render_template(s)});
  }
  return db;
}

void TemplateDatabase::save(const std::filesystem::path& dir) const {
  std::filesystem::create_directories(dir);
  nlohmann::json index = nlohmann::json::array();
  for (const auto& t : templates_) {
    const std::string file = t.spec.name() + ".png";
    cv::Mat u8;
    t.image.convertTo(u8, CV_8U, 255.0);
    if (!cv::imwrite((dir / file).string(), u8)) {
      throw InputError((dir / file).string() + ": cannot write template image");
    }
    index.push_back({{"file", file},
                     {"family", t.spec.family},
                     {"width_m", t.spec.width_m},
                     {"depth_m", t.spec.depth_m},
                     {"angle_deg", t.spec.angle_deg},
                     {"line_width_m", t.spec.line_width_m},
                     {"entrance", t.spec.entrance},
                     {"base_line", t.spec.base_line},
                     {"split_m", t.spec.split_m}});
  }
  nlohmann::json doc = {{"patch", kPatch}, {"margin", kMargin}, {"templates", index}};
  std::ofstream out(dir / "index.json");
  if (!out) throw InputError((dir / "index.json").string() + ": cannot write");
  out << doc.dump(1) << "\n";
}

TemplateDatabase TemplateDatabase::load(const std::filesystem::path& dir) {
  const auto index_path = dir / "index.json";
  std::ifstream in(index_path);
  if (!in) throw InputError(index_path.string() + ": cannot read the template index");
  TemplateDatabase db;
  try {
    const auto doc = nlohmann::json::parse(in);
    if (doc.at("patch").get<int>() != kPatch) {
      throw InputError(index_path.string() + ": patch size differs from this build's " +
                       std::to_string(kPatch));
    }
    for (const auto& e : doc.at("templates")) {
      SlotTemplate t;
      t.spec.family = e.at("family").get<std::string>();
      t.spec.width_m = e.at("width_m").get<double>();
      t.spec.depth_m = e.at("depth_m").get<double>();
      t.spec.angle_deg = e.at("angle_deg").get<double>();
      t.spec.line_width_m = e.at("line_width_m").get<double>();
      t.spec.entrance = e.at("entrance").get<std::string>();
      t.spec.base_line = e.at("base_line").get<bool>();
      t.spec.split_m = e.value("split_m", 0.0);
      if (!(t.spec.split_m >= 0)) {
        throw InputError(index_path.string() + ": split_m must be 0 (full depth) or positive");
      }
      const auto file = dir / e.at("file").get<std::string>();
      const cv::Mat u8 = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
      if (u8.empty() || u8.rows != kPatch || u8.cols != kPatch) {
        throw InputError(file.string() + ": missing or not a " + std::to_string(kPatch) + "x" +
                         std::to_string(kPatch) + " template image");
      }
      u8.convertTo(t.image, CV_32F, 1.0 / 255.0);
      db.templates_.push_back(std::move(t));
    }
  } catch (const nlohmann::json::exception& e) {
    throw InputError(index_path.string() + ": " + e.what());
  }
  return db;
}

TemplateDatabase::Match TemplateDatabase::best_match(const cv::Mat& target, const cv::Mat& mask,
                                                     const std::vector<std::string>& families,
                                                     double angle_deg, double angle_tol_deg,
                                                     bool stubs) const {
  Match best;
  // The target's masked statistics do not depend on the template: computed once, so each
  // template costs one pass (the same value as masked_ncc).
  CV_Assert(target.type() == CV_32F && mask.type() == CV_8U && target.isContinuous() &&
            mask.isContinuous());
  const int np = target.rows * target.cols;
  const float* a = target.ptr<float>();
  const unsigned char* m = mask.ptr<unsigned char>();
  thread_local std::vector<float> ac;  // target minus its mean where masked, else 0
  ac.assign(np, 0.f);
  double n = 0, st = 0;
  for (int k = 0; k < np; ++k) {
    if (!m[k]) continue;
    n += 1;
    st += a[k];
  }
  if (n < 16) return best;
  const double mt = st / n;
  double dt = 0;
  for (int k = 0; k < np; ++k) {
    if (!m[k]) continue;
    ac[k] = static_cast<float>(a[k] - mt);
    dt += static_cast<double>(ac[k]) * ac[k];
  }
  if (dt <= 1e-9) return best;
  for (size_t i = 0; i < templates_.size(); ++i) {
    const auto& s = templates_[i].spec;
    if (std::find(families.begin(), families.end(), s.family) == families.end()) continue;
    if (std::abs(s.angle_deg - angle_deg) > angle_tol_deg) continue;
    if (!stubs && s.split_m > 0) continue;
    CV_Assert(templates_[i].image.isContinuous() && templates_[i].image.total() == size_t(np));
    const float* b = templates_[i].image.ptr<float>();
    // sum(ac * (b - mb)) = sum(ac * b) since ac sums to zero; var(b) over the mask.
    double sab = 0, sb = 0, sbb = 0;
    for (int k = 0; k < np; ++k) {
      if (!m[k]) continue;
      sab += static_cast<double>(ac[k]) * b[k];
      sb += b[k];
      sbb += static_cast<double>(b[k]) * b[k];
    }
    const double dm = sbb - sb * sb / n;
    const double score = dm <= 1e-9 ? -1.0 : sab / std::sqrt(dt * dm);
    if (score > best.score) {
      best.score = score;
      best.index = static_cast<int>(i);
    }
  }
  return best;
}

}  // namespace valet::perception
