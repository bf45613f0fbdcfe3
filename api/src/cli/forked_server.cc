#include "cli/forked_server.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <vector>

extern char** environ;  // posix_spawn passes it on

namespace cage::cli {

namespace {

// The child's report is text: "ready\n", or "error <code>\n<message>", then the stats line.
void WriteAll(int fd, const std::string& s) {
  size_t off = 0;
  while (off < s.size()) {
    const ssize_t n = write(fd, s.data() + off, s.size() - off);
    if (n <= 0 && errno != EINTR) return;
    if (n > 0) off += static_cast<size_t>(n);
  }
}

// Reads until `delim` (or the end); the text before it.
std::string ReadUntil(int fd, char delim) {
  std::string s;
  char c;
  while (true) {
    const ssize_t n = read(fd, &c, 1);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0 || c == delim) return s;
    s.push_back(c);
  }
}

// The parent's ends of every live ForkedServer's pipes: a later child must not hold them (a
// stop pipe held open by a sibling would never reach its end of file).
std::vector<int>& ParentEnds() {
  static std::vector<int> fds;
  return fds;
}

void Forget(int fd) {
  auto& fds = ParentEnds();
  fds.erase(std::remove(fds.begin(), fds.end(), fd), fds.end());
}

}  // namespace

StatusOr<std::unique_ptr<ForkedServer>> ForkedServer::Start(const api::ServiceBackend& backend,
                                                             const api::ServerOptions& options) {
  int stop[2], report[2];
  if (pipe2(stop, O_CLOEXEC) != 0) return IoError(std::string("pipe: ") + std::strerror(errno));
  if (pipe2(report, O_CLOEXEC) != 0) {
    close(stop[0]);
    close(stop[1]);
    return IoError(std::string("pipe: ") + std::strerror(errno));
  }
  const pid_t child = fork();
  if (child < 0) return IoError(std::string("fork: ") + std::strerror(errno));
  if (child == 0) {
    close(stop[1]);
    close(report[0]);
    for (int fd : ParentEnds()) close(fd);
    auto server = api::Server::Start(backend, options);
    if (!server.ok()) {
      WriteAll(report[1], "error " + std::to_string(static_cast<int>(server.status().code())) + "\n" +
                              server.status().message());
      _exit(2);
    }
    WriteAll(report[1], "ready\n");
    char byte;
    ssize_t n;
    while ((n = read(stop[0], &byte, 1)) > 0 || (n < 0 && errno == EINTR)) {
    }
    const std::string summary = (*server)->stats().ToString();
    (*server)->Stop();
    WriteAll(report[1], summary + "\n");
    _exit(0);
  }
  close(stop[0]);
  close(report[1]);
  ParentEnds().push_back(stop[1]);
  ParentEnds().push_back(report[0]);
  std::unique_ptr<ForkedServer> server(new ForkedServer(child, stop[1], report[0]));
  const std::string first = ReadUntil(report[0], '\n');
  if (first == "ready") return server;
  if (first.rfind("error ", 0) == 0) {
    const int code = std::atoi(first.c_str() + 6);
    std::string message = ReadUntil(report[0], '\0');
    server->Stop();
    return Status(static_cast<StatusCode>(code), std::move(message));
  }
  server->Stop();
  return UnavailableError("the server process " + std::to_string(child) + " ended before it was serving");
}

std::string ForkedServer::Stop() {
  if (pid_ <= 0) return "";
  Forget(stop_fd_);
  Forget(report_fd_);
  close(stop_fd_);
  std::string summary = ReadUntil(report_fd_, '\n');
  close(report_fd_);
  int status = 0;
  while (waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
  }
  pid_ = -1;
  return summary;
}

ForkedServer::~ForkedServer() { Stop(); }

pid_t SpawnSelf(const std::vector<std::string>& args, const std::string& log) {
  std::vector<std::string> all = {"cage"};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, STDOUT_FILENO, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&fa, STDOUT_FILENO, STDERR_FILENO);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, "/proc/self/exe", &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

}  // namespace cage::cli
