// DDS Security for the CAGE service: who may join a domain, which role may write and read which
// topic, and encryption — OMG DDS Security 1.1 as implemented by Cyclone DDS's built-in plugins
// (Debian ships them in libddsc0debian: libdds_security_auth, _ac, _crypto). CAGE writes no
// cryptography of its own: it makes the documents (with the `openssl` command), checks them
// before use (with OpenSSL's library, the checks the plugins make) and hands them to Cyclone.
//
//   // once, as the administrator: a demo PKI (docs/security.md says how to make real ones)
//   auto made = cage::api::MakeDemoPki({.dir = "pki"});          // `cage security init pki`
//   std::printf("%s", made->ToString().c_str());
//
//   // in every program: the files of its role
//   auto sec = cage::api::ResolveSecurity("pki", "robot");       // --security pki --role robot
//   if (!sec.ok()) ...;                                           // kNotFound: no such role / file
//   auto client = cage::api::Client::Connect(
//       {.dds = {.domain = 7, .config_xml = cage::api::LoopbackConfigXml(), .security = *sec}});
//   switch (client.status().code()) {
//     case cage::StatusCode::kPermissionDenied:  // a file does not verify: wrong CA, expired or
//                                                // not yet valid, subject mismatch, tampered
//     case cage::StatusCode::kNotFound:          // a file is missing
//     case cage::StatusCode::kParseError:        // a file is not PEM / S/MIME / XML
//     case cage::StatusCode::kFailedPrecondition:// another role already secured this domain in
//     ...                                        //   this process (see below)
//   }
//
// What a secured domain guarantees (the governance document MakeDemoPki writes; threat model in
// docs/security.md): participants without credentials from the identity CA are not matched at
// all (they discover no CAGE endpoint and receive nothing); discovery, liveliness and the CAGE
// topics' data are encrypted; a role writes and reads only the topics its permissions grant —
// a client that may not teach cannot create the teach writer (Client::Teach: kPermissionDenied).
//
// Cyclone DDS 0.10.2 limits (read from its sources; docs/security.md):
//  - Secured domains are 0..230 (its document parser refuses larger ids).
//  - One process and domain hold ONE set of permissions: every secured participant gets the
//    first one's. The participants CAGE creates therefore refuse (kFailedPrecondition) to mix
//    credentials — or secured and plain participants — in one domain of one process: a server
//    and a client with different roles need processes of their own (cage demo forks).
//
// Thread safety: every function here is safe to call from any thread.
#pragma once

#include <chrono>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "cage/api/config.h"
#include "cage/kg/status.h"

namespace cage::api {

// ---- Roles and topics -------------------------------------------------------------------------

// The roles of the demo PKI.
inline constexpr const char* kServerRole = "server";      // answers every service
inline constexpr const char* kRobotRole = "robot";        // rank, explain, graph query
inline constexpr const char* kOperatorRole = "operator";  // the robot's rights, and teach

// Who may write and who may read one topic (in one partition): one row of the permissions
// documents MakeDemoPki writes. A role's document grants it exactly the rows that name it.
struct TopicAccess {
  std::string topic;                     // may use DDS Security's wildcards (* ?)
  std::string partition;                 // "" = the default partition
  std::vector<std::string> publishers;   // roles that may write it
  std::vector<std::string> subscribers;  // roles that may read it
};

// The CAGE service's rows, made from one table of services and their callers (security.cc):
// for each service s, its callers write cage_rq_<s> (in the default partition and in
// cage-replica-*), the server reads it; the server writes cage_rr_<s> in the default partition
// (which no role reads) and in cage-reply-<role>.* for each calling role, which only that role
// reads: a client's replies are in its own partition (docs/service.md, "Reply routing"), so a
// robot never receives an operator's replies, and two roles never each other's. Adding a
// service or a topic is one row there.
std::vector<TopicAccess> CageTopicAccess();

// ---- Using credentials ------------------------------------------------------------------------

// `--security ARG --role ROLE`: ARG is either
//  - a folder made by `cage security init` (or laid out like one): ROLE names the subfolder
//    (kInvalidArgument without a role; kNotFound for an unknown role, listing the ones there), or
//  - a JSON profile naming the six files (paths relative to the profile's folder):
//      {"identity_ca": "...", "identity_certificate": "...", "private_key": "...",
//       "permissions_ca": "...", "governance": "...", "permissions": "..."}
//    (ROLE, if given, is only the label).
// The files are not read here: CheckSecurity does that.
StatusOr<SecurityOptions> ResolveSecurity(const std::string& arg, const std::string& role);

// What CheckSecurity verified, for printing.
struct SecurityReport {
  std::string subject;  // the identity certificate's subject (RFC 2253)
  std::string grant;    // the name of the permissions grant for that subject
  std::chrono::system_clock::time_point certificate_not_before, certificate_not_after;
  std::chrono::system_clock::time_point grant_not_before, grant_not_after;
  std::string ToString() const;  // "CN=robot,O=CAGE demo: certificate valid until ..., ..."
};

// Every check the plugins make when a participant is created, made first and explained. Each
// error names the file and why:
//  - kNotFound / kInvalidArgument / kOutOfRange: a file missing, not a regular file, too big
//    (kg::ReadInputFile's errors); kInvalidArgument also for a partial set of files;
//  - kParseError: not a PEM certificate / key, not an S/MIME document, not XML, a bad date;
//  - kPermissionDenied: a certificate not signed by its CA, expired or not yet valid; a key of
//    a type Cyclone refuses (RSA other than 2048 bits, EC other than P-256) or not the
//    certificate's; a document whose signature does not verify with the permissions CA
//    (tampered, or signed by another CA); no grant for the certificate's subject; a grant
//    expired or not yet valid at `now`; no governance rule or grant for `domain`.
StatusOr<SecurityReport> CheckSecurity(const SecurityOptions& options, int domain,
                                       std::chrono::system_clock::time_point now =
                                           std::chrono::system_clock::now());

// ---- A demo PKI (`cage security init`) ---------------------------------------------------------

struct DemoPkiOptions {
  std::string dir;  // created; refused (kAlreadyExists) if it exists and is not empty
  // Validity of every certificate and grant, in days from now.
  int days = 365;
  // The distinguished name every certificate shares, OpenSSL's form ("/C=DE/O=Lab"); each
  // certificate adds its CN: the role, "CAGE identity CA", "CAGE permissions CA".
  std::string subject = "/O=CAGE demo";
  std::vector<std::string> roles = {kServerRole, kRobotRole, kOperatorRole};
  std::vector<TopicAccess> access = CageTopicAccess();
  // The grants' validity when it should differ from the certificates' (tests: expired or not
  // yet valid permissions).
  std::optional<std::chrono::system_clock::time_point> grant_not_before, grant_not_after;
  std::string openssl = "openssl";  // the command (found on PATH)

  // False with a reason for days outside [1, 36500], a subject that is not /K=V/... or sets
  // CN, a role name that is not [a-z0-9_-]+, or no roles.
  bool IsValid(std::string* error) const;
};

struct DemoPkiSummary {
  std::string dir;
  std::vector<std::pair<std::string, std::string>> files;  // path, what it is
  std::vector<std::string> roles;
  std::chrono::system_clock::time_point not_before, not_after;  // of the certificates
  std::chrono::system_clock::time_point grant_not_before, grant_not_after;
  std::string ToString() const;  // what `cage security init` prints
};

// Makes, in `dir` (a fresh folder, renamed into place only when complete):
//   identity_ca.pem, permissions_ca.pem        the two CA certificates (every participant)
//   governance.xml, governance.p7s              the domain's rules, signed by the permissions CA
//   <role>/identity.pem, <role>/identity_key.pem  each role's certificate and key (0600)
//   <role>/permissions.xml, <role>/permissions.p7s  its grant, signed
//   ca/identity_ca_key.pem, ca/permissions_ca_key.pem  the CA keys (0600; offline in production)
// Keys are EC P-256. The governance document: unauthenticated participants not allowed, join
// access control on, discovery and liveliness encrypted, the cage_* topics' data encrypted and
// their metadata signed, read and write access control on; domains 0..230.
// kNotFound if `openssl` is missing, kIoError naming the openssl step that failed.
StatusOr<DemoPkiSummary> MakeDemoPki(const DemoPkiOptions& options);

}  // namespace cage::api
