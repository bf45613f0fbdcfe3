#include "dds_util.h"

#include "security_internal.h"

#include <map>
#include <mutex>
#include <string>

namespace cage::api::internal {

Status DdsError(const std::string& what, dds_return_t rc) {
  if (rc == DDS_RETCODE_NOT_ALLOWED_BY_SECURITY) {
    return PermissionDeniedError(what + ": not allowed by this participant's DDS Security permissions");
  }
  return UnavailableError(what + ": " + dds_strretcode(rc));
}

class DomainRef {
 public:
  DomainRef(dds_entity_t domain) : domain_(domain) {}
  ~DomainRef() {
    if (domain_ > 0) dds_delete(domain_);
  }

 private:
  dds_entity_t domain_;
};

namespace {

std::mutex& RegistryMutex() {
  static std::mutex m;
  return m;
}
std::map<int, std::weak_ptr<DomainRef>>& Registry() {
  static std::map<int, std::weak_ptr<DomainRef>> r;
  return r;
}

// The error of a failed dds_create_domain / dds_create_participant, with what Cyclone logged
// (its return code says only "Error", its log says why, e.g. "Failed to find a free
// participant index for domain 148"); kResourceExhausted when every participant slot of the
// domain is taken on this machine.
Status CreationError(const std::string& what, int domain, dds_return_t rc, const std::string& log) {
  if (log.find("free participant index") != std::string::npos) {
    return ResourceExhaustedError(
        what + ": no free DDS participant slot for domain " + std::to_string(domain) +
        " on this machine (" + log + "): each process in a domain takes one, up to MaxAutoParticipantIndex; "
        "with the loopback configuration raise it with --max-participants N or CAGE_DDS_MAX_PARTICIPANTS=N (2-" +
        std::to_string(kMaxParticipantsLimit) + ", the same on every process of the domain)");
  }
  return UnavailableError(what + ": " + dds_strretcode(rc) + (log.empty() ? "" : " (" + log + ")"));
}

// Cyclone allows one configuration per domain and process: the first participant's wins.
StatusOr<std::shared_ptr<DomainRef>> AcquireDomain(int id, const std::string& xml) {
  std::lock_guard<std::mutex> lock(RegistryMutex());
  auto& slot = Registry()[id];
  if (auto existing = slot.lock()) return existing;
  std::string log;
  const dds_entity_t domain = CreateDomainKeepingLog(id, xml, &log);
  if (domain == DDS_RETCODE_PRECONDITION_NOT_MET) {
    // Already created implicitly in this process (by a participant without XML): reuse it.
    auto ref = std::make_shared<DomainRef>(0);
    slot = ref;
    return ref;
  }
  if (domain < 0) return CreationError("dds_create_domain(" + std::to_string(id) + ")", id, domain, log);
  auto ref = std::make_shared<DomainRef>(domain);
  slot = ref;
  return ref;
}

}  // namespace

StatusOr<Participant> Participant::Create(const DdsOptions& options) {
  CAGE_RETURN_IF_ERROR(CheckDomainId(options.domain));
  const SecurityOptions& security = options.security;
  Participant p;
  Qos qos;
  if (security.enabled()) {
    // Every check the plugins make, explained, before anything is created or sent.
    CAGE_RETURN_IF_ERROR(CheckSecurity(security, options.domain).status());
    qos = SecurityQos(security);
  }
  CAGE_ASSIGN_OR_RETURN(p.security_, ClaimDomainSecurity(options.domain, security));
  if (!options.config_xml.empty()) {
    CAGE_ASSIGN_OR_RETURN(p.domain_, AcquireDomain(options.domain, options.config_xml));
  }
  std::string log;
  const dds_entity_t handle = CreateParticipantKeepingLog(options.domain, qos.get(), &log);
  if (handle < 0 && security.enabled()) {
    return PermissionDeniedError("DDS Security refused the participant of role '" + security.role + "' on domain " +
                                 std::to_string(options.domain) + " (" + dds_strretcode(handle) + "): " +
                                 (log.empty() ? std::string("Cyclone logged no reason") : log) +
                                 " [identity certificate " + security.identity_certificate + ", permissions " +
                                 security.permissions + ", governance " + security.governance + "]");
  }
  if (handle < 0) return CreationError("dds_create_participant", options.domain, handle, log);
  p.participant_ = Entity(handle);
  return p;
}

StatusOr<ServiceTopics> CreateServiceTopics(dds_entity_t participant, const dds_topic_descriptor_t* request_desc,
                                            const char* request_name, const dds_topic_descriptor_t* reply_desc,
                                            const char* reply_name) {
  ServiceTopics t;
  t.request = dds_create_topic(participant, request_desc, request_name, nullptr, nullptr);
  if (t.request < 0) return DdsError(std::string("dds_create_topic ") + request_name, t.request);
  t.reply = dds_create_topic(participant, reply_desc, reply_name, nullptr, nullptr);
  if (t.reply < 0) return DdsError(std::string("dds_create_topic ") + reply_name, t.reply);
  return t;
}

StatusOr<dds_entity_t> CreateServiceReader(dds_entity_t participant, dds_entity_t topic, const char* name, int depth) {
  auto qos = ServiceQos(depth);
  const dds_entity_t reader = dds_create_reader(participant, topic, qos.get(), nullptr);
  if (reader < 0) return DdsError(std::string("dds_create_reader ") + name, reader);
  return reader;
}

StatusOr<dds_entity_t> CreateServiceWriter(dds_entity_t participant, dds_entity_t topic, const char* name, int depth) {
  auto qos = ServiceQos(depth);
  const dds_entity_t writer = dds_create_writer(participant, topic, qos.get(), nullptr);
  if (writer < 0) return DdsError(std::string("dds_create_writer ") + name, writer);
  return writer;
}

Status AttachReadCondition(dds_entity_t waitset, dds_entity_t reader, dds_attach_t attach) {
  const dds_entity_t cond = dds_create_readcondition(reader, DDS_ANY_STATE);
  if (cond < 0) return DdsError("dds_create_readcondition", cond);
  const dds_return_t rc = dds_waitset_attach(waitset, cond, attach);
  if (rc < 0) return DdsError("dds_waitset_attach", rc);
  return Status::Ok();
}

Qos ServiceQos(int depth) {
  Qos q(dds_create_qos());
  dds_qset_reliability(q.get(), DDS_RELIABILITY_RELIABLE, DDS_SECS(1));
  dds_qset_durability(q.get(), DDS_DURABILITY_VOLATILE);
  dds_qset_history(q.get(), DDS_HISTORY_KEEP_LAST, depth);
  dds_qset_liveliness(q.get(), DDS_LIVELINESS_AUTOMATIC, DDS_MSECS(500));
  return q;
}

}  // namespace cage::api::internal
