// The throwaway PostgreSQL cluster the tests run against (scripts/pg_test_cluster.sh): under
// ctest one cluster serves the whole run (fixture "postgres", started before and stopped after
// the tests that need it); a test binary run by hand starts its own and stops it at exit.
// Each test gets a database of its own.
//
//   TEST(Something, OnPostgres) {
//     std::string uri;
//     CAGE_REQUIRE_POSTGRES(uri);        // a fresh empty database: "postgresql:///cage_t_..."
//     auto store = kg::TripleStore::Open({.path = uri});
//
// Where PostgreSQL is not installed the test skips, saying why — unless CAGE_REQUIRE_DATA=1
// (CI, .ci/run), where that is a failure (tests/test_data.h). Where it is installed but the
// cluster or the test's database cannot be had, the test fails.
#pragma once

#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <pqxx/pqxx>
#include <sstream>
#include <string>

#include "test_data.h"

namespace cage::testing {

class PostgresTestCluster {
 public:
  // The cluster (started on first use), or why there is none.
  static PostgresTestCluster& Get() {
    static PostgresTestCluster cluster;
    return cluster;
  }

  bool available() const { return available_; }
  // True when PostgreSQL is not installed here (the only case a test may skip).
  bool absent() const { return absent_; }
  const std::string& why_not() const { return why_not_; }

  // libpq URI of database `name` (no TCP: the socket folder as host).
  std::string Uri(const std::string& name) const {
    return "postgresql:///" + name + "?host=" + socket_dir_ + "&port=" + port_ + "&user=postgres";
  }

  // A new empty database, its URI; "" (and `why` set) on failure.
  std::string NewDatabase(std::string* why) {
    static std::atomic<int> counter{0};
    const std::string name = "cage_t_" + std::to_string(::getpid()) + "_" + std::to_string(counter++);
    try {
      pqxx::connection c(Uri("postgres"));
      pqxx::nontransaction tx(c);
      tx.exec("CREATE DATABASE " + name);
    } catch (const std::exception& e) {
      *why = std::string("cannot create a test database: ") + e.what();
      return "";
    }
    return Uri(name);
  }

 private:
  PostgresTestCluster() {
    const std::string shared_state = std::string(CAGE_BINARY_DIR) + "/pg_test_cluster.state";
    std::string state = shared_state;
    bool start_failed = false;
    if (!std::filesystem::exists(state)) {  // not under ctest's fixture: a cluster of our own
      state = (std::filesystem::temp_directory_path() / ("cage_pg_state_" + std::to_string(::getpid()))).string();
      own_state_ = state;
      const std::string cmd = "bash '" + std::string(CAGE_SOURCE_DIR) + "/scripts/pg_test_cluster.sh' start '" + state + "'";
      start_failed = std::system(cmd.c_str()) != 0;  // the state file says why
    }
    std::ifstream in(state);
    std::string status;
    in >> status;
    if (status == "ok") {
      in >> socket_dir_ >> port_;
      available_ = !socket_dir_.empty() && !port_.empty();
      if (!available_) why_not_ = "the cluster's state file " + state + " is incomplete";
    } else {
      absent_ = status == "absent";
      std::getline(in, why_not_);
      if (why_not_.empty())
        why_not_ = start_failed ? "scripts/pg_test_cluster.sh start failed" : "no cluster state in " + state;
    }
  }
  ~PostgresTestCluster() {
    if (own_state_.empty()) return;
    const std::string cmd = "bash '" + std::string(CAGE_SOURCE_DIR) + "/scripts/pg_test_cluster.sh' stop '" + own_state_ + "'";
    if (std::system(cmd.c_str()) != 0) std::fprintf(stderr, "could not stop the test's PostgreSQL cluster\n");
  }

  bool available_ = false, absent_ = false;
  std::string why_not_, socket_dir_, port_, own_state_;
};

}  // namespace cage::testing

// Sets `uri` to a fresh database of the test cluster, or fails saying why there is none —
// skips only when PostgreSQL is not installed and CAGE_REQUIRE_DATA is not 1. For a TEST body
// or a fixture's SetUp.
#define CAGE_REQUIRE_POSTGRES(uri)                                                                          \
  do {                                                                                                      \
    auto& cage_pg_ = ::cage::testing::PostgresTestCluster::Get();                                           \
    std::string cage_pg_why_ = cage_pg_.why_not();                                                          \
    if (cage_pg_.available()) (uri) = cage_pg_.NewDatabase(&cage_pg_why_);                                 \
    if ((uri).empty()) {                                                                                    \
      if (!cage_pg_.absent())                                                                               \
        FAIL() << "PostgreSQL is installed but unusable: " << cage_pg_why_;                                 \
      else if (::cage::testing::DataRequired())                                                             \
        FAIL() << "PostgreSQL is required (CAGE_REQUIRE_DATA=1) but " << cage_pg_why_;                      \
      else                                                                                                  \
        GTEST_SKIP() << "PostgreSQL is not installed: " << cage_pg_why_ << " (bash scripts/deps.sh installs it)"; \
    }                                                                                                       \
  } while (0)
