#include "cli/progress.h"

#include <unistd.h>

#include <cstdio>

#include "cage/kg/timing.h"

namespace cage::cli {

ProgressBar::ProgressBar(std::string label, size_t total)
    : label_(std::move(label)), total_(total == 0 ? 1 : total), tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()) {}

ProgressBar::~ProgressBar() {
  if (!finished_) Finish();
}

void ProgressBar::Update(size_t done, const std::string& note) {
  if (done > total_) done = total_;
  const auto now = std::chrono::steady_clock::now();
  const double frac = static_cast<double>(done) / static_cast<double>(total_);
  const double elapsed = std::chrono::duration<double>(now - start_).count();
  if (tty_) {
    if (done != total_ && now - last_draw_ < std::chrono::milliseconds(50)) return;
    last_draw_ = now;
    constexpr int kWidth = 30;
    const int filled = static_cast<int>(frac * kWidth);
    std::string bar(static_cast<size_t>(filled), '#');
    bar.resize(kWidth, '.');
    std::fprintf(stderr, "\r%s [%s] %zu/%zu %5.1fs %s\033[K", label_.c_str(), bar.c_str(), done,
                 total_, elapsed, note.c_str());
  } else {
    const int decile = static_cast<int>(frac * 10);
    if (decile == last_decile_) return;
    last_decile_ = decile;
    std::fprintf(stderr, "%s %3d%% (%zu/%zu) %.1fs %s\n", label_.c_str(), decile * 10, done, total_,
                 elapsed, note.c_str());
  }
  std::fflush(stderr);
}

void ProgressBar::Finish(const std::string& note) {
  if (finished_) return;
  finished_ = true;
  const double elapsed = SecondsSince(start_);
  if (tty_) std::fprintf(stderr, "\r%s done in %.1fs %s\033[K\n", label_.c_str(), elapsed, note.c_str());
  else std::fprintf(stderr, "%s done in %.1fs %s\n", label_.c_str(), elapsed, note.c_str());
  std::fflush(stderr);
}

}  // namespace cage::cli
