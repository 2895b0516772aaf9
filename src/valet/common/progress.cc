#include "valet/common/progress.h"

#include <unistd.h>

#include <atomic>
#include <cstdio>

namespace valet {
namespace {
std::atomic<bool> g_enabled{true};
}

void Progress::set_enabled(bool enabled) { g_enabled = enabled; }

Progress::Progress(std::string label, std::size_t total)
    : label_(std::move(label)),
      total_(total),
      tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {}

Progress::~Progress() { done(); }

void Progress::tick(std::size_t n) {
  count_ += n;
  draw(false);
}

void Progress::done() {
  if (finished_) return;
  finished_ = true;
  draw(true);
}

void Progress::draw(bool final) {
  if (!g_enabled || total_ == 0) return;
  const auto now = std::chrono::steady_clock::now();
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  const double frac = std::min(1.0, static_cast<double>(count_) / static_cast<double>(total_));
  if (tty_) {
    // Redraw at most ~20 times a second so a fast loop is not slowed by the terminal.
    if (!final && now - last_draw_ < std::chrono::milliseconds(50)) return;
    last_draw_ = now;
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(frac * kWidth);
    std::string bar(static_cast<std::size_t>(filled), '#');
    bar.append(static_cast<std::size_t>(kWidth - filled), '.');
    const double eta = frac > 0 ? elapsed * (1.0 - frac) / frac : 0.0;
    std::fprintf(stderr, "\r%s [%s] %zu/%zu %3.0f%% %.1fs eta %.1fs%s", label_.c_str(), bar.c_str(),
                 count_, total_, frac * 100.0, elapsed, eta, final ? "\n" : "");
    std::fflush(stderr);
  } else {
    // A line about every 10 %, and a last one unless that count was already printed.
    const int decile = static_cast<int>(frac * 10.0);
    if (final ? count_ == last_printed_ : decile == last_decile_) return;
    last_decile_ = decile;
    last_printed_ = count_;
    std::fprintf(stderr, "%s: %zu/%zu (%.0f%%) %.1fs\n", label_.c_str(), count_, total_,
                 frac * 100.0, elapsed);
  }
}

}  // namespace valet
