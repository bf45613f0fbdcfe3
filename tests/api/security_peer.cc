// security_peer — the other processes of tests/api/security_test.cc (Cyclone DDS 0.10.2 holds one
// set of permissions per process and domain, so every role of a test runs in a process of its
// own, started by the test from this binary):
//
//   security_peer serve --domain D [--security DIR|PROFILE --role R] [--forge]
//       A Server on the test FakeBackend (with --forge every reply's grasp ids start "FORGED").
//       Prints "ready" or "error <status>" (exit 3), serves until its standard input closes,
//       then prints the server's stats as JSON.
//   security_peer probe --domain D --seconds S [--security ... --role R] [--client-id N]
//       An eavesdropper: readers on every CAGE topic and on the discovery topics, a writer on
//       every request topic sending a rank request every 50 ms. Prints one JSON line: the
//       participants and CAGE endpoints it discovered, the samples it received per topic, the
//       samples it wrote per topic, the topics it was not allowed to read or write.
//       It also uses the teach service's topic names (cage_rq_teach, cage_rr_teach), with the
//       rank request's type: access control decides by topic name, so what a role may do on
//       them is checked without a teach client (the permissions grant teach to operators).
#include <dds/dds.h>
#include <spdlog/spdlog.h>
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "cage/api/security.h"
#include "cage/api/service.h"
#include "dds_util.h"
#include "test_util.h"
#include "wire.h"

namespace cage::api {
namespace {

struct Args {
  std::string mode, security, role;
  int domain = -1;
  double seconds = 3;
  bool forge = false;
  uint64_t client_id = 0x0bad;  // probe: the client id of its requests
};

bool Parse(int argc, char** argv, Args* a) {
  if (argc < 2) return false;
  a->mode = argv[1];
  for (int i = 2; i < argc; ++i) {
    const std::string k = argv[i];
    auto value = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (k == "--domain") a->domain = std::atoi(value().c_str());
    else if (k == "--security") a->security = value();
    else if (k == "--role") a->role = value();
    else if (k == "--seconds") a->seconds = std::atof(value().c_str());
    else if (k == "--forge") a->forge = true;
    else if (k == "--client-id") a->client_id = std::strtoull(value().c_str(), nullptr, 0);
    else return false;
  }
  return a->domain >= 0 && (a->mode == "serve" || a->mode == "probe");
}

StatusOr<DdsOptions> Options(const Args& a) {
  DdsOptions dds = testing::Loopback(a.domain);
  if (!a.security.empty()) {
    CAGE_ASSIGN_OR_RETURN(dds.security, ResolveSecurity(a.security, a.role));
  }
  return dds;
}

// Answers like the FakeBackend, but every grasp id it returns is marked: a client that ever
// sees "FORGED" believed this process.
class ForgingBackend : public testing::FakeBackend {
 public:
  StatusOr<embeddings::RankReply> Rank(const embeddings::ValidRankRequest& r) const override {
    CAGE_ASSIGN_OR_RETURN(embeddings::RankReply reply, FakeBackend::Rank(r));
    for (auto& g : reply.grasps) {
      g.id = "FORGED-" + g.id;
      g.p_suitable = 0.999;
    }
    return reply;
  }
};

int Serve(const Args& a) {
  auto dds = Options(a);
  if (!dds.ok()) {
    std::printf("error %s\n", dds.status().ToString().c_str());
    return 3;
  }
  testing::FakeBackend honest;
  ForgingBackend forging;
  const ServiceBackend& backend = a.forge ? static_cast<const ServiceBackend&>(forging) : honest;
  auto server = Server::Start(backend, {.dds = *dds, .name = a.forge ? "forging peer" : "peer server"});
  if (!server.ok()) {
    std::printf("error %s\n", server.status().ToString().c_str());
    std::fflush(stdout);
    return 3;
  }
  std::printf("ready\n");
  std::fflush(stdout);
  char c;
  while (read(STDIN_FILENO, &c, 1) > 0) {
  }
  const ServerStats s = (*server)->stats();
  (*server)->Stop();
  std::printf("%s\n", nlohmann::json{{"rank_requests", s.rank_requests},
                                     {"explain_requests", s.explain_requests},
                                     {"query_requests", s.query_requests},
                                     {"clients", s.clients_seen}}
                          .dump()
                          .c_str());
  return 0;
}

// The teach service's topics (the naming rule of dds_util.h).
const std::string kTeachRequestTopicName = std::string(internal::kRequestTopicPrefix) + "teach";
const std::string kTeachReplyTopicName = std::string(internal::kReplyTopicPrefix) + "teach";
const char* const kTeachRequestTopic = kTeachRequestTopicName.c_str();
const char* const kTeachReplyTopic = kTeachReplyTopicName.c_str();

struct ProbeTopic {
  const char* name;
  const dds_topic_descriptor_t* desc;
  bool request;
};

int Probe(const Args& a) {
  auto dds = Options(a);
  if (!dds.ok()) {
    std::printf("error %s\n", dds.status().ToString().c_str());
    return 3;
  }
  auto participant = internal::Participant::Create(*dds);
  if (!participant.ok()) {
    std::printf("error %s\n", participant.status().ToString().c_str());
    return 3;
  }
  const dds_entity_t p = participant->get();
  dds_guid_t own{};
  dds_get_guid(p, &own);

  const ProbeTopic topics[] = {
      {internal::kRankRequestTopic, &cage_idl_RankRequest_desc, true},
      {internal::kRankReplyTopic, &cage_idl_RankReply_desc, false},
      {internal::kExplainRequestTopic, &cage_idl_ExplainRequest_desc, true},
      {internal::kExplainReplyTopic, &cage_idl_ExplainReply_desc, false},
      {internal::kQueryRequestTopic, &cage_idl_GraphQueryRequest_desc, true},
      {internal::kQueryReplyTopic, &cage_idl_GraphQueryReply_desc, false},
      {kTeachRequestTopic, &cage_idl_RankRequest_desc, true},
      {kTeachReplyTopic, &cage_idl_RankReply_desc, false},
  };
  nlohmann::json denied = nlohmann::json::array();
  std::map<std::string, dds_entity_t> readers;
  std::map<std::string, dds_entity_t> rank_writers;  // the request topics of the rank type
  std::map<std::string, int> written;
  for (const ProbeTopic& t : topics) {
    const dds_entity_t topic = dds_create_topic(p, t.desc, t.name, nullptr, nullptr);
    if (topic < 0) {
      denied.push_back(std::string("topic ") + t.name + ": " + dds_strretcode(topic));
      continue;
    }
    auto reader = internal::CreateServiceReader(p, topic, t.name, internal::kRequestDepth);
    if (reader.ok()) readers[t.name] = *reader;
    else denied.push_back(std::string("read ") + t.name);
    if (t.request) {
      auto writer = internal::CreateServiceWriter(p, topic, t.name, internal::kRequestDepth);
      if (!writer.ok()) denied.push_back(std::string("write ") + t.name);
      else if (t.desc == &cage_idl_RankRequest_desc) rank_writers[t.name] = *writer;
    }
  }
  const dds_entity_t participants = dds_create_reader(p, DDS_BUILTIN_TOPIC_DCPSPARTICIPANT, nullptr, nullptr);
  const dds_entity_t publications = dds_create_reader(p, DDS_BUILTIN_TOPIC_DCPSPUBLICATION, nullptr, nullptr);
  const dds_entity_t subscriptions = dds_create_reader(p, DDS_BUILTIN_TOPIC_DCPSSUBSCRIPTION, nullptr, nullptr);

  std::set<std::string> others, endpoints;
  std::map<std::string, int> samples;
  std::set<dds_instance_handle_t> own_writers;
  for (const auto& [name, writer] : rank_writers) {
    dds_instance_handle_t h = 0;
    if (dds_get_instance_handle(writer, &h) == DDS_RETCODE_OK) own_writers.insert(h);
  }
  const embeddings::RankRequest request = testing::MugRequest(3);
  internal::RankBodyWire body(request);
  auto guid_text = [](const dds_guid_t& g) { return std::string(reinterpret_cast<const char*>(g.v), sizeof g.v); };
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(a.seconds);
  while (std::chrono::steady_clock::now() < end) {
    for (const auto& [name, writer] : rank_writers) {
      cage_idl_RankRequest rq{};
      rq.client = a.client_id;
      rq.request_id = static_cast<uint64_t>(++written[name]);
      rq.body = body.body();
      if (dds_write(writer, &rq) != DDS_RETCODE_OK) --written[name];
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    for (auto& [name, reader] : readers) {
      void* buf[16] = {nullptr};
      dds_sample_info_t info[16];
      int n;
      while ((n = dds_take(reader, buf, info, 16, 16)) > 0) {
        // Its own requests (local delivery to its own reader) do not count.
        for (int i = 0; i < n; ++i) samples[name] += info[i].valid_data && own_writers.count(info[i].publication_handle) == 0 ? 1 : 0;
        dds_return_loan(reader, buf, n);
      }
    }
    {
      void* buf[16] = {nullptr};
      dds_sample_info_t info[16];
      const int n = dds_read(participants, buf, info, 16, 16);
      for (int i = 0; i < n; ++i) {
        const auto* s = static_cast<const dds_builtintopic_participant_t*>(buf[i]);
        if (info[i].valid_data && guid_text(s->key) != guid_text(own)) others.insert(guid_text(s->key));
      }
      if (n > 0) dds_return_loan(participants, buf, n);
    }
    for (dds_entity_t builtin : {publications, subscriptions}) {
      void* buf[64] = {nullptr};
      dds_sample_info_t info[64];
      const int n = dds_read(builtin, buf, info, 64, 64);
      for (int i = 0; i < n; ++i) {
        const auto* e = static_cast<const dds_builtintopic_endpoint_t*>(buf[i]);
        if (info[i].valid_data && guid_text(e->participant_key) != guid_text(own) && e->topic_name != nullptr &&
            std::strncmp(e->topic_name, "cage_", 5) == 0) {
          endpoints.insert(guid_text(e->key));
        }
      }
      if (n > 0) dds_return_loan(builtin, buf, n);
    }
  }
  int total = 0;
  nlohmann::json per_topic = nlohmann::json::object();
  for (const auto& [name, n] : samples) {
    per_topic[name] = n;
    total += n;
  }
  std::printf("%s\n", nlohmann::json{{"participants", others.size()},
                                     {"cage_endpoints", endpoints.size()},
                                     {"samples", per_topic},
                                     {"samples_total", total},
                                     {"requests_written", written[internal::kRankRequestTopic]},
                                     {"written", written},
                                     {"denied", denied}}
                          .dump()
                          .c_str());
  return 0;
}

}  // namespace
}  // namespace cage::api

int main(int argc, char** argv) {
  signal(SIGPIPE, SIG_IGN);
  spdlog::set_level(spdlog::level::warn);  // standard output is the test's channel
  cage::api::Args args;
  if (!cage::api::Parse(argc, argv, &args)) {
    std::fprintf(stderr, "usage: security_peer serve|probe --domain D [--security PATH --role R] [--forge] [--seconds S]\n");
    return 2;
  }
  return args.mode == "serve" ? cage::api::Serve(args) : cage::api::Probe(args);
}
