#pragma once
// Training-free place recognition (after Basalt's hash bag of words): a word is a fixed,
// seeded selection of bits of a 256-bit ORB descriptor, a keyframe is the L1-normalized
// histogram of its words weighted by inverse document frequency, and an inverted index scores
// candidates with the L1 similarity 1 - |a - b|/2. No vocabulary to train or download.
#include <cstdint>
#include <functional>
#include <unordered_map>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

namespace valet::slam {

struct PlaceOptions {
  int bits_per_word = 16;
  uint32_t seed = 7;
};

// Sorted by word; weights sum to 1.
using BowVector = std::vector<std::pair<uint32_t, float>>;

class PlaceRecognizer {
 public:
  explicit PlaceRecognizer(const PlaceOptions& opt = {});

  uint32_t word(const uint8_t* descriptor) const;
  // Term frequencies of the descriptors' words (no idf: it changes as the database grows).
  BowVector bow(const cv::Mat& descriptors) const;

  void add(int64_t id, const BowVector& v);
  void remove(int64_t id);
  std::size_t size() const { return docs_.size(); }

  // Similarity in [0, 1] with idf weights of the current database.
  double score(const BowVector& a, const BowVector& b) const;
  // Best entries sharing words with `v`, best first, skipping those `skip` rejects.
  std::vector<std::pair<int64_t, double>> query(
      const BowVector& v, int max_results,
      const std::function<bool(int64_t)>& skip = nullptr) const;

 private:
  float idf(uint32_t word) const;
  std::vector<std::pair<uint32_t, float>> weighted(const BowVector& v) const;

  PlaceOptions opt_;
  std::vector<int> bit_index_;  // which descriptor bits make a word
  std::unordered_map<uint32_t, std::vector<int64_t>> index_;  // word → documents
  std::unordered_map<int64_t, BowVector> docs_;
};

}  // namespace valet::slam
