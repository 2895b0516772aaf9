#include "valet/slam/place_recognition.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

namespace valet::slam {

PlaceRecognizer::PlaceRecognizer(const PlaceOptions& opt) : opt_(opt) {
  std::vector<int> all(256);
  std::iota(all.begin(), all.end(), 0);
  std::mt19937 rng(opt_.seed);
  std::shuffle(all.begin(), all.end(), rng);
  bit_index_.assign(all.begin(), all.begin() + std::clamp(opt_.bits_per_word, 1, 32));
}

uint32_t PlaceRecognizer::word(const uint8_t* d) const {
  uint32_t w = 0;
  for (std::size_t i = 0; i < bit_index_.size(); ++i) {
    const int b = bit_index_[i];
    w |= static_cast<uint32_t>((d[b >> 3] >> (b & 7)) & 1u) << i;
  }
  return w;
}

BowVector PlaceRecognizer::bow(const cv::Mat& descriptors) const {
  std::vector<uint32_t> words(descriptors.rows);
  for (int i = 0; i < descriptors.rows; ++i) words[i] = word(descriptors.ptr<uint8_t>(i));
  std::sort(words.begin(), words.end());
  BowVector v;
  for (std::size_t i = 0; i < words.size();) {
    std::size_t j = i;
    while (j < words.size() && words[j] == words[i]) ++j;
    v.emplace_back(words[i], static_cast<float>(j - i) / static_cast<float>(words.size()));
    i = j;
  }
  return v;
}

void PlaceRecognizer::add(int64_t id, const BowVector& v) {
  remove(id);
  docs_[id] = v;
  for (const auto& [w, tf] : v) index_[w].push_back(id);
}

void PlaceRecognizer::remove(int64_t id) {
  auto it = docs_.find(id);
  if (it == docs_.end()) return;
  for (const auto& [w, tf] : it->second) {
    auto& list = index_[w];
    list.erase(std::remove(list.begin(), list.end(), id), list.end());
    if (list.empty()) index_.erase(w);
  }
  docs_.erase(it);
}

float PlaceRecognizer::idf(uint32_t word) const {
  const auto it = index_.find(word);
  const double n = it == index_.end() ? 0.0 : double(it->second.size());
  return static_cast<float>(std::log((double(docs_.size()) + 1.0) / (n + 1.0)) + 1e-3);
}

std::vector<std::pair<uint32_t, float>> PlaceRecognizer::weighted(const BowVector& v) const {
  std::vector<std::pair<uint32_t, float>> out;
  out.reserve(v.size());
  float sum = 0;
  for (const auto& [w, tf] : v) {
    out.emplace_back(w, tf * idf(w));
    sum += out.back().second;
  }
  if (sum > 0) {
    for (auto& e : out) e.second /= sum;
  }
  return out;
}

double PlaceRecognizer::score(const BowVector& a, const BowVector& b) const {
  const auto wa = weighted(a), wb = weighted(b);
  // For L1-normalized vectors: 1 - |a-b|/2 = sum over shared words of min(a_i, b_i).
  double s = 0;
  std::size_t i = 0, j = 0;
  while (i < wa.size() && j < wb.size()) {
    if (wa[i].first < wb[j].first) {
      ++i;
    } else if (wb[j].first < wa[i].first) {
      ++j;
    } else {
      s += std::min(wa[i].second, wb[j].second);
      ++i;
      ++j;
    }
  }
  return s;
}

std::vector<std::pair<int64_t, double>> PlaceRecognizer::query(
    const BowVector& v, int max_results, const std::function<bool(int64_t)>& skip) const {
  const auto wq = weighted(v);
  // Each document's weights are normalized with the same idf as the query; accumulate the
  // shared-word minima through the inverted index.
  std::unordered_map<int64_t, double> acc;
  for (const auto& [w, q] : wq) {
    const auto it = index_.find(w);
    if (it == index_.end()) continue;
    for (int64_t id : it->second) acc.emplace(id, 0.0);
  }
  std::vector<std::pair<int64_t, double>> out;
  for (const auto& entry : acc) {
    const int64_t id = entry.first;
    if (skip && skip(id)) continue;
    out.emplace_back(id, score(v, docs_.at(id)));
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return a.second != b.second ? a.second > b.second : a.first < b.first;
  });
  if (static_cast<int>(out.size()) > max_results) out.resize(max_results);
  return out;
}

}  // namespace valet::slam
