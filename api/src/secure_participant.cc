// Creating secured participants: Cyclone's dds.sec.* QoS properties, the per-domain claim that
// keeps one process from mixing credentials in a domain, and Cyclone's log lines kept so that
// its refusal can be explained.
#include <cstdio>
#include <filesystem>
#include <map>
#include <mutex>

#include "security_internal.h"

namespace cage::api::internal {

namespace fs = std::filesystem;

Qos SecurityQos(const SecurityOptions& s) {
  Qos q(dds_create_qos());
  auto uri = [](const std::string& path) {
    std::error_code ec;
    const fs::path abs = fs::absolute(path, ec);
    return "file:" + (ec ? path : abs.string());
  };
  // The plugins by the short names Debian's libddsc resolves (libddsc0debian/); each library
  // with its init and finalize functions (Cyclone requires all three of each).
  const char* const plugins[][4] = {
      {"dds.sec.auth.library", "dds_security_auth", "init_authentication", "finalize_authentication"},
      {"dds.sec.access.library", "dds_security_ac", "init_access_control", "finalize_access_control"},
      {"dds.sec.crypto.library", "dds_security_crypto", "init_crypto", "finalize_crypto"}};
  for (const auto& p : plugins) {
    dds_qset_prop(q.get(), (std::string(p[0]) + ".path").c_str(), p[1]);
    dds_qset_prop(q.get(), (std::string(p[0]) + ".init").c_str(), p[2]);
    dds_qset_prop(q.get(), (std::string(p[0]) + ".finalize").c_str(), p[3]);
  }
  dds_qset_prop(q.get(), "dds.sec.auth.identity_ca", uri(s.identity_ca).c_str());
  dds_qset_prop(q.get(), "dds.sec.auth.identity_certificate", uri(s.identity_certificate).c_str());
  dds_qset_prop(q.get(), "dds.sec.auth.private_key", uri(s.private_key).c_str());
  dds_qset_prop(q.get(), "dds.sec.access.permissions_ca", uri(s.permissions_ca).c_str());
  dds_qset_prop(q.get(), "dds.sec.access.governance", uri(s.governance).c_str());
  dds_qset_prop(q.get(), "dds.sec.access.permissions", uri(s.permissions).c_str());
  return q;
}

// ---- One set of credentials per process and domain ------------------------------------------

class DomainSecurityClaim {
 public:
  explicit DomainSecurityClaim(SecurityOptions s) : security_(std::move(s)) {}
  const SecurityOptions& security() const { return security_; }

 private:
  SecurityOptions security_;
};

namespace {

// What makes two participants' credentials the same: the six files, by absolute path.
std::string Fingerprint(const SecurityOptions& s) {
  if (!s.enabled()) return "";
  std::string out;
  for (const std::string* f : {&s.identity_ca, &s.identity_certificate, &s.private_key, &s.permissions_ca,
                               &s.governance, &s.permissions}) {
    std::error_code ec;
    out += fs::weakly_canonical(*f, ec).string() + "\n";
  }
  return out;
}

std::string Describe(const SecurityOptions& s) {
  if (!s.enabled()) return "participants without DDS Security";
  return "secured participants of role '" + s.role + "' (permissions " + s.permissions + ")";
}

}  // namespace

StatusOr<std::shared_ptr<DomainSecurityClaim>> ClaimDomainSecurity(int domain, const SecurityOptions& security) {
  static std::mutex mu;
  static std::map<int, std::weak_ptr<DomainSecurityClaim>> claims;
  std::lock_guard<std::mutex> lock(mu);
  auto& slot = claims[domain];
  if (auto existing = slot.lock()) {
    if (Fingerprint(existing->security()) == Fingerprint(security)) return existing;
    return FailedPreconditionError(
        "DDS domain " + std::to_string(domain) + " already has " + Describe(existing->security()) +
        " in this process; " + Describe(security) +
        " cannot join it from the same process: Cyclone DDS 0.10.2 gives every secured participant of a process and "
        "domain the permissions of the first one (and refuses plain ones there). Run each role in a process of its own");
  }
  auto claim = std::make_shared<DomainSecurityClaim>(security);
  slot = claim;
  return claim;
}

// ---- Cyclone's log lines during participant creation ----------------------------------------

namespace {

thread_local std::string* tl_kept_log = nullptr;

void KeepingSink(void*, const dds_log_data_t* data) {
  // What Cyclone's default sink writes (header, message, its newline), to stderr as it would.
  std::fwrite(data->message - data->hdrsize, 1, data->hdrsize + data->size + 1, stderr);
  std::fflush(stderr);
  if (tl_kept_log != nullptr) {
    // One line per message: OpenSSL's reasons come on lines of their own.
    std::string line(data->message, data->size);
    for (char& c : line) c = (c == '\n' || c == '\r') ? ' ' : c;
    if (!tl_kept_log->empty()) tl_kept_log->append("; ");
    tl_kept_log->append(line);
  }
}

}  // namespace

namespace {

// Runs `create` with Cyclone's log lines kept in *log. The sink is process-wide: one creation
// at a time keeps it, and puts Cyclone's back after.
template <typename Create>
dds_entity_t KeepingLog(std::string* log, Create create) {
  static std::mutex mu;
  std::lock_guard<std::mutex> lock(mu);
  tl_kept_log = log;
  dds_set_log_sink(&KeepingSink, nullptr);
  const dds_entity_t handle = create();
  dds_set_log_sink(nullptr, nullptr);
  tl_kept_log = nullptr;
  return handle;
}

}  // namespace

dds_entity_t CreateParticipantKeepingLog(int domain, const dds_qos_t* qos, std::string* log) {
  return KeepingLog(log, [&] { return dds_create_participant(static_cast<dds_domainid_t>(domain), qos, nullptr); });
}

dds_entity_t CreateDomainKeepingLog(int domain, const std::string& xml, std::string* log) {
  return KeepingLog(log, [&] { return dds_create_domain(static_cast<dds_domainid_t>(domain), xml.c_str()); });
}

}  // namespace cage::api::internal
