// DDS Security's demo PKI and command line (docs/security.md): `cage security init` makes every
// file, refuses to overwrite and validates its options; the permissions follow the access table;
// a secured demo works end to end and roles are checked. The DDS end-to-end cases are in
// security_test.cc.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "cage/api/security.h"
#include "reply_routes.h"
#include "security_internal.h"
#include "security_test_util.h"
#include "test_util.h"

namespace cage::api {
namespace {

using namespace security_testing;

TEST(SecurityPki, InitMakesEveryFileRefusesToOverwriteAndValidatesOptions) {
  TempDir tmp;
  const std::string pki = tmp / "pki";
  DemoPkiOptions options;
  options.days = 30;
  options.subject = "/C=DE/O=Test Lab";
  const DemoPkiSummary made = MakePki(pki, options);
  for (const auto& [path, what] : made.files) EXPECT_TRUE(fs::exists(fs::path(pki) / path)) << path;
  EXPECT_NEAR(std::chrono::duration<double>(made.not_after - made.not_before).count() / 86400.0, 30.0, 0.01);
  EXPECT_EQ(fs::status(Role(pki, kRobotRole).private_key).permissions() & fs::perms::others_read, fs::perms::none);
  for (const char* role : {kServerRole, kRobotRole, kOperatorRole}) {
    auto report = CheckSecurity(Role(pki, role), 0);
    ASSERT_TRUE(report.ok()) << report.status().ToString();
    EXPECT_EQ(report->subject, std::string("CN=") + role + ",O=Test Lab,C=DE");
  }
  const auto before = fs::last_write_time(Role(pki, kRobotRole).identity_certificate);
  options.dir = pki;
  auto again = MakeDemoPki(options);
  EXPECT_EQ(again.status().code(), StatusCode::kAlreadyExists);
  EXPECT_EQ(fs::last_write_time(Role(pki, kRobotRole).identity_certificate), before);
  for (auto change : std::vector<std::function<void(DemoPkiOptions&)>>{
           [](auto& o) { o.days = 0; }, [](auto& o) { o.subject = "O=no slash"; },
           [](auto& o) { o.subject = "/O=x/CN=mine"; }, [](auto& o) { o.roles = {"Robot!"}; }}) {
    DemoPkiOptions bad;
    bad.dir = tmp / "bad";
    change(bad);
    EXPECT_EQ(MakeDemoPki(bad).status().code(), StatusCode::kInvalidArgument);
    EXPECT_FALSE(fs::exists(tmp / "bad"));
  }
  DemoPkiOptions no_openssl;
  no_openssl.dir = tmp / "none";
  no_openssl.openssl = "openssl-that-is-not-installed";
  EXPECT_EQ(MakeDemoPki(no_openssl).status().code(), StatusCode::kNotFound);
  EXPECT_FALSE(fs::exists(tmp / "none"));
}

// From the command line, as README says: `cage security init DIR` then `cage demo --security
// DIR` ranks over a secured domain (server and client in processes of their own); a client
// role that may not call is refused with exit code 7, an unknown role is a local error.
TEST(SecurityCli, InitThenSecuredDemoWorksAndRolesAreChecked) {
  constexpr int kDomain = 159;
  ASSERT_TRUE(fs::exists(kCage)) << kCage << " not built (a dependency of this test)";
  TempDir tmp;
  const std::string pki = tmp / "pki";
  auto sh = [](const std::string& cmd) { return testing::RunShell(cmd); };

  const auto init = sh(kCage + " security init " + pki + " --days 2");
  ASSERT_EQ(init.code, 0) << init.out;
  EXPECT_NE(init.out.find("operator/permissions.p7s"), std::string::npos) << init.out;
  const std::string demo = kCage + " demo --domain " + std::to_string(kDomain) + " --security " + pki;
  const auto secured = sh(demo);
  EXPECT_EQ(secured.code, 0) << secured.out;
  EXPECT_NE(secured.out.find("DDS Security on: server role 'server', client role 'robot'"), std::string::npos)
      << secured.out;
  EXPECT_NE(secured.out.find("Service summary: 5 rank"), std::string::npos) << secured.out;
  const auto as_server = sh(demo + " --role server");
  EXPECT_EQ(as_server.code, 7) << as_server.out;
  EXPECT_NE(as_server.out.find("permission_denied"), std::string::npos) << as_server.out;
  const auto nobody = sh(demo + " --role nobody");
  EXPECT_EQ(nobody.code, 1) << nobody.out;
  EXPECT_NE(nobody.out.find("no role 'nobody'"), std::string::npos) << nobody.out;
}

TEST(SecurityPki, PermissionsFollowTheAccessTable) {
  // One row per topic and partition; a new service is one more set of rows.
  const auto rows = CageTopicAccess();
  auto find = [&](const std::string& topic, const std::string& partition) -> const TopicAccess* {
    for (const auto& r : rows) {
      if (r.topic == topic && r.partition == partition) return &r;
    }
    return nullptr;
  };
  for (const char* topic : {internal::kRankRequestTopic, internal::kExplainRequestTopic, internal::kQueryRequestTopic}) {
    const TopicAccess* row = find(topic, "");
    ASSERT_NE(row, nullptr) << topic;
    EXPECT_EQ(row->subscribers, std::vector<std::string>{kServerRole});
    EXPECT_EQ(row->publishers, (std::vector<std::string>{kRobotRole, kOperatorRole}));
  }
  const TopicAccess* teach = find("cage_rq_teach", "");
  ASSERT_NE(teach, nullptr);
  EXPECT_EQ(teach->publishers, std::vector<std::string>{kOperatorRole});
  // Replies: each caller role reads only its own clients' partitions; nobody reads the default one.
  for (const char* topic : {internal::kRankReplyTopic, internal::kExplainReplyTopic, internal::kQueryReplyTopic}) {
    const TopicAccess* shared = find(topic, "");
    ASSERT_NE(shared, nullptr) << topic;
    EXPECT_TRUE(shared->subscribers.empty()) << topic << ": no role reads the default partition's replies";
    for (const char* role : {kRobotRole, kOperatorRole}) {
      const TopicAccess* own = find(topic, internal::ReplyPartitionPattern(role));
      ASSERT_NE(own, nullptr) << topic << " " << role;
      EXPECT_EQ(own->subscribers, std::vector<std::string>{role});
      EXPECT_EQ(own->publishers, std::vector<std::string>{kServerRole});
    }
  }
}


}  // namespace
}  // namespace cage::api
