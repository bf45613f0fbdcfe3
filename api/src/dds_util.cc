#include "dds_util.h"

#include <map>
#include <mutex>

namespace cage::api::internal {

Status DdsError(const std::string& what, dds_return_t rc) {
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

// Cyclone allows one configuration per domain and process: the first participant's wins.
StatusOr<std::shared_ptr<DomainRef>> AcquireDomain(int id, const std::string& xml) {
  std::lock_guard<std::mutex> lock(RegistryMutex());
  auto& slot = Registry()[id];
  if (auto existing = slot.lock()) return existing;
  const dds_entity_t domain = dds_create_domain(static_cast<dds_domainid_t>(id), xml.c_str());
  if (domain == DDS_RETCODE_PRECONDITION_NOT_MET) {
    // Already created implicitly in this process (by a participant without XML): reuse it.
    auto ref = std::make_shared<DomainRef>(0);
    slot = ref;
    return ref;
  }
  if (domain < 0) return DdsError("dds_create_domain(" + std::to_string(id) + ")", domain);
  auto ref = std::make_shared<DomainRef>(domain);
  slot = ref;
  return ref;
}

}  // namespace

StatusOr<Participant> Participant::Create(const DdsOptions& options) {
  CAGE_RETURN_IF_ERROR(CheckDomainId(options.domain));
  Participant p;
  if (!options.config_xml.empty()) {
    CAGE_ASSIGN_OR_RETURN(p.domain_, AcquireDomain(options.domain, options.config_xml));
  }
  const dds_entity_t handle =
      dds_create_participant(static_cast<dds_domainid_t>(options.domain), nullptr, nullptr);
  if (handle < 0) return DdsError("dds_create_participant", handle);
  p.participant_ = Entity(handle);
  return p;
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
