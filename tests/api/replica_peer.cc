// One CAGE replica in a process of its own for replica_test (a test kills it with SIGKILL or
// stops it with SIGSTOP, and starts replicas after its client exists, which fork alone cannot).
//
//   replica_peer DOMAIN NAME MODEL_VERSION [DELAY_MS [GRAPH [STORE_ERROR]]]
//
// Serves the fake backend of test_util.h (each rank reply naming MODEL_VERSION, each rank
// request taking DELAY_MS; its status naming GRAPH and STORE_ERROR) as replica NAME on loopback DOMAIN; prints "ready NAME" once
// serving, and stops when its standard input closes.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "cage/api/service.h"
#include "test_util.h"

namespace {

class VersionedBackend : public cage::api::testing::FakeBackend {
 public:
  explicit VersionedBackend(std::string version) : version_(std::move(version)) {}
  cage::StatusOr<cage::embeddings::RankReply> Rank(const cage::embeddings::ValidRankRequest& r) const override {
    auto reply = FakeBackend::Rank(r);
    if (reply.ok()) reply->model_version = version_;
    return reply;
  }

 private:
  std::string version_;
};

}  // namespace

int main(int argc, char** argv) {
  if (argc < 4) {
    std::fprintf(stderr, "usage: replica_peer DOMAIN NAME MODEL_VERSION [DELAY_MS]\n");
    return 2;
  }
  const int domain = std::atoi(argv[1]);
  const std::string name = argv[2], version = argv[3];
  VersionedBackend backend(version);
  if (argc > 4) backend.delay = std::chrono::milliseconds(std::atoi(argv[4]));
  const std::string graph = argc > 5 ? argv[5] : "", store_error = argc > 6 ? argv[6] : "";
  auto server = cage::api::Server::Start(backend, {.dds = cage::api::testing::Loopback(domain),
                                                   .name = "replica_peer",
                                                   .replica_name = name,
                                                   .store = "fake-store",
                                                   .model_version = [version] { return version; },
                                                   .graph = [graph] { return graph; },
                                                   .store_error = [store_error] { return store_error; }});
  if (!server.ok()) {
    std::printf("error %s\n", server.status().ToString().c_str());
    return 1;
  }
  std::printf("ready %s\n", name.c_str());
  std::fflush(stdout);
  char byte;
  while (read(STDIN_FILENO, &byte, 1) > 0) {
  }
  (*server)->Stop();
  return 0;
}
