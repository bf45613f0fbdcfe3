// A one-line progress bar on stderr for long commands (train, eval, import, bench).
// Redraws in place on a terminal; on a pipe or file prints a line at most every 10%.
#pragma once

#include <chrono>
#include <cstddef>
#include <string>

namespace cage::cli {

class ProgressBar {
 public:
  ProgressBar(std::string label, size_t total);
  ~ProgressBar();  // finishes the line

  // Sets progress to `done` (of total) with an optional note ("loss 0.412").
  void Update(size_t done, const std::string& note = "");
  void Finish(const std::string& note = "");

 private:
  std::string label_;
  size_t total_;
  bool tty_;
  bool finished_ = false;
  int last_decile_ = -1;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace cage::cli
