// Issue 17, row 7: truthful errors. (1) When every DDS participant slot of a domain is taken on
// this machine, creating a client says so (resource_exhausted, the limit and how to raise it;
// `cage rank` exits 8), and a raised limit works. (2) A server that is alive but stopped
// (SIGSTOP) is "not answering" (deadline_exceeded naming the stopped process), not "lost"; it
// answers again after SIGCONT; once killed it is "lost" within a second or two. A client that
// starts while the server is stopped is told of the stopped process holding a slot of the domain. The processes
// holding slots and the server run in forked children (forked before this process touches
// DDS). Domains 148 and 149.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>

#include "cage/api/client.h"
#include "cage/api/service.h"
#include "dds_util.h"
#include "test_util.h"

namespace cage::api {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

// A child that runs `body` (after which it signals readiness on a pipe) and then waits to be
// killed. Returns its pid; the parent has read the readiness byte (or the child failed: -1).
template <typename Body>
pid_t ForkHolding(Body body) {
  int fds[2];
  if (pipe(fds) != 0) return -1;
  const pid_t child = fork();
  if (child < 0) return -1;
  if (child == 0) {
    close(fds[0]);
    const bool ok = body();
    const char byte = ok ? 'y' : 'n';
    (void)!write(fds[1], &byte, 1);
    if (!ok) _exit(2);
    for (;;) pause();
  }
  close(fds[1]);
  char byte = 0;
  const bool ready = read(fds[0], &byte, 1) == 1 && byte == 'y';
  close(fds[0]);
  if (!ready) {
    kill(child, SIGKILL);
    waitpid(child, nullptr, 0);
    return -1;
  }
  return child;
}

// Waits (up to 2 s) until every thread of `pid` is stopped: kill(SIGSTOP) returns before the
// threads are, and a request written at once could still be answered.
bool WaitStopped(pid_t pid) {
  const auto give_up = Clock::now() + 2s;
  while (Clock::now() < give_up) {
    bool all = true;
    std::error_code ec;
    for (const auto& task : std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/task", ec)) {
      std::ifstream in(task.path() / "stat");
      std::string stat;
      std::getline(in, stat);
      const size_t close = stat.rfind(')');
      if (close == std::string::npos || close + 2 >= stat.size() || (stat[close + 2] != 'T' && stat[close + 2] != 't'))
        all = false;
    }
    if (all && !ec) return true;
    std::this_thread::sleep_for(1ms);
  }
  return false;
}

// SIGKILLs and reaps a child when the test ends, however it ends (a stopped child left behind
// would hold the test's output pipe open).
struct Reaper {
  explicit Reaper(pid_t p) : pid(p) {}
  Reaper(Reaper&& other) noexcept : pid(other.pid) { other.pid = 0; }
  Reaper(const Reaper&) = delete;
  Reaper& operator=(const Reaper&) = delete;
  pid_t pid;
  ~Reaper() {
    if (pid <= 0) return;
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
  }
};

using testing::RunShell;
using testing::ShellRun;

TEST(ParticipantSlots, ExhaustedSlotsSayHowToRaiseTheLimitAndARaisedLimitWorks) {
  constexpr int kDomain = 148;
  const DdsOptions two{.domain = kDomain, .config_xml = LoopbackConfigXml(2)};
  std::vector<Reaper> holders;
  holders.reserve(2);
  for (int i = 0; i < 2; ++i) {  // two processes take the two slots
    holders.push_back(Reaper{ForkHolding([&] {
      static StatusOr<internal::Participant> p = internal::Participant::Create(two);
      if (!p.ok()) std::fprintf(stderr, "holder: %s\n", p.status().ToString().c_str());
      return p.ok();
    })});
  }
  for (size_t i = 0; i < holders.size(); ++i) ASSERT_GT(holders[i].pid, 0) << "holder " << i << " could not take a slot";
  auto client = Client::Connect({.dds = two});
  ASSERT_FALSE(client.ok());
  EXPECT_EQ(client.status().code(), StatusCode::kResourceExhausted) << client.status().ToString();
  const std::string& m = client.status().message();
  EXPECT_NE(m.find("no free DDS participant slot for domain 148 on this machine"), std::string::npos) << m;
  EXPECT_NE(m.find("Failed to find a free participant index"), std::string::npos) << "Cyclone's own words: " << m;
  EXPECT_NE(m.find("--max-participants"), std::string::npos) << m;
  EXPECT_NE(m.find("CAGE_DDS_MAX_PARTICIPANTS"), std::string::npos) << m;

  // The command line: exit 8 and the same words, from the option and from the environment.
  const std::string cage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
  const std::string request = std::string(CAGE_SOURCE_DIR) + "/datasets/starter/requests/hot_mug_handover.json";
  for (const std::string& limit : {std::string(" --max-participants 2"), std::string("")}) {
    const std::string env = limit.empty() ? "CAGE_DDS_MAX_PARTICIPANTS=2 " : "";
    ShellRun r = RunShell(env + cage + " rank --request " + request + " --domain 148 --timeout-ms 500" + limit);
    EXPECT_EQ(r.code, 8) << r.out;
    EXPECT_NE(r.out.find("resource_exhausted: "), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("no free DDS participant slot"), std::string::npos) << r.out;
  }
  ShellRun bad = RunShell("CAGE_DDS_MAX_PARTICIPANTS=1 " + cage + " rank --request " + request + " --domain 148");
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("CAGE_DDS_MAX_PARTICIPANTS=1: must be an integer in [2, 120]"), std::string::npos) << bad.out;

  // A raised limit: this process gets a slot (no server here, so "no server", not "no slot").
  // Not the third: Cyclone 0.10.2 keeps the sockets of the index it tried last when it fails
  // (its search steps past that index before checking it), so this process holds index 2.
  auto more = Client::Connect({.dds = {.domain = kDomain, .config_xml = LoopbackConfigXml(4)}});
  ASSERT_TRUE(more.ok()) << more.status().ToString();
  auto reply = (*more)->Rank(testing::MugRequest(2), 300ms);
  EXPECT_EQ(reply.status().code(), StatusCode::kUnavailable) << reply.status().ToString();
}

TEST(NotAnswering, AStoppedServerIsNotAnsweringThenAnswersAgainAndAKilledOneIsLost) {
  constexpr int kDomain = 149;
  const pid_t server = ForkHolding([] {
    static testing::FakeBackend backend;
    static StatusOr<std::unique_ptr<Server>> s = Server::Start(backend, {.dds = testing::Loopback(kDomain)});
    return s.ok();
  });
  ASSERT_GT(server, 0);
  Reaper reaper{server};
  auto client = Client::Connect({.dds = testing::Loopback(kDomain)});
  ASSERT_TRUE(client.ok()) << client.status().ToString();
  ASSERT_TRUE((*client)->WaitForServer(10s).ok());
  ASSERT_TRUE((*client)->Rank(testing::MugRequest(3), 5s).ok()) << "the server works";

  ASSERT_EQ(kill(server, SIGSTOP), 0);
  ASSERT_TRUE(WaitStopped(server));
  auto start = Clock::now();
  auto stopped = (*client)->Rank(testing::MugRequest(3), 2s);
  const double waited = std::chrono::duration<double>(Clock::now() - start).count();
  ASSERT_FALSE(stopped.ok());
  EXPECT_EQ(stopped.status().code(), StatusCode::kDeadlineExceeded) << stopped.status().ToString();
  const std::string& m = stopped.status().message();
  EXPECT_NE(m.find("the CAGE server is not answering"), std::string::npos) << m;
  EXPECT_NE(m.find("process " + std::to_string(server) + " on this host is stopped"), std::string::npos) << m;
  EXPECT_EQ(m.find("lost"), std::string::npos) << m;
  EXPECT_GT(waited, 1.8) << "it waited for its timeout: a stopped server may come back";

  // A client made while the server is stopped: its reply reader is in a partition of its own,
  // for which the stopped server cannot make a reply route (docs/service.md, "Reply routing"),
  // so, like a `cage rank` started now (which discovers nothing: the server cannot answer
  // discovery), it is told of the stopped process holding a slot of the domain (exit 6,
  // deadline_exceeded, not 5 "no server").
  {
    auto late = Client::Connect({.dds = testing::Loopback(kDomain)});
    ASSERT_TRUE(late.ok()) << late.status().ToString();
    auto r = (*late)->Rank(testing::MugRequest(3), 1s);
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.status().code(), StatusCode::kDeadlineExceeded) << r.status().ToString();
    const std::string& lm = r.status().message();
    EXPECT_NE(lm.find("process " + std::to_string(server) + " ("), std::string::npos) << lm;
    EXPECT_NE(lm.find("is stopped (SIGSTOP?) while holding a participant slot of the domain"), std::string::npos) << lm;
    const std::string cage = std::string(CAGE_BINARY_DIR) + "/bin/cage";
    const std::string request = std::string(CAGE_SOURCE_DIR) + "/datasets/starter/requests/hot_mug_handover.json";
    ShellRun cli = RunShell(cage + " rank --request " + request + " --domain 149 --timeout-ms 1000");
    EXPECT_EQ(cli.code, 6) << cli.out;
    EXPECT_NE(cli.out.find("error: deadline_exceeded: no CAGE server answers rank requests on DDS domain 149, and process " +
                           std::to_string(server) + " ("),
              std::string::npos)
        << cli.out;
    EXPECT_NE(cli.out.find("is stopped (SIGSTOP?) while holding a participant slot of the domain: if it is the CAGE "
                           "server, the server is not answering"),
              std::string::npos)
        << cli.out;
    std::printf("cage rank started while the server is stopped: exit %d, %s", cli.code, cli.out.c_str());
  }

  ASSERT_EQ(kill(server, SIGCONT), 0);
  auto again = (*client)->Rank(testing::MugRequest(3), 5s);
  EXPECT_TRUE(again.ok()) << "after SIGCONT it answers: " << again.status().ToString();

  ASSERT_EQ(kill(server, SIGKILL), 0);  // a zombie until reaped: its process is gone
  start = Clock::now();
  auto killed = (*client)->Rank(testing::MugRequest(3), 20s);
  const double lost_after = std::chrono::duration<double>(Clock::now() - start).count();
  ASSERT_FALSE(killed.ok());
  EXPECT_EQ(killed.status().code(), StatusCode::kUnavailable) << killed.status().ToString();
  EXPECT_NE(killed.status().message().find("lost"), std::string::npos) << killed.status().message();
  EXPECT_LT(lost_after, 5.0) << "a killed server is lost after its liveliness lease, not the 20 s timeout";
  // The message states the time waited, not the timeout ("no rank reply within 20000 ms"
  // after ~0.5 s).
  EXPECT_EQ(killed.status().message().find("within 20000 ms"), std::string::npos) << killed.status().message();
  EXPECT_NE(killed.status().message().find("(timeout 20000 ms)"), std::string::npos) << killed.status().message();
  std::printf("stopped: not answering after %.2f s (timeout 2 s); killed: lost after %.2f s\n", waited, lost_after);
  waitpid(server, nullptr, 0);
  reaper.pid = 0;
}

}  // namespace
}  // namespace cage::api
