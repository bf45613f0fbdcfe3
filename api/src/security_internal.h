// DDS Security internals shared by security.cc (checks, access table), security_pki.cc
// (`cage security init`) and secure_participant.cc (creating secured participants).
#pragma once

#include <dds/dds.h>

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "cage/api/security.h"
#include "dds_util.h"

namespace cage::api::internal {

// Cyclone 0.10.2's governance and permissions parser refuses domain ids above 230.
inline constexpr int kMaxSecureDomainId = 230;

// The layout of a `cage security init` folder (security.h, MakeDemoPki).
inline constexpr const char* kIdentityCaFile = "identity_ca.pem";
inline constexpr const char* kPermissionsCaFile = "permissions_ca.pem";
inline constexpr const char* kGovernanceXmlFile = "governance.xml";
inline constexpr const char* kGovernanceFile = "governance.p7s";
inline constexpr const char* kCaKeyFolder = "ca";
inline constexpr const char* kIdentityCaKeyFile = "identity_ca_key.pem";
inline constexpr const char* kPermissionsCaKeyFile = "permissions_ca_key.pem";
inline constexpr const char* kIdentityCertFile = "identity.pem";     // in <role>/
inline constexpr const char* kIdentityKeyFile = "identity_key.pem";  // in <role>/
inline constexpr const char* kPermissionsXmlFile = "permissions.xml";
inline constexpr const char* kPermissionsFile = "permissions.p7s";

// The six files of `role` in a `cage security init` folder (not checked).
SecurityOptions SecurityForRole(const std::string& dir, const std::string& role);

// "2027-12-15 20:00:00 UTC"; the permissions documents' "2027-12-15T20:00:00Z"; and its parser
// (CCYY-MM-DDThh:mm:ss[.fraction][Z|(+|-)hh:mm], no zone = UTC), nullopt when malformed.
std::string FormatUtc(std::chrono::system_clock::time_point t);
std::string FormatXmlDate(std::chrono::system_clock::time_point t);
std::optional<std::chrono::system_clock::time_point> ParseXmlDate(std::string_view s);

// The participant QoS carrying every dds.sec.* property: the Debian plugins by their short
// names (libddsc0debian's libddsc finds them) and the six files as file: URIs.
Qos SecurityQos(const SecurityOptions& security);

// This process's claim on a domain's security: the first participant of a domain sets it (its
// credentials, or none); a participant with other credentials is kFailedPrecondition, because
// Cyclone 0.10.2 would silently give it the first one's permissions. Released with the last
// participant holding it.
class DomainSecurityClaim;
StatusOr<std::shared_ptr<DomainSecurityClaim>> ClaimDomainSecurity(int domain, const SecurityOptions& security);

// dds_create_participant(domain, qos), keeping the lines Cyclone logs meanwhile in this thread
// (the security plugins' reasons for refusing) in *log; they still go to stderr too.
dds_entity_t CreateParticipantKeepingLog(int domain, const dds_qos_t* qos, std::string* log);
// The same for dds_create_domain(domain, xml).
dds_entity_t CreateDomainKeepingLog(int domain, const std::string& xml, std::string* log);

}  // namespace cage::api::internal
