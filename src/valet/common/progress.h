#pragma once
// Progress for long work: a bar redrawn in place on a terminal, plain lines (about every 10 %)
// when standard error is not a terminal, nothing when quiet.
#include <chrono>
#include <cstddef>
#include <string>

namespace valet {

class Progress {
 public:
  Progress(std::string label, std::size_t total);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void tick(std::size_t n = 1);
  void done();

  // Global switch set by the CLI (--quiet); default on.
  static void set_enabled(bool enabled);

 private:
  void draw(bool final);
  std::string label_;
  std::size_t total_;
  std::size_t count_ = 0;
  int last_decile_ = -1;
  std::size_t last_printed_ = static_cast<std::size_t>(-1);
  bool tty_;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace valet
