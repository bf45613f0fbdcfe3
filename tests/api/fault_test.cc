// Fault tests in their own binary: the server runs in a forked child (forked before this
// process touches DDS) and is killed with SIGKILL in the middle of a request.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <thread>

#include "cage/api/client.h"
#include "cage/api/service.h"
#include "test_util.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;

// Tells the parent (through a pipe) that a request arrived, then takes forever.
class StuckBackend : public testing::FakeBackend {
 public:
  explicit StuckBackend(int fd) : fd_(fd) {}
  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& r) const override {
    if (r->task == "handover") {  // the request to die on
      const char byte = 'r';
      (void)!write(fd_, &byte, 1);
      std::this_thread::sleep_for(60s);
    }
    return FakeBackend::Rank(r);
  }

 private:
  int fd_;
};

TEST(ServiceFault, ServerKilledMidRequestIsReportedAsLostNotTimeout) {
  constexpr int kDomain = 110;
  int fds[2];
  ASSERT_EQ(pipe(fds), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    close(fds[0]);
    StuckBackend backend(fds[1]);
    auto server = Server::Start(backend, {.dds = testing::Loopback(kDomain)});
    if (!server.ok()) _exit(2);
    pause();
    _exit(0);
  }
  close(fds[1]);
  auto client = Client::Connect({.dds = testing::Loopback(kDomain)});
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  ASSERT_TRUE((*client)->WaitForServer(10s).ok());
  ASSERT_TRUE((*client)->Rank(testing::MugRequest(3), 5s).ok()) << "the server works before the fault";

  std::thread killer([&] {
    char byte = 0;
    if (read(fds[0], &byte, 1) == 1) kill(child, SIGKILL);
  });
  auto request = testing::MugRequest(3);
  request.task = "handover";
  const auto start = std::chrono::steady_clock::now();
  auto reply = (*client)->Rank(request, 20s);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  killer.join();
  int wstatus = 0;
  waitpid(child, &wstatus, 0);
  close(fds[0]);
  ASSERT_FALSE(reply.ok());
  // kUnavailable (server lost, from liveliness) and not kDeadlineExceeded (the 20 s timeout).
  EXPECT_EQ(reply.status().code(), StatusCode::kUnavailable) << reply.status().ToString();
  std::printf("server loss reported %.2f s after the request was sent\n", seconds);
  EXPECT_TRUE(WIFSIGNALED(wstatus));
}

}  // namespace
}  // namespace cage::api
