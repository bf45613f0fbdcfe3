// DDS Security end to end (docs/security.md): a demo PKI per test, the server and every other
// role in processes of their own (security_peer; Cyclone 0.10.2 holds one set of permissions
// per process and domain), loopback only, one domain per test (150-159, docs/service.md).
//
// What is pinned: an outsider without credentials discovers no CAGE endpoint and receives no
// sample while the server serves authenticated clients; only the server role can answer, and a
// forger whose permissions another CA signed is never believed; a server of another identity CA
// is not trusted; expired or not-yet-valid permissions and every misconfiguration are typed
// errors naming the file, and Cyclone refuses the same sets.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "cage/api/client.h"
#include "cage/api/security.h"
#include "dds_util.h"
#include "reply_routes.h"
#include "security_internal.h"
#include "security_test_util.h"
#include "test_util.h"

extern char** environ;

namespace cage::api {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using Clock = std::chrono::system_clock;
using namespace security_testing;


// A security_peer child: its standard input (closed to stop a server) and output (read by lines).
class Peer {
 public:
  explicit Peer(std::vector<std::string> args) {
    args.insert(args.begin(), kPeer);
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    int in[2], out[2];
    if (pipe2(in, O_CLOEXEC) != 0 || pipe2(out, O_CLOEXEC) != 0) return;
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, in[0], STDIN_FILENO);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&fa, in[1]);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    const int rc = posix_spawn(&pid_, kPeer.c_str(), &fa, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    close(in[0]);
    close(out[1]);
    if (rc != 0) {
      pid_ = -1;
      close(in[1]);
      close(out[0]);
      return;
    }
    stdin_ = in[1];
    stdout_ = out[0];
  }
  ~Peer() {
    if (pid_ > 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
    if (stdin_ >= 0) close(stdin_);
    if (stdout_ >= 0) close(stdout_);
  }

  // The next line of output ("" after `timeout` or at the end).
  std::string Line(std::chrono::milliseconds timeout = 20s) {
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (true) {
      const size_t nl = buffer_.find('\n');
      if (nl != std::string::npos) {
        std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return line;
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(end - std::chrono::steady_clock::now());
      if (left.count() <= 0 || stdout_ < 0) return "";
      pollfd pfd{stdout_, POLLIN, 0};
      if (poll(&pfd, 1, static_cast<int>(left.count())) <= 0) return "";
      char buf[4096];
      const ssize_t n = read(stdout_, buf, sizeof buf);
      if (n <= 0) return "";
      buffer_.append(buf, static_cast<size_t>(n));
    }
  }
  // Closes its input (a server stops) and returns its last line of output, parsed.
  nlohmann::json Finish(std::chrono::milliseconds timeout = 30s) {
    if (stdin_ >= 0) close(stdin_);
    stdin_ = -1;
    std::string last, line;
    while (!(line = Line(timeout)).empty()) last = line;
    int status = 0;
    if (pid_ > 0 && waitpid(pid_, &status, 0) == pid_) pid_ = -1;
    auto j = nlohmann::json::parse(last, nullptr, false);
    EXPECT_FALSE(j.is_discarded()) << "peer output: " << last;
    return j;
  }

 private:
  pid_t pid_ = -1;
  int stdin_ = -1, stdout_ = -1;
  std::string buffer_;
};

std::vector<std::string> PeerArgs(const std::string& mode, int domain, const std::string& security = "",
                                  const std::string& role = "") {
  std::vector<std::string> a = {mode, "--domain", std::to_string(domain)};
  if (!security.empty()) a.insert(a.end(), {"--security", security});
  if (!role.empty()) a.insert(a.end(), {"--role", role});
  return a;
}

std::unique_ptr<Client> ConnectOrDie(const DdsOptions& dds) {
  auto client = Client::Connect({.dds = dds});
  EXPECT_TRUE(client.ok()) << client.status().ToString();
  return client.ok() ? std::move(*client) : nullptr;
}

bool AnyForged(const embeddings::RankReply& reply) {
  for (const auto& g : reply.grasps) {
    if (g.id.rfind("FORGED", 0) == 0) return true;
  }
  return false;
}

// ---- Outsiders ------------------------------------------------------------------------------

TEST(Security, OutsiderDiscoversNoEndpointReceivesNothingWhileTheServerServes) {
  constexpr int kDomain = 150;
  TempDir tmp;
  const std::string pki = tmp / "pki";
  MakePki(pki);
  Peer server(PeerArgs("serve", kDomain, pki, kServerRole));
  ASSERT_EQ(server.Line(), "ready");
  auto client = ConnectOrDie(Secured(kDomain, Role(pki, kRobotRole)));
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->WaitForServer(10s).ok());

  // The outsider (no credentials) and, as the control that shows the probe can see, an
  // authenticated robot listen while this client keeps calling.
  std::vector<std::string> outsider_args = PeerArgs("probe", kDomain), insider_args = PeerArgs("probe", kDomain, pki, kRobotRole);
  outsider_args.insert(outsider_args.end(), {"--client-id", "1"});
  insider_args.insert(insider_args.end(), {"--client-id", "2"});
  Peer outsider(outsider_args);
  Peer insider(insider_args);
  size_t calls = 0, ok = 0;
  const auto end = std::chrono::steady_clock::now() + 4s;
  while (std::chrono::steady_clock::now() < end) {
    auto reply = client->Rank(testing::MugRequest(3), 2s);
    ++calls;
    ok += reply.ok() ? 1 : 0;
  }
  const nlohmann::json out = outsider.Finish(), in = insider.Finish();
  const nlohmann::json served = server.Finish();
  std::printf("outsider: %s\ninsider (robot): %s\nserver: %s\nclient: %zu/%zu calls ok\n", out.dump().c_str(),
              in.dump().c_str(), served.dump().c_str(), ok, calls);

  EXPECT_EQ(ok, calls) << "the server keeps serving authenticated clients";
  EXPECT_GT(calls, 10u);
  EXPECT_EQ(out["cage_endpoints"], 0) << "an outsider discovers no CAGE endpoint";
  EXPECT_EQ(out["samples_total"], 0) << "an outsider receives no sample, nor a reply to its requests";
  EXPECT_GT(out["requests_written"].get<int>(), 10) << "it did send requests";
  // The outsider's requests never reached the server: its clients were this one and the
  // authenticated probe (each with an id of its own).
  EXPECT_EQ(served["clients"], 2);
  EXPECT_GE(served["rank_requests"].get<size_t>(), calls);
  // The control: an authenticated robot discovers the endpoints, but may read neither the
  // requests nor the replies of the default partition (every client's replies are in its own
  // partition, docs/service.md "Reply routing"): it receives none of this client's replies.
  EXPECT_GT(in["cage_endpoints"].get<int>(), 0);
  EXPECT_EQ(in["samples"].value("cage_rr_rank", 0), 0);
  EXPECT_EQ(in["samples"].value("cage_rq_rank", 0), 0);
  EXPECT_NE(in["denied"].dump().find("read cage_rq_rank"), std::string::npos) << in["denied"].dump();
  EXPECT_NE(in["denied"].dump().find("read cage_rr_rank"), std::string::npos) << in["denied"].dump();
}

// Issue 23 item 9: two robots calling at once each receive only their own replies — counted as
// samples taken from their reply readers (no filter: DDS delivers a reader only its partition's
// replies) — and an operator's replies reach neither.
TEST(Security, EachRobotReceivesOnlyItsOwnReplies) {
  constexpr int kDomain = 192;
  TempDir tmp;
  const std::string pki = tmp / "pki";
  MakePki(pki);
  Peer server(PeerArgs("serve", kDomain, pki, kServerRole));
  ASSERT_EQ(server.Line(), "ready");
  auto a = ConnectOrDie(Secured(kDomain, Role(pki, kRobotRole)));
  auto b = ConnectOrDie(Secured(kDomain, Role(pki, kRobotRole)));
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  ASSERT_TRUE(a->WaitForServer(10s).ok());
  ASSERT_TRUE(b->WaitForServer(10s).ok());
  // An operator in a process of its own calls meanwhile (its replies are in cage-reply-operator.*).
  std::vector<std::string> op_args = PeerArgs("probe", kDomain, pki, kOperatorRole);
  op_args.insert(op_args.end(), {"--client-id", "3"});
  Peer op(op_args);
  constexpr int kCalls = 150;
  auto calls = [](Client* c, int* ok) {
    for (int i = 0; i < kCalls; ++i) *ok += c->Rank(testing::MugRequest(3 + i % 3), 5s).ok() ? 1 : 0;
  };
  int ok_a = 0, ok_b = 0;
  std::thread ta(calls, a.get(), &ok_a), tb(calls, b.get(), &ok_b);
  ta.join();
  tb.join();
  const ClientStats sa = a->stats(), sb = b->stats();
  op.Finish();
  const nlohmann::json served = server.Finish();
  std::printf("robot a: %d/%d ok, %zu reply samples received, %zu another client's; robot b: %d/%d ok, %zu, %zu; "
              "server: %s\n",
              ok_a, kCalls, sa.replies_received, sa.foreign_replies_seen, ok_b, kCalls, sb.replies_received,
              sb.foreign_replies_seen, served.dump().c_str());
  EXPECT_EQ(ok_a, kCalls);
  EXPECT_EQ(ok_b, kCalls);
  EXPECT_EQ(sa.foreign_replies_seen, 0u) << "robot a received robot b's (or the operator's) replies";
  EXPECT_EQ(sb.foreign_replies_seen, 0u) << "robot b received robot a's (or the operator's) replies";
  // What each reader received is its own replies (duplicates of a re-sent request at most).
  EXPECT_GE(sa.replies_received, static_cast<size_t>(kCalls));
  EXPECT_LE(sa.replies_received, static_cast<size_t>(kCalls) + sa.resends + sa.hedges);
  EXPECT_GE(sb.replies_received, static_cast<size_t>(kCalls));
  EXPECT_LE(sb.replies_received, static_cast<size_t>(kCalls) + sb.resends + sb.hedges);
  EXPECT_GE(served["rank_requests"].get<size_t>(), 2u * kCalls);
}

TEST(Security, PlainClientFindsNoSecuredServer) {
  constexpr int kDomain = 151;
  TempDir tmp;
  const std::string pki = tmp / "pki";
  MakePki(pki);
  Peer server(PeerArgs("serve", kDomain, pki, kServerRole));
  ASSERT_EQ(server.Line(), "ready");
  auto plain = ConnectOrDie(testing::Loopback(kDomain));
  ASSERT_NE(plain, nullptr);
  auto reply = plain->Rank(testing::MugRequest(3), 3s);
  ASSERT_FALSE(reply.ok());
  EXPECT_EQ(reply.status().code(), StatusCode::kUnavailable) << reply.status().ToString();
  EXPECT_EQ(server.Finish()["rank_requests"], 0);
}

// ---- Who may answer -------------------------------------------------------------------------

TEST(Security, OnlyTheServerRoleMayWriteReplies) {
  constexpr int kDomain = 152;
  TempDir tmp;
  const std::string pki = tmp / "pki";
  MakePki(pki);
  for (const char* role : {kRobotRole, kOperatorRole}) {
    Peer impostor(PeerArgs("serve", kDomain, pki, role));
    const std::string line = impostor.Line();
    // The reply writer cannot be created: its permissions do not grant cage_rr_*.
    EXPECT_EQ(line.rfind("error permission_denied", 0), 0u) << role << ": " << line;
    EXPECT_NE(line.find("cage_r"), std::string::npos) << line;
  }
}

TEST(Security, ForgedRepliesNeverReachAClient) {
  constexpr int kDomain = 153;
  TempDir tmp;
  const std::string pki = tmp / "pki", rogue_pki = tmp / "rogue";
  MakePki(pki);
  // A stolen robot identity with permissions of its own making: a permissions CA of its own
  // signed it the server's rights (its local checks pass; nobody else trusts that CA).
  DemoPkiOptions rogue;
  rogue.roles = {kRobotRole};
  rogue.access = CageTopicAccess();
  for (auto& row : rogue.access) {
    for (auto* roles : {&row.publishers, &row.subscribers}) {
      for (auto& r : *roles) r = (r == kServerRole) ? kRobotRole : r;
    }
  }
  MakePki(rogue_pki, rogue);
  SecurityOptions forger = Role(pki, kRobotRole);
  const SecurityOptions rogue_robot = Role(rogue_pki, kRobotRole);
  forger.permissions_ca = rogue_robot.permissions_ca;
  forger.governance = rogue_robot.governance;
  forger.permissions = rogue_robot.permissions;
  ASSERT_TRUE(CheckSecurity(forger, kDomain).ok()) << "the forger's own checks pass";
  const std::string forger_profile = Profile(tmp / "forger.json", forger);

  Peer server(PeerArgs("serve", kDomain, pki, kServerRole));
  ASSERT_EQ(server.Line(), "ready");
  std::vector<std::string> forge_args = PeerArgs("serve", kDomain, forger_profile);
  forge_args.push_back("--forge");
  Peer forging(forge_args);
  ASSERT_EQ(forging.Line(), "ready") << "the forger's server starts (locally its permissions verify)";

  auto client = ConnectOrDie(Secured(kDomain, Role(pki, kRobotRole)));
  ASSERT_NE(client, nullptr);
  ASSERT_TRUE(client->WaitForServer(10s).ok());
  int forged = 0, ok = 0;
  for (int i = 0; i < 40; ++i) {
    auto reply = client->Rank(testing::MugRequest(4), 2s);
    if (reply.ok()) {
      ++ok;
      forged += AnyForged(*reply) ? 1 : 0;
    }
  }
  EXPECT_EQ(ok, 40);
  EXPECT_EQ(forged, 0);
  const nlohmann::json real = server.Finish();
  EXPECT_EQ(real["rank_requests"], 40);
  // The forger alone: the client finds no server at all.
  auto alone = client->Rank(testing::MugRequest(4), 3s);
  ASSERT_FALSE(alone.ok());
  EXPECT_EQ(alone.status().code(), StatusCode::kUnavailable) << alone.status().ToString();
  EXPECT_EQ(forging.Finish()["rank_requests"], 0) << "no request ever reached the forger";
}

// ---- Who may teach --------------------------------------------------------------------------

// The permissions grant the teach service's topics to operators only. Checked on the topic
// names themselves (Cyclone's access control decides by name; the probe writes rank-typed
// samples there): a robot cannot create a teach request writer and nothing it sends reaches a
// reader with the server's rights, while an operator's samples do. (The teach client itself:
// teach_test.cc, TeachSecurity.ARobotMayNotTeachAnOperatorMay.)
TEST(Security, OnlyAnOperatorMayWriteTeachRequests) {
  constexpr int kDomain = 158;
  const std::string teach_rq = std::string(internal::kRequestTopicPrefix) + "teach";
  TempDir tmp;
  const std::string pki = tmp / "pki";
  MakePki(pki);
  for (const char* role : {kRobotRole, kOperatorRole}) {
    // A listener with the server's rights (it may read every request topic), then the caller.
    std::vector<std::string> listen_args = PeerArgs("probe", kDomain, pki, kServerRole);
    listen_args.insert(listen_args.end(), {"--seconds", "5"});
    Peer listener(listen_args);
    std::vector<std::string> caller_args = PeerArgs("probe", kDomain, pki, role);
    caller_args.insert(caller_args.end(), {"--seconds", "3", "--client-id", "7"});
    Peer caller(caller_args);
    const nlohmann::json sent = caller.Finish(), heard = listener.Finish();
    std::printf("%s: %s\nlistener (server role): %s\n", role, sent.dump().c_str(), heard.dump().c_str());
    const std::string denied = sent["denied"].dump();
    // The control: the caller was matched and heard on the rank service.
    EXPECT_GT(heard["samples"].value("cage_rq_rank", 0), 0) << role;
    if (std::string(role) == kRobotRole) {
      EXPECT_NE(denied.find(teach_rq), std::string::npos) << "a robot may not write teach requests: " << denied;
      EXPECT_EQ(sent["written"].value(teach_rq, 0), 0);
      EXPECT_EQ(heard["samples"].value(teach_rq, 0), 0) << "no robot teach sample reaches the server";
    } else {
      EXPECT_EQ(denied.find("write " + teach_rq), std::string::npos) << denied;
      EXPECT_GT(sent["written"].value(teach_rq, 0), 10);
      EXPECT_GT(heard["samples"].value(teach_rq, 0), 0) << "an operator's teach samples reach the server";
    }
  }
}

TEST(Security, ServerOfAnotherIdentityCaIsNotTrusted) {
  constexpr int kDomain = 154;
  TempDir tmp;
  const std::string pki = tmp / "pki", other = tmp / "other";
  MakePki(pki);
  MakePki(other);  // the same subject names, other CAs
  // A server certificate from the other identity CA with the real, signed server permissions
  // (same subject): only the identity CA differs.
  SecurityOptions impostor = Role(pki, kServerRole);
  const SecurityOptions other_server = Role(other, kServerRole);
  impostor.identity_ca = other_server.identity_ca;
  impostor.identity_certificate = other_server.identity_certificate;
  impostor.private_key = other_server.private_key;
  ASSERT_TRUE(CheckSecurity(impostor, kDomain).ok()) << "its own checks pass";
  std::vector<std::string> args = PeerArgs("serve", kDomain, Profile(tmp / "impostor.json", impostor));
  args.push_back("--forge");
  Peer server(args);
  ASSERT_EQ(server.Line(), "ready");
  auto client = ConnectOrDie(Secured(kDomain, Role(pki, kRobotRole)));
  ASSERT_NE(client, nullptr);
  const Status found = client->WaitForServer(4s);
  EXPECT_EQ(found.code(), StatusCode::kUnavailable) << found.ToString();
  auto reply = client->Rank(testing::MugRequest(3), 2s);
  ASSERT_FALSE(reply.ok());
  EXPECT_EQ(reply.status().code(), StatusCode::kUnavailable);
  EXPECT_EQ(server.Finish()["rank_requests"], 0);
}

// ---- Misconfiguration -----------------------------------------------------------------------

TEST(Security, ExpiredAndNotYetValidPermissionsAreRefusedWithAClearMessage) {
  constexpr int kDomain = 155;
  TempDir tmp;
  const auto now = Clock::now();
  DemoPkiOptions expired;
  expired.grant_not_before = now - std::chrono::hours(48);
  expired.grant_not_after = now - std::chrono::hours(24);
  MakePki(tmp / "expired", expired);
  DemoPkiOptions early;
  early.grant_not_before = now + std::chrono::hours(24);
  early.grant_not_after = now + std::chrono::hours(48);
  MakePki(tmp / "early", early);

  const SecurityOptions old_robot = Role(tmp / "expired", kRobotRole);
  auto client = Client::Connect({.dds = Secured(kDomain, old_robot)});
  ASSERT_FALSE(client.ok());
  EXPECT_EQ(client.status().code(), StatusCode::kPermissionDenied);
  EXPECT_NE(client.status().message().find(old_robot.permissions), std::string::npos) << client.status().ToString();
  EXPECT_NE(client.status().message().find("expired on"), std::string::npos) << client.status().ToString();
  testing::FakeBackend backend;
  auto server = Server::Start(backend, {.dds = Secured(kDomain, Role(tmp / "expired", kServerRole))});
  ASSERT_FALSE(server.ok());
  EXPECT_EQ(server.status().code(), StatusCode::kPermissionDenied);

  auto not_yet = Client::Connect({.dds = Secured(kDomain, Role(tmp / "early", kRobotRole))});
  ASSERT_FALSE(not_yet.ok());
  EXPECT_EQ(not_yet.status().code(), StatusCode::kPermissionDenied);
  EXPECT_NE(not_yet.status().message().find("not valid yet"), std::string::npos) << not_yet.status().ToString();
}

// Each misconfiguration: CheckSecurity's typed error names the file; and Cyclone, given the
// same files directly, refuses them too (its reason kept from its log) — the check is the
// plugins' own, made first.
TEST(Security, EveryMisconfigurationIsATypedErrorNamingTheFileAndCycloneRefusesItToo) {
  TempDir tmp;
  const std::string pki = tmp / "pki", other = tmp / "other";
  MakePki(pki);
  MakePki(other);
  const SecurityOptions good = Role(pki, kRobotRole);
  const std::string tampered = tmp / "tampered.p7s";
  {
    std::ifstream in(good.permissions);
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t at = text.find("cage_rq_rank");
    ASSERT_NE(at, std::string::npos);
    text.replace(at, 12, "cage_rq_XXXX");  // the robot tries to widen its rights
    std::ofstream(tampered) << text;
  }
  struct Case {
    const char* name;
    SecurityOptions security;
    StatusCode code;
    std::string names;  // the file the message must name
    const char* says;   // and a word of why
    bool cyclone_refuses = true;  // at creation (else only every handshake fails)
  };
  std::vector<Case> cases;
  auto with = [&](auto change) {
    SecurityOptions s = good;
    change(s);
    return s;
  };
  cases.push_back({"missing file", with([&](auto& s) { s.private_key = tmp / "nope.pem"; }), StatusCode::kNotFound,
                   tmp / "nope.pem", "does not exist"});
  cases.push_back({"wrong identity CA", with([&](auto& s) { s.identity_ca = Role(other, kRobotRole).identity_ca; }),
                   StatusCode::kPermissionDenied, good.identity_certificate, "not valid for identity CA"});
  cases.push_back({"subject mismatch", with([&](auto& s) { s.permissions = Role(pki, kServerRole).permissions; }),
                   StatusCode::kPermissionDenied, Role(pki, kServerRole).permissions, "no grant"});
  cases.push_back({"tampered signature", with([&](auto& s) { s.permissions = tampered; }),
                   StatusCode::kPermissionDenied, tampered, "signature does not verify"});
  cases.push_back({"another permissions CA", with([&](auto& s) { s.governance = Role(other, kRobotRole).governance; }),
                   StatusCode::kPermissionDenied, Role(other, kRobotRole).governance, "signature does not verify"});
  // Cyclone 0.10.2 accepts a key that is not the certificate's when the participant is created;
  // the participant then fails every handshake. CheckSecurity says so first.
  cases.push_back({"someone else's key", with([&](auto& s) { s.private_key = Role(pki, kServerRole).private_key; }),
                   StatusCode::kPermissionDenied, Role(pki, kServerRole).private_key, "not the key", false});
  cases.push_back({"not a certificate", with([&](auto& s) { s.identity_certificate = good.permissions; }),
                   StatusCode::kParseError, good.permissions, "not a PEM certificate"});
  int domain = 156;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    auto checked = CheckSecurity(c.security, domain);
    ASSERT_FALSE(checked.ok());
    EXPECT_EQ(checked.status().code(), c.code) << checked.status().ToString();
    EXPECT_NE(checked.status().message().find(c.names), std::string::npos) << checked.status().ToString();
    EXPECT_NE(checked.status().message().find(c.says), std::string::npos) << checked.status().ToString();
    // Client::Connect reports the same, before any participant exists.
    auto client = Client::Connect({.dds = Secured(domain, c.security)});
    ASSERT_FALSE(client.ok());
    EXPECT_EQ(client.status().ToString(), checked.status().ToString());
  }
  // Cyclone itself, given each set (in a domain of its own each time): refused, with a reason
  // in its log; the good set is accepted.
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    if (c.code == StatusCode::kNotFound || !c.cyclone_refuses) continue;  // nothing to hand over / accepted
    const dds_entity_t d = dds_create_domain(static_cast<dds_domainid_t>(domain), LoopbackConfigXml().c_str());
    ASSERT_GT(d, 0);
    std::string log;
    auto qos = internal::SecurityQos(c.security);
    const dds_entity_t p = internal::CreateParticipantKeepingLog(domain, qos.get(), &log);
    EXPECT_LT(p, 0) << "Cyclone accepted what CheckSecurity refused";
    EXPECT_FALSE(log.empty());
    std::printf("%s: Cyclone says: %s\n", c.name, log.c_str());
    dds_delete(d);
  }
  const dds_entity_t d = dds_create_domain(static_cast<dds_domainid_t>(domain), LoopbackConfigXml().c_str());
  std::string log;
  auto qos = internal::SecurityQos(good);
  const dds_entity_t p = internal::CreateParticipantKeepingLog(domain, qos.get(), &log);
  EXPECT_GT(p, 0) << log;
  dds_delete(d);
}

TEST(Security, ResolvingRolesAndProfiles) {
  TempDir tmp;
  const std::string pki = tmp / "pki";
  MakePki(pki);
  auto no_role = ResolveSecurity(pki, "");
  EXPECT_EQ(no_role.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(no_role.status().message().find("operator, robot, server"), std::string::npos) << no_role.status().ToString();
  EXPECT_EQ(ResolveSecurity(pki, "admin").status().code(), StatusCode::kNotFound);
  EXPECT_EQ(ResolveSecurity(tmp / "none", "robot").status().code(), StatusCode::kNotFound);
  const SecurityOptions robot = Role(pki, kRobotRole);
  auto from_profile = ResolveSecurity(Profile(tmp / "robot.json", robot), "");
  ASSERT_TRUE(from_profile.ok()) << from_profile.status().ToString();
  EXPECT_EQ(from_profile->permissions, robot.permissions);
  EXPECT_TRUE(CheckSecurity(*from_profile, 7).ok());
  std::ofstream(tmp / "bad.json") << R"({"identity_ca": "a.pem", "permission": "typo.p7s"})";
  auto bad = ResolveSecurity(tmp / "bad.json", "");
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("permission"), std::string::npos);
  // A partial set and an id Cyclone cannot secure.
  SecurityOptions partial = robot;
  partial.governance.clear();
  EXPECT_EQ(CheckSecurity(partial, 7).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(CheckSecurity(robot, 231).status().code(), StatusCode::kInvalidArgument);
}

TEST(Security, OneSetOfCredentialsPerProcessAndDomain) {
  constexpr int kDomain = 157;
  TempDir tmp;
  const std::string pki = tmp / "pki";
  MakePki(pki);
  auto robot = ConnectOrDie(Secured(kDomain, Role(pki, kRobotRole)));
  ASSERT_NE(robot, nullptr);
  auto second = ConnectOrDie(Secured(kDomain, Role(pki, kRobotRole)));
  EXPECT_NE(second, nullptr) << "the same credentials share the domain";
  // Cyclone would give an operator (or a plain participant) the robot's permissions here.
  auto op = Client::Connect({.dds = Secured(kDomain, Role(pki, kOperatorRole))});
  ASSERT_FALSE(op.ok());
  EXPECT_EQ(op.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(op.status().message().find("process of its own"), std::string::npos) << op.status().ToString();
  auto plain = Client::Connect({.dds = testing::Loopback(kDomain)});
  EXPECT_EQ(plain.status().code(), StatusCode::kFailedPrecondition);
  robot.reset();
  second.reset();
  // Once the domain is free again, another role may use it.
  auto later = Client::Connect({.dds = Secured(kDomain, Role(pki, kOperatorRole))});
  EXPECT_TRUE(later.ok()) << later.status().ToString();
}

}  // namespace
}  // namespace cage::api
