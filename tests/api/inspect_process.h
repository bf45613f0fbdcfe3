// `cage inspect` in a child process for the inspector's tests: started on a free loopback port
// (--http 127.0.0.1:0), its URL read from the first line it prints, stopped with SIGTERM.
#pragma once

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

namespace cage::api::testing {

class InspectProcess {
 public:
  // `args`: what follows `cage inspect` (at least --store). url() is empty when it did not start.
  InspectProcess(const std::string& cage, std::vector<std::string> args) {
    int out[2];
    if (pipe(out) != 0) return;
    pid_ = fork();
    if (pid_ == 0) {
      dup2(out[1], 1);
      dup2(out[1], 2);
      close(out[0]);
      std::vector<char*> argv{const_cast<char*>(cage.c_str()), const_cast<char*>("inspect")};
      args.push_back("--http");
      args.push_back("127.0.0.1:0");
      for (std::string& a : args) argv.push_back(a.data());
      argv.push_back(nullptr);
      execv(cage.c_str(), argv.data());
      _exit(127);
    }
    close(out[1]);
    FILE* f = fdopen(out[0], "r");
    char line[4096];
    if (f && std::fgets(line, sizeof line, f)) {
      first_line_ = line;
      const size_t at = first_line_.find("http://");
      if (at != std::string::npos) url_ = first_line_.substr(at, first_line_.find(' ', at) - at);
    }
    out_ = f;
  }
  ~InspectProcess() { Stop(); }
  // SIGTERM, then the exit status (-1 if it did not exit normally).
  int Stop() {
    if (pid_ <= 0) return -1;
    kill(pid_, SIGTERM);
    int status = 0;
    waitpid(pid_, &status, 0);
    pid_ = -1;
    if (out_) std::fclose(out_);
    out_ = nullptr;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }
  const std::string& url() const { return url_; }  // "http://127.0.0.1:PORT/"
  const std::string& first_line() const { return first_line_; }
  // "127.0.0.1", the port: for httplib::Client.
  int port() const { return url_.empty() ? 0 : std::stoi(url_.substr(url_.rfind(':') + 1)); }

 private:
  pid_t pid_ = -1;
  FILE* out_ = nullptr;
  std::string url_, first_line_;
};

}  // namespace cage::api::testing
