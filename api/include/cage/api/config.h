// DDS settings shared by the CAGE server and client: domain id and Cyclone DDS configuration.
//
// Closed machines and tests use the built-in loopback configuration (lo only, no multicast,
// unicast discovery to 127.0.0.1, shared memory off):
//
//   cage::api::DdsOptions dds{.domain = 101, .config_xml = cage::api::LoopbackConfigXml()};
//
// An empty `config_xml` leaves Cyclone DDS on its own configuration (CYCLONEDDS_URI or its
// defaults). Domain ids must be <= 232; processes in one domain talk to each other.
//
// DDS Security (docs/security.md): fill `security` — usually with ResolveSecurity (security.h)
// from a folder made by `cage security init` and a role — and every participant is created with
// Cyclone's security properties; its files are checked first (CheckSecurity), so a
// misconfiguration is a typed error naming the file before anything is sent.
//
//   auto sec = cage::api::ResolveSecurity("pki", "robot");
//   cage::api::DdsOptions dds{.domain = 7, .config_xml = cage::api::LoopbackConfigXml(), .security = *sec};
#pragma once

#include <string>

#include "cage/kg/status.h"

namespace cage::api {

inline constexpr int kDefaultDomain = 0;
inline constexpr int kMaxDomainId = 232;

// The six documents of one secured participant (paths; Cyclone reads them as file: URIs). All
// empty: no DDS Security. Either all six or none (Cyclone refuses a partial set, and so does
// CheckSecurity).
struct SecurityOptions {
  std::string identity_ca;           // the identity CA's certificate (PEM): whom to trust
  std::string identity_certificate;  // this participant's certificate (PEM), signed by it
  std::string private_key;           // its private key (PEM, not encrypted)
  std::string permissions_ca;        // the permissions CA's certificate (PEM)
  std::string governance;            // the domain's governance document, S/MIME-signed (.p7s)
  std::string permissions;           // this participant's permissions, S/MIME-signed (.p7s)
  std::string role;                  // a label for messages ("robot"); not sent anywhere

  // True when any file is set (then all must be: CheckSecurity says which is missing).
  bool enabled() const;
};

struct DdsOptions {
  int domain = kDefaultDomain;
  // Cyclone DDS XML (<CycloneDDS>...</CycloneDDS>). Empty: Cyclone's own configuration.
  std::string config_xml;
  // DDS Security for this process's participants (none by default).
  SecurityOptions security;
};

// How many processes of this machine may be in one DDS domain at a time under the loopback
// configuration (each process takes one participant slot per domain, whatever number of
// participants it creates there): CAGE_DDS_MAX_PARTICIPANTS when set, else 32. At most
// kMaxParticipantsLimit: beyond it Cyclone's ports would run into the next domain's.
inline constexpr int kDefaultMaxParticipants = 32;
inline constexpr int kMaxParticipantsLimit = 120;
// kInvalidArgument unless 2 <= n <= kMaxParticipantsLimit.
Status CheckMaxParticipants(int n);
// `max_participants` <= 0: the default above (the environment variable, else 32).
StatusOr<int> ResolveMaxParticipants(int max_participants);

// Loopback-only configuration (see /docs/service.md): interface lo, multicast off, peer
// 127.0.0.1, participant index auto (up to `max_participants` processes per domain, see
// above; <= 0 or out of range: the default), shared memory off.
std::string LoopbackConfigXml(int max_participants = 0);

// Resolves a --config argument: "loopback" (the built-in XML with `max_participants` slots,
// <= 0: the default), "default" (Cyclone's own, i.e. empty), inline XML (starts with '<') or
// the path of an XML file (NotFound if unreadable). The limit applies to "loopback" only: any
// other configuration sets Discovery/MaxAutoParticipantIndex itself.
StatusOr<std::string> ResolveConfigXml(const std::string& arg, int max_participants = 0);

// kInvalidArgument unless 0 <= domain <= kMaxDomainId.
Status CheckDomainId(int domain);

}  // namespace cage::api
