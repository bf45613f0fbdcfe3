// DDS settings shared by the CAGE server and client: domain id and Cyclone DDS configuration.
//
// Closed machines and tests use the built-in loopback configuration (lo only, no multicast,
// unicast discovery to 127.0.0.1, shared memory off):
//
//   cage::api::DdsOptions dds{.domain = 101, .config_xml = cage::api::LoopbackConfigXml()};
//
// An empty `config_xml` leaves Cyclone DDS on its own configuration (CYCLONEDDS_URI or its
// defaults). Domain ids must be <= 232; processes in one domain talk to each other.
#pragma once

#include <string>

#include "cage/kg/status.h"

namespace cage::api {

inline constexpr int kDefaultDomain = 0;
inline constexpr int kMaxDomainId = 232;

struct DdsOptions {
  int domain = kDefaultDomain;
  // Cyclone DDS XML (<CycloneDDS>...</CycloneDDS>). Empty: Cyclone's own configuration.
  std::string config_xml;
};

// Loopback-only configuration (see /docs/service.md): interface lo, multicast off, peer
// 127.0.0.1, participant index auto (up to 32 participants per domain), shared memory off.
const std::string& LoopbackConfigXml();

// Resolves a --config argument: "loopback" (the built-in XML), "default" (Cyclone's own, i.e.
// empty), inline XML (starts with '<') or the path of an XML file (NotFound if unreadable).
StatusOr<std::string> ResolveConfigXml(const std::string& arg);

// kInvalidArgument unless 0 <= domain <= kMaxDomainId.
Status CheckDomainId(int domain);

}  // namespace cage::api
