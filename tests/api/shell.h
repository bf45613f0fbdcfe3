// Runs a shell command for the tests that drive the `cage` binary (cli_test, robot_loop_test)
// and the service tests (test_util.h): its exit code and what it printed.
#pragma once

#include <sys/wait.h>

#include <cstdio>
#include <string>

namespace cage::api::testing {

// A shell command's exit code (-1 if it did not exit) and its stdout (and stderr, if asked).
struct ShellRun {
  int code = -1;
  std::string out;
};
inline ShellRun RunShell(const std::string& cmd, bool with_stderr = true) {
  ShellRun r;
  FILE* p = popen((cmd + (with_stderr ? " 2>&1" : " 2>/dev/null")).c_str(), "r");
  if (!p) return r;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.out.append(buf, n);
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

}  // namespace cage::api::testing
