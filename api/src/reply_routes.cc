#include "reply_routes.h"

#include <spdlog/spdlog.h>

#include <cinttypes>
#include <cstdio>
#include <cstring>

#include "cage.h"
#include "dds_util.h"

namespace cage::api::internal {

namespace {
constexpr const char* kReplyPartitionPrefix = "cage-reply-";

std::string GuidBytes(const dds_guid_t& g) { return std::string(reinterpret_cast<const char*>(g.v), sizeof g.v); }

}  // namespace

std::string ReplyPartition(const std::string& role, uint64_t client) {
  char id[20];
  std::snprintf(id, sizeof id, "%016" PRIx64, client);
  return kReplyPartitionPrefix + (role.empty() ? std::string("any") : role) + "." + id;
}

std::string ReplyPartitionPattern(const std::string& role) { return kReplyPartitionPrefix + role + ".*"; }

uint64_t ClientOfReplyPartition(const std::string& p) {
  const size_t dot = p.rfind('.');
  if (p.rfind(kReplyPartitionPrefix, 0) != 0 || dot == std::string::npos || p.size() - dot - 1 != 16) return 0;
  uint64_t id = 0;
  for (size_t i = dot + 1; i < p.size(); ++i) {
    const char c = p[i];
    const int v = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
    if (v < 0) return 0;
    id = id << 4 | static_cast<uint64_t>(v);
  }
  return id;
}

StatusOr<std::unique_ptr<ReplyRoutes>> ReplyRoutes::Start(dds_entity_t participant,
                                                          std::array<dds_entity_t, kReplyServices> reply_topics,
                                                          std::array<dds_entity_t, kReplyServices> fallback,
                                                          Options options) {
  std::unique_ptr<ReplyRoutes> r(new ReplyRoutes(participant, std::move(options)));
  r->topics_ = reply_topics;
  r->fallback_ = fallback;
  r->builtin_ = dds_create_reader(participant, DDS_BUILTIN_TOPIC_DCPSSUBSCRIPTION, nullptr, nullptr);
  if (r->builtin_ < 0) return DdsError("dds_create_reader DCPSSubscription", r->builtin_);
  r->waitset_ = dds_create_waitset(participant);
  if (r->waitset_ < 0) return DdsError("dds_create_waitset", r->waitset_);
  r->guard_ = dds_create_guardcondition(participant);
  if (r->guard_ < 0) return DdsError("dds_create_guardcondition", r->guard_);
  if (const dds_return_t rc = dds_waitset_attach(r->waitset_, r->guard_, 0); rc < 0) {
    return DdsError("dds_waitset_attach", rc);
  }
  CAGE_RETURN_IF_ERROR(AttachReadCondition(r->waitset_, r->builtin_, 1));
  r->Discover();  // the readers already known
  r->thread_ = std::thread([p = r.get()] { p->Run(); });
  return r;
}

ReplyRoutes::~ReplyRoutes() {
  if (thread_.joinable()) {
    stop_ = true;
    dds_set_guardcondition(guard_, true);
    thread_.join();
  }
}

void ReplyRoutes::AddService(ReplyService s, dds_entity_t reply_topic, dds_entity_t fallback) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    topics_[static_cast<int>(s)] = reply_topic;
    fallback_[static_cast<int>(s)] = fallback;
  }
  dds_set_guardcondition(guard_, true);  // read the readers already seen again
}

void ReplyRoutes::Run() {
  while (!stop_) {
    if (dds_waitset_wait(waitset_, nullptr, 0, DDS_INFINITY) < 0) return;
    bool triggered = false;
    dds_take_guardcondition(guard_, &triggered);  // AddService's or the destructor's
    if (stop_) return;
    Discover();
  }
}

void ReplyRoutes::Discover() {
  constexpr int kBatch = 32;
  while (true) {
    void* samples[kBatch] = {nullptr};
    dds_sample_info_t infos[kBatch];
    const dds_return_t n = dds_take(builtin_, samples, infos, kBatch, kBatch);
    if (n <= 0) return;
    std::lock_guard<std::mutex> lock(mu_);
    for (int i = 0; i < n; ++i) {
      const auto* e = static_cast<const dds_builtintopic_endpoint_t*>(samples[i]);
      const std::string guid = GuidBytes(e->key);
      if (infos[i].instance_state != DDS_IST_ALIVE) {  // the reader is gone: so is its route
        auto it = by_reader_.find(guid);
        if (it == by_reader_.end()) continue;
        auto route = routes_.find(it->second);
        if (route != routes_.end()) {
          if (route->second.in_lru) lru_[it->second.service].erase(route->second.lru);
          bytes_ -= route->second.bytes;
          if (route->second.publisher > 0) dds_delete(route->second.publisher);
          routes_.erase(route);
        }
        by_reader_.erase(it);
        continue;
      }
      if (!infos[i].valid_data || e->topic_name == nullptr || e->qos == nullptr) continue;
      int service = -1;
      for (size_t s = 0; s < kReplyServices; ++s) {
        if (topics_[s] <= 0) continue;
        char name[128] = "";
        if (dds_get_name(topics_[s], name, sizeof name) >= 0 && std::strcmp(name, e->topic_name) == 0) {
          service = static_cast<int>(s);
        }
      }
      if (service < 0) continue;
      uint32_t np = 0;
      char** ps = nullptr;
      if (!dds_qget_partition(e->qos, &np, &ps)) continue;
      const std::string partition = np == 1 && ps[0] ? ps[0] : "";
      for (uint32_t k = 0; k < np; ++k) dds_free(ps[k]);
      dds_free(ps);
      const uint64_t client = ClientOfReplyPartition(partition);
      if (client == 0) continue;
      const Key key{client, service};
      by_reader_[guid] = key;
      Route& route = routes_[key];
      if (route.writer > 0 && route.partition == partition) continue;
      route.partition = partition;
      MakeRoute(static_cast<ReplyService>(service), client, partition);
    }
    // Bounded: far more readers than routes (a flood of them) forgets the oldest-known.
    while (routes_.size() > 4 * options_.max_routes) {
      auto victim = routes_.begin();
      if (victim->second.in_lru) lru_[victim->first.service].erase(victim->second.lru);
      bytes_ -= victim->second.bytes;
      if (victim->second.publisher > 0) dds_delete(victim->second.publisher);
      routes_.erase(victim);
    }
    dds_return_loan(builtin_, samples, n);
    if (n < kBatch) return;
  }
}

dds_entity_t ReplyRoutes::MakeRoute(ReplyService s, uint64_t client, const std::string& partition) {
  Route& route = routes_[Key{client, static_cast<int>(s)}];
  auto qos = Qos(dds_create_qos());
  const char* names[] = {partition.c_str()};
  dds_qset_partition(qos.get(), 1, names);
  const dds_entity_t publisher = dds_create_publisher(participant_, qos.get(), nullptr);
  if (publisher < 0) {
    spdlog::warn("{}: no reply route to partition {}: dds_create_publisher: {}", options_.name, partition,
                 dds_strretcode(publisher));
    return 0;
  }
  // KEEP_LAST 1: a client has one call in flight per service, and a writer keeps about one
  // serialised reply per instance (depth) — the budget counts one.
  auto wqos = ServiceQos(1);
  const dds_entity_t writer = dds_create_writer(publisher, topics_[static_cast<int>(s)], wqos.get(), nullptr);
  if (writer < 0) {
    // E.g. a role whose partition this server's permissions do not cover: that client's
    // replies go to the default partition, which under DDS Security no caller reads.
    spdlog::warn("{}: no reply route to partition {}: dds_create_writer: {}", options_.name, partition,
                 dds_strretcode(writer));
    dds_delete(publisher);
    return 0;
  }
  route.publisher = publisher;
  route.writer = writer;
  auto& lru = lru_[static_cast<int>(s)];
  lru.push_front(Key{client, static_cast<int>(s)});
  route.lru = lru.begin();
  route.in_lru = true;
  ++counters_.routes_made;
  Evict(static_cast<int>(s), &route);  // max_routes holds for routes made at discovery too
  return writer;
}

void ReplyRoutes::Evict(int s, const void* keep) {
  auto& lru = lru_[s];
  size_t routes = 0;
  for (const auto& l : lru_) routes += l.size();
  while ((bytes_ > options_.byte_budget || routes > options_.max_routes) && lru.size() > 1) {
    const Key victim = lru.back();
    auto it = routes_.find(victim);
    if (it != routes_.end() && &it->second == keep) {
      lru.splice(lru.begin(), lru, std::prev(lru.end()));  // the one being written: kept
      continue;
    }
    lru.pop_back();
    --routes;
    if (it == routes_.end()) continue;
    it->second.in_lru = false;
    bytes_ -= it->second.bytes;
    it->second.bytes = 0;
    if (it->second.publisher > 0) dds_delete(it->second.publisher);  // its writer too
    it->second.publisher = it->second.writer = 0;
    ++counters_.routes_evicted;
  }
}

void ReplyRoutes::RenewFallback(int s) {
  const dds_entity_t topic = topics_[s];
  auto qos = ServiceQos(1);
  const dds_entity_t fresh = dds_create_writer(participant_, topic, qos.get(), nullptr);
  if (fresh < 0) {
    spdlog::warn("{}: renewing the default-partition reply writer: {}", options_.name, dds_strretcode(fresh));
    return;
  }
  dds_delete(fallback_[s]);
  fallback_[s] = fresh;
  bytes_ -= slot_bytes_[s];
  slot_bytes_[s] = 0;
  slots_[s].clear();
  ++counters_.fallback_renewals;
}

dds_entity_t ReplyRoutes::WriterFor(ReplyService s, uint64_t client, uint16_t slot, size_t bytes, bool* routed) {
  std::lock_guard<std::mutex> lock(mu_);
  const int service = static_cast<int>(s);
  auto it = routes_.find(Key{client, service});
  if (it != routes_.end()) {
    Route& route = it->second;
    dds_entity_t writer = route.writer;
    if (writer <= 0) writer = MakeRoute(s, client, route.partition);  // evicted before: made again
    if (writer > 0) {
      auto& lru = lru_[service];
      if (route.in_lru) lru.splice(lru.begin(), lru, route.lru);
      bytes_ = bytes_ - route.bytes + bytes;
      route.bytes = bytes;
      Evict(service, &route);
      *routed = true;
      return writer;
    }
  }
  *routed = false;
  size_t& held = slots_[service][slot];
  bytes_ = bytes_ - held + bytes;
  slot_bytes_[service] = slot_bytes_[service] - held + bytes;
  held = bytes;
  // Beyond the budget, this service's default-partition writer starts afresh (only this
  // service's thread writes it, so no write is under way on it).
  if (bytes_ > options_.byte_budget && slots_[service].size() > 1) {
    RenewFallback(service);
    slots_[service][slot] = bytes;
    bytes_ += bytes;
    slot_bytes_[service] = bytes;
  }
  return fallback_[service];
}

dds_entity_t ReplyRoutes::Fallback(ReplyService s) const {
  std::lock_guard<std::mutex> lock(mu_);
  return fallback_[static_cast<int>(s)];
}

bool ReplyRoutes::Known(ReplyService s, uint64_t client) const {
  std::lock_guard<std::mutex> lock(mu_);
  return routes_.count(Key{client, static_cast<int>(s)}) > 0;
}

ReplyRouteStats ReplyRoutes::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  ReplyRouteStats s = counters_;
  for (const auto& l : lru_) s.routes += l.size();
  for (const auto& m : slots_) s.slots += m.size();
  s.bytes = bytes_;
  return s;
}

}  // namespace cage::api::internal
