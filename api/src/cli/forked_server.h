// A CAGE server in a child process of its own, for the commands that need a server and a client
// in one command (`cage bench rank`, `cage demo --security`): requests then really cross the
// loopback interface, and the two ends may hold different DDS Security credentials (Cyclone
// 0.10.2 holds one set of permissions per process and domain).
//
//   auto server = ForkedServer::Start(*backend, {.dds = dds, .name = "bench server"});
//   if (!server.ok()) ...;             // the child's own error (e.g. refused credentials)
//   ... clients in this process ...
//   std::string summary = server->Stop();  // the server's ServerStats::ToString()
//
// Start must be called before this process creates any DDS entity (fork copies only the
// calling thread; the child must not inherit Cyclone's state).
#pragma once

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "cage/api/service.h"
#include "cage/kg/status.h"

namespace cage::cli {

class ForkedServer {
 public:
  // Forks; the child starts the server and reports whether it did. Returns once it is serving
  // (or with the child's error status, code and message).
  static StatusOr<std::unique_ptr<ForkedServer>> Start(const api::ServiceBackend& backend,
                                                       const api::ServerOptions& options);
  ~ForkedServer();  // Stop()
  ForkedServer(const ForkedServer&) = delete;
  ForkedServer& operator=(const ForkedServer&) = delete;

  // Stops the child's server (it deletes its DDS entities, clients see it leave) and waits for
  // the child; returns its stats line ("" if it died). Idempotent.
  std::string Stop();
  pid_t pid() const { return pid_; }

 private:
  ForkedServer(pid_t pid, int stop_fd, int report_fd) : pid_(pid), stop_fd_(stop_fd), report_fd_(report_fd) {}
  pid_t pid_;
  int stop_fd_, report_fd_;  // parent's ends: closing stop_fd stops the child; it reports on report_fd
};

// This binary (`cage`) with `args` (e.g. {"serve", "--domain", "7"}) in a child process, its
// stdout and stderr appended to `log`; the child's pid, or -1 if it could not be started. Safe
// in a process with DDS threads (posix_spawn: nothing of this process runs in the child).
pid_t SpawnSelf(const std::vector<std::string>& args, const std::string& log);

}  // namespace cage::cli
