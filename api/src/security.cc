// DDS Security: the CAGE topics' access table, resolving --security/--role, and the checks
// Cyclone's plugins make, made first with OpenSSL's library so that a misconfiguration is a
// typed error naming the file and the reason (the plugins only log a code and fail the
// participant). What is checked mirrors Cyclone DDS 0.10.2's built-in plugins, read from their
// sources: the identity certificate against the identity CA (X509_verify_cert, the CA alone in
// the store), key types RSA-2048 / EC P-256, both documents S/MIME-verified against the
// permissions CA with PKCS7_TEXT, the grant found by comparing subjects field by field, its
// validity dates in the spec's format.
#include "cage/api/security.h"

#include <libxml/parser.h>
#include <libxml/tree.h>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/pkcs7.h>
#include <openssl/x509.h>
#include <openssl/x509_vfy.h>
#include <sys/stat.h>

#include <algorithm>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>

#include "cage/kg/input.h"
#include "dds_util.h"
#include "replicas.h"
#include "reply_routes.h"
#include "security_internal.h"

namespace cage::api {

namespace fs = std::filesystem;
using Clock = std::chrono::system_clock;

// ---- The access table -----------------------------------------------------------------------

namespace {

// Who may call each service. A new service (or a role) is one row; the server answers all.
struct ServiceCallers {
  const char* service;  // the topics are cage_rq_<service> and cage_rr_<service>
  std::vector<std::string> callers;
};
const std::vector<ServiceCallers>& Services() {
  static const std::vector<ServiceCallers> kServices = {
      {"rank", {kRobotRole, kOperatorRole}},
      {"explain", {kRobotRole, kOperatorRole}},
      {"graph_query", {kRobotRole, kOperatorRole}},
      {"teach", {kOperatorRole}},
  };
  return kServices;
}

}  // namespace

std::vector<TopicAccess> CageTopicAccess() {
  std::vector<TopicAccess> rows;
  for (const ServiceCallers& s : Services()) {
    const std::string rq = internal::kRequestTopicPrefix + std::string(s.service);
    const std::string rr = internal::kReplyTopicPrefix + std::string(s.service);
    rows.push_back({rq, "", s.callers, {kServerRole}});
    // Replies (reply_routes.h): each caller role reads only its clients' own partitions,
    // cage-reply-<role>.*; the server writes there, and in the default partition for programs
    // without a reply partition, which no role may read.
    rows.push_back({rr, "", {kServerRole}, {}});
    for (const std::string& caller : s.callers) {
      rows.push_back({rr, internal::ReplyPartitionPattern(caller), {kServerRole}, {caller}});
    }
    rows.push_back({rq, internal::kReplicaPartitionPattern, s.callers, {kServerRole}});  // replicas.h
  }
  // Replicas' statuses (replicas.h): every server writes its own, every caller reads them.
  std::vector<std::string> callers;
  for (const ServiceCallers& s : Services())
    for (const std::string& c : s.callers)
      if (std::find(callers.begin(), callers.end(), c) == callers.end()) callers.push_back(c);
  rows.push_back({internal::kStatusTopic, "", {kServerRole}, callers});
  return rows;
}

// ---- Resolving --security / --role -------------------------------------------------------------

bool SecurityOptions::enabled() const {
  return !identity_ca.empty() || !identity_certificate.empty() || !private_key.empty() || !permissions_ca.empty() ||
         !governance.empty() || !permissions.empty();
}

namespace internal {

SecurityOptions SecurityForRole(const std::string& dir, const std::string& role) {
  const fs::path d(dir), r = fs::path(dir) / role;
  return SecurityOptions{.identity_ca = (d / kIdentityCaFile).string(),
                         .identity_certificate = (r / kIdentityCertFile).string(),
                         .private_key = (r / kIdentityKeyFile).string(),
                         .permissions_ca = (d / kPermissionsCaFile).string(),
                         .governance = (d / kGovernanceFile).string(),
                         .permissions = (r / kPermissionsFile).string(),
                         .role = role};
}

}  // namespace internal

namespace {

std::vector<std::string> RolesIn(const std::string& dir) {
  std::vector<std::string> roles;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (entry.is_directory() && fs::exists(entry.path() / internal::kPermissionsFile)) {
      roles.push_back(entry.path().filename().string());
    }
  }
  std::sort(roles.begin(), roles.end());
  return roles;
}

std::string Join(const std::vector<std::string>& v, const char* sep = ", ") {
  std::string out;
  for (size_t i = 0; i < v.size(); ++i) out += (i ? sep : "") + v[i];
  return out;
}

StatusOr<SecurityOptions> FromProfile(const std::string& path, const std::string& role) {
  CAGE_ASSIGN_OR_RETURN(const std::string text, kg::ReadInputFile(path, kg::InputKind::kSecurity));
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    return ParseError("security profile " + path + ": not a JSON object (expected the six files, docs/security.md)");
  }
  const fs::path base = fs::path(path).parent_path();
  SecurityOptions s;
  s.role = role.empty() ? fs::path(path).stem().string() : role;
  const std::pair<const char*, std::string*> fields[] = {
      {"identity_ca", &s.identity_ca},       {"identity_certificate", &s.identity_certificate},
      {"private_key", &s.private_key},       {"permissions_ca", &s.permissions_ca},
      {"governance", &s.governance},         {"permissions", &s.permissions}};
  for (auto it = j.begin(); it != j.end(); ++it) {
    bool known = false;
    for (const auto& [name, out] : fields) {
      if (it.key() != name) continue;
      known = true;
      if (!it.value().is_string() || it.value().get<std::string>().empty()) {
        return InvalidArgumentError("security profile " + path + ": " + name + " must be a non-empty string (a path)");
      }
      const fs::path p(it.value().get<std::string>());
      *out = (p.is_absolute() ? p : base / p).lexically_normal().string();
    }
    if (!known) {
      return InvalidArgumentError("security profile " + path + ": unknown field '" + it.key() +
                                  "' (a profile has identity_ca, identity_certificate, private_key, permissions_ca, "
                                  "governance, permissions)");
    }
  }
  for (const auto& [name, out] : fields) {
    if (out->empty()) return InvalidArgumentError("security profile " + path + ": " + name + " is missing");
  }
  return s;
}

}  // namespace

StatusOr<SecurityOptions> ResolveSecurity(const std::string& arg, const std::string& role) {
  if (arg.empty()) return InvalidArgumentError("--security: empty path");
  std::error_code ec;
  const fs::file_status st = fs::status(arg, ec);
  if (!fs::exists(st)) return NotFoundError("--security " + arg + ": no such folder or profile");
  if (!fs::is_directory(st)) return FromProfile(arg, role);
  const std::vector<std::string> roles = RolesIn(arg);
  if (role.empty()) {
    return InvalidArgumentError("--security " + arg + " needs --role (the roles there: " +
                                (roles.empty() ? std::string("none") : Join(roles)) + ")");
  }
  if (std::find(roles.begin(), roles.end(), role) == roles.end()) {
    return NotFoundError("--security " + arg + ": no role '" + role + "' there (no " + role + "/" +
                         internal::kPermissionsFile + "; the roles there: " +
                         (roles.empty() ? std::string("none") : Join(roles)) + ")");
  }
  return internal::SecurityForRole(arg, role);
}

// ---- Dates ----------------------------------------------------------------------------------

namespace internal {

namespace {
std::string FormatUtcAs(Clock::time_point t, const char* format) {
  const std::time_t tt = Clock::to_time_t(t);
  std::tm tm{};
  gmtime_r(&tt, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, format, &tm);
  return buf;
}
}  // namespace

std::string FormatUtc(Clock::time_point t) { return FormatUtcAs(t, "%Y-%m-%d %H:%M:%S UTC"); }
std::string FormatXmlDate(Clock::time_point t) { return FormatUtcAs(t, "%Y-%m-%dT%H:%M:%SZ"); }

// CCYY-MM-DDThh:mm:ss[.fraction][Z|(+|-)hh:mm]; no zone = UTC (as the plugin reads it).
std::optional<Clock::time_point> ParseXmlDate(std::string_view s) {
  int y, mo, d, h, mi, sec, n = 0;
  const std::string str(s);
  if (std::sscanf(str.c_str(), "%4d-%2d-%2dT%2d:%2d:%2d%n", &y, &mo, &d, &h, &mi, &sec, &n) != 6 || n != 19) {
    return std::nullopt;
  }
  size_t i = 19;
  if (i < str.size() && str[i] == '.') {
    ++i;
    const size_t digits = i;
    while (i < str.size() && std::isdigit(static_cast<unsigned char>(str[i]))) ++i;
    if (i == digits) return std::nullopt;
  }
  long offset = 0;
  if (i < str.size() && str[i] == 'Z') {
    ++i;
  } else if (i < str.size() && (str[i] == '+' || str[i] == '-')) {
    int oh, om, m = 0;
    if (std::sscanf(str.c_str() + i + 1, "%2d:%2d%n", &oh, &om, &m) != 2 || m != 5 || oh > 23 || om > 59) {
      return std::nullopt;
    }
    offset = (str[i] == '+' ? 1 : -1) * (oh * 3600L + om * 60L);
    i += 6;
  }
  if (i != str.size()) return std::nullopt;
  if (mo < 1 || mo > 12 || d < 1 || d > 31 || h > 23 || mi > 59 || sec > 60) return std::nullopt;
  std::tm tm{};
  tm.tm_year = y - 1900;
  tm.tm_mon = mo - 1;
  tm.tm_mday = d;
  tm.tm_hour = h;
  tm.tm_min = mi;
  tm.tm_sec = sec;
  return Clock::from_time_t(timegm(&tm) - offset);
}

}  // namespace internal

std::string SecurityReport::ToString() const {
  return subject + ": identity certificate valid until " + internal::FormatUtc(certificate_not_after) +
         ", permissions grant '" + grant + "' until " + internal::FormatUtc(grant_not_after);
}

// ---- OpenSSL --------------------------------------------------------------------------------

namespace {

struct BioFree { void operator()(BIO* b) const { BIO_free(b); } };
struct X509Free { void operator()(X509* x) const { X509_free(x); } };
struct KeyFree { void operator()(EVP_PKEY* k) const { EVP_PKEY_free(k); } };
struct StoreFree { void operator()(X509_STORE* s) const { X509_STORE_free(s); } };
struct StoreCtxFree { void operator()(X509_STORE_CTX* c) const { X509_STORE_CTX_free(c); } };
struct Pkcs7Free { void operator()(PKCS7* p) const { PKCS7_free(p); } };
struct XmlDocFree { void operator()(xmlDoc* d) const { xmlFreeDoc(d); } };
using Bio = std::unique_ptr<BIO, BioFree>;
using Cert = std::unique_ptr<X509, X509Free>;
using Key = std::unique_ptr<EVP_PKEY, KeyFree>;
using Store = std::unique_ptr<X509_STORE, StoreFree>;
using StoreCtx = std::unique_ptr<X509_STORE_CTX, StoreCtxFree>;
using Pkcs7 = std::unique_ptr<PKCS7, Pkcs7Free>;
using XmlDoc = std::unique_ptr<xmlDoc, XmlDocFree>;

// OpenSSL's queued errors as one line ("" when none), and the queue cleared.
std::string OpensslErrors() {
  std::string out;
  while (const unsigned long e = ERR_get_error()) {
    char buf[256];
    ERR_error_string_n(e, buf, sizeof buf);
    const char* reason = ERR_reason_error_string(e);
    out += (out.empty() ? "" : "; ") + std::string(reason ? reason : buf);
  }
  return out;
}

Bio MemoryBio(const std::string& text) { return Bio(BIO_new_mem_buf(text.data(), static_cast<int>(text.size()))); }

// One file of the set: its role in messages and its path.
struct File {
  const char* what;  // "identity certificate"
  const std::string& path;
  std::string Name() const { return std::string(what) + " " + path; }
};

StatusOr<std::string> Read(const File& f) {
  auto text = kg::ReadInputFile(f.path, kg::InputKind::kSecurity);
  if (!text.ok()) return text.status().WithContext(f.what);
  return text;
}

StatusOr<Cert> ReadCertificate(const File& f) {
  CAGE_ASSIGN_OR_RETURN(const std::string text, Read(f));
  ERR_clear_error();
  Bio bio = MemoryBio(text);
  Cert cert(PEM_read_bio_X509(bio.get(), nullptr, nullptr, nullptr));
  if (!cert) return ParseError(f.Name() + ": not a PEM certificate (" + OpensslErrors() + ")");
  return cert;
}

Clock::time_point AsTimePoint(const ASN1_TIME* t) {
  std::tm tm{};
  if (ASN1_TIME_to_tm(t, &tm) != 1) return Clock::time_point{};
  return Clock::from_time_t(timegm(&tm));
}

// Expired / not yet valid at `now`, with the dates.
Status CheckDates(const File& f, const X509* cert, Clock::time_point now) {
  const Clock::time_point from = AsTimePoint(X509_get0_notBefore(cert)), until = AsTimePoint(X509_get0_notAfter(cert));
  if (now < from) {
    return PermissionDeniedError(f.Name() + ": not valid yet (valid from " + internal::FormatUtc(from) + " to " +
                                 internal::FormatUtc(until) + "; now " + internal::FormatUtc(now) + ")");
  }
  if (now >= until) {
    return PermissionDeniedError(f.Name() + ": expired on " + internal::FormatUtc(until) + " (valid from " +
                                 internal::FormatUtc(from) + "; now " + internal::FormatUtc(now) + ")");
  }
  return Status::Ok();
}

// A name as the access-control plugin prints it (and compares it with the grants' subjects).
std::string Rfc2253(const X509_NAME* name) {
  Bio bio(BIO_new(BIO_s_mem()));
  X509_NAME_print_ex(bio.get(), name, 0, XN_FLAG_RFC2253);
  char* data = nullptr;
  const long n = BIO_get_mem_data(bio.get(), &data);
  return n > 0 ? std::string(data, static_cast<size_t>(n)) : std::string();
}

std::string SubjectOf(const X509* cert) { return Rfc2253(X509_get_subject_name(cert)); }

// The key types the authentication plugin accepts.
Status CheckKeyType(const File& f, const EVP_PKEY* key) {
  const int type = EVP_PKEY_get_base_id(key), bits = EVP_PKEY_get_bits(key);
  if (type == EVP_PKEY_RSA && bits == 2048) return Status::Ok();
  if (type == EVP_PKEY_EC && bits == 256) return Status::Ok();
  const std::string kind = type == EVP_PKEY_RSA ? "RSA" : type == EVP_PKEY_EC ? "EC" : "an unsupported key type";
  return PermissionDeniedError(f.Name() + ": " + kind + " " + std::to_string(bits) +
                               " bits; Cyclone's DDS Security accepts RSA 2048 or EC P-256 (prime256v1) only");
}

Store StoreOf(X509* ca, Clock::time_point now) {
  Store store(X509_STORE_new());
  X509_STORE_add_cert(store.get(), ca);
  X509_VERIFY_PARAM_set_time(X509_STORE_get0_param(store.get()), Clock::to_time_t(now));
  return store;
}

// The content of an S/MIME-signed document, verified against `ca`.
StatusOr<std::string> VerifiedDocument(const File& doc, const File& ca_file, X509* ca, Clock::time_point now) {
  CAGE_ASSIGN_OR_RETURN(const std::string text, Read(doc));
  ERR_clear_error();
  Bio in = MemoryBio(text);
  BIO* content_raw = nullptr;
  Pkcs7 p7(SMIME_read_PKCS7(in.get(), &content_raw));
  Bio content(content_raw);
  if (!p7) {
    return ParseError(doc.Name() + ": not an S/MIME signed document (" + OpensslErrors() +
                      "; sign it with `openssl smime -sign -text`, docs/security.md)");
  }
  if (!content) return ParseError(doc.Name() + ": an S/MIME document without clear-signed content");
  Store store = StoreOf(ca, now);
  Bio out(BIO_new(BIO_s_mem()));
  if (PKCS7_verify(p7.get(), nullptr, store.get(), content.get(), out.get(), PKCS7_TEXT) != 1) {
    return PermissionDeniedError(doc.Name() + ": its signature does not verify with " + ca_file.Name() + " (" +
                                 OpensslErrors() + "): the document was changed after signing, or another CA signed it");
  }
  char* data = nullptr;
  const long n = BIO_get_mem_data(out.get(), &data);
  return std::string(data, n > 0 ? static_cast<size_t>(n) : 0);
}

// ---- The signed documents' XML --------------------------------------------------------------

std::string Text(const xmlNode* node) {
  xmlChar* c = xmlNodeGetContent(node);
  std::string s = c ? reinterpret_cast<const char*>(c) : "";
  xmlFree(c);
  const size_t b = s.find_first_not_of(" \t\r\n"), e = s.find_last_not_of(" \t\r\n");
  return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
}

bool Named(const xmlNode* n, const char* name) {
  return n->type == XML_ELEMENT_NODE && xmlStrcmp(n->name, reinterpret_cast<const xmlChar*>(name)) == 0;
}

std::vector<const xmlNode*> Children(const xmlNode* parent, const char* name) {
  std::vector<const xmlNode*> out;
  if (parent == nullptr) return out;
  for (const xmlNode* c = parent->children; c != nullptr; c = c->next) {
    if (Named(c, name)) out.push_back(c);
  }
  return out;
}

const xmlNode* Child(const xmlNode* parent, const char* name) {
  auto c = Children(parent, name);
  return c.empty() ? nullptr : c.front();
}

StatusOr<XmlDoc> ParseXml(const File& f, const std::string& text) {
  // No network, no entity expansion: a document is data, never a reference to fetch.
  XmlDoc doc(xmlReadMemory(text.data(), static_cast<int>(text.size()), nullptr, nullptr,
                           XML_PARSE_NONET | XML_PARSE_NOERROR | XML_PARSE_NOWARNING));
  if (!doc || !xmlDocGetRootElement(doc.get()) || !Named(xmlDocGetRootElement(doc.get()), "dds")) {
    return ParseError(f.Name() + ": the signed content is not an XML document with a <dds> root");
  }
  return doc;
}

// <domains><id>N</id><id_range><min>A</min><max>B</max></id_range></domains> covers `domain`.
bool Covers(const xmlNode* domains, int domain) {
  for (const xmlNode* id : Children(domains, "id")) {
    if (Text(id) == std::to_string(domain)) return true;
  }
  for (const xmlNode* range : Children(domains, "id_range")) {
    const xmlNode* mn = Child(range, "min");
    const xmlNode* mx = Child(range, "max");
    const long lo = mn ? std::strtol(Text(mn).c_str(), nullptr, 10) : 0;
    const long hi = mx ? std::strtol(Text(mx).c_str(), nullptr, 10) : 230;
    if (lo <= domain && domain <= hi) return true;
  }
  return false;
}

// The access-control plugin's subject comparison: both names split into name=value fields at
// ',', '/' and '|'; every field of the certificate's subject must be in the grant's, equal.
bool SameSubject(const std::string& grant_subject, const std::string& cert_subject) {
  auto fields = [](const std::string& s, std::map<std::string, std::string>* out) {
    size_t start = 0;
    while (start <= s.size()) {
      size_t end = s.find_first_of(",/|", start);
      if (end == std::string::npos) end = s.size();
      const std::string tok = s.substr(start, end - start);
      if (!tok.empty()) {
        const size_t eq = tok.find('=');
        if (eq == std::string::npos) return false;
        out->emplace(tok.substr(0, eq), tok.substr(eq + 1));
      }
      start = end + 1;
    }
    return true;
  };
  std::map<std::string, std::string> grant, cert;
  if (!fields(grant_subject, &grant) || !fields(cert_subject, &cert) || cert.empty()) return false;
  for (const auto& [name, value] : cert) {
    auto it = grant.find(name);
    if (it == grant.end() || it->second != value) return false;
  }
  return true;
}

struct Grant {
  std::string name, subject;
  Clock::time_point not_before, not_after;
};

StatusOr<Grant> FindGrant(const File& f, const xmlNode* root, const std::string& subject, int domain,
                          Clock::time_point now) {
  std::vector<std::string> subjects;
  for (const xmlNode* grant : Children(Child(root, "permissions"), "grant")) {
    const xmlNode* sn = Child(grant, "subject_name");
    const std::string grant_subject = sn ? Text(sn) : "";
    subjects.push_back(grant_subject);
    if (!SameSubject(grant_subject, subject)) continue;
    xmlChar* name_attr = xmlGetProp(grant, reinterpret_cast<const xmlChar*>("name"));
    Grant g;
    g.name = name_attr ? reinterpret_cast<const char*>(name_attr) : "";
    g.subject = grant_subject;
    xmlFree(name_attr);
    const xmlNode* validity = Child(grant, "validity");
    const xmlNode* nb = Child(validity, "not_before");
    const xmlNode* na = Child(validity, "not_after");
    const auto from = nb ? internal::ParseXmlDate(Text(nb)) : std::nullopt;
    const auto until = na ? internal::ParseXmlDate(Text(na)) : std::nullopt;
    if (!from || !until) {
      return ParseError(f.Name() + ": grant '" + g.name + "' has no valid <validity> (not_before and not_after as " +
                        "CCYY-MM-DDThh:mm:ss[Z|±hh:mm]; Cyclone treats a malformed date as expired)");
    }
    g.not_before = *from;
    g.not_after = *until;
    if (now <= g.not_before) {
      return PermissionDeniedError(f.Name() + ": grant '" + g.name + "' for " + subject + " is not valid yet (from " +
                                   internal::FormatUtc(g.not_before) + "; now " + internal::FormatUtc(now) + ")");
    }
    if (now >= g.not_after) {
      return PermissionDeniedError(f.Name() + ": grant '" + g.name + "' for " + subject + " expired on " +
                                   internal::FormatUtc(g.not_after) + " (now " + internal::FormatUtc(now) + ")");
    }
    bool covered = false;
    for (const xmlNode* rule : Children(grant, "allow_rule")) covered = covered || Covers(Child(rule, "domains"), domain);
    if (!covered) {
      return PermissionDeniedError(f.Name() + ": grant '" + g.name + "' allows nothing on DDS domain " +
                                   std::to_string(domain) + " (no allow_rule covers it)");
    }
    return g;
  }
  return PermissionDeniedError(f.Name() + ": no grant for the identity certificate's subject " + subject +
                               " (grants: " + (subjects.empty() ? std::string("none") : Join(subjects, "; ")) +
                               "): these are another participant's permissions");
}

Status CheckGovernance(const File& f, const xmlNode* root, int domain) {
  for (const xmlNode* rule : Children(Child(root, "domain_access_rules"), "domain_rule")) {
    if (Covers(Child(rule, "domains"), domain)) return Status::Ok();
  }
  return PermissionDeniedError(f.Name() + ": no domain_rule covers DDS domain " + std::to_string(domain));
}

}  // namespace

StatusOr<SecurityReport> CheckSecurity(const SecurityOptions& options, int domain, Clock::time_point now) {
  const File id_ca{"identity CA", options.identity_ca}, id_cert{"identity certificate", options.identity_certificate},
      key_file{"private key", options.private_key}, perm_ca{"permissions CA", options.permissions_ca},
      gov{"governance document", options.governance}, perm{"permissions document", options.permissions};
  std::vector<std::string> missing;
  for (const File* f : {&id_ca, &id_cert, &key_file, &perm_ca, &gov, &perm}) {
    if (f->path.empty()) missing.push_back(f->what);
  }
  if (!missing.empty()) {
    return InvalidArgumentError("DDS Security needs all six files; missing: " + Join(missing) +
                                " (Cyclone refuses a partial set)");
  }
  if (domain < 0 || domain > internal::kMaxSecureDomainId) {
    return InvalidArgumentError("DDS domain " + std::to_string(domain) + ": secured domains are 0.." +
                                std::to_string(internal::kMaxSecureDomainId) +
                                " (Cyclone's governance and permissions parser refuses larger ids)");
  }
  SecurityReport report;

  // Authentication: the identity certificate against the identity CA, and its key.
  CAGE_ASSIGN_OR_RETURN(Cert ca, ReadCertificate(id_ca));
  CAGE_RETURN_IF_ERROR(CheckDates(id_ca, ca.get(), now));
  CAGE_ASSIGN_OR_RETURN(Cert cert, ReadCertificate(id_cert));
  CAGE_RETURN_IF_ERROR(CheckDates(id_cert, cert.get(), now));
  report.subject = SubjectOf(cert.get());
  report.certificate_not_before = AsTimePoint(X509_get0_notBefore(cert.get()));
  report.certificate_not_after = AsTimePoint(X509_get0_notAfter(cert.get()));
  {
    Store store = StoreOf(ca.get(), now);
    StoreCtx ctx(X509_STORE_CTX_new());
    X509_STORE_CTX_init(ctx.get(), store.get(), cert.get(), nullptr);
    if (X509_verify_cert(ctx.get()) != 1) {
      const int err = X509_STORE_CTX_get_error(ctx.get());
      ERR_clear_error();
      return PermissionDeniedError(id_cert.Name() + " (" + report.subject + ") is not valid for " + id_ca.Name() + ": " +
                                   X509_verify_cert_error_string(err) + " (issued by " +
                                   Rfc2253(X509_get_issuer_name(cert.get())) + "; the CA is " + SubjectOf(ca.get()) + ")");
    }
  }
  {
    Key pub(X509_get_pubkey(cert.get()));
    if (!pub) return ParseError(id_cert.Name() + ": no public key (" + OpensslErrors() + ")");
    CAGE_RETURN_IF_ERROR(CheckKeyType(id_cert, pub.get()));
  }
  {
    CAGE_ASSIGN_OR_RETURN(const std::string text, Read(key_file));
    if (text.find("ENCRYPTED") != std::string::npos) {
      return InvalidArgumentError(key_file.Name() + ": an encrypted private key; CAGE passes keys without a password");
    }
    ERR_clear_error();
    Bio bio = MemoryBio(text);
    Key key(PEM_read_bio_PrivateKey(bio.get(), nullptr, nullptr, nullptr));
    if (!key) return ParseError(key_file.Name() + ": not a PEM private key (" + OpensslErrors() + ")");
    CAGE_RETURN_IF_ERROR(CheckKeyType(key_file, key.get()));
    if (X509_check_private_key(cert.get(), key.get()) != 1) {
      ERR_clear_error();
      return PermissionDeniedError(key_file.Name() + ": not the key of " + id_cert.Name() + " (" + report.subject + ")");
    }
  }

  // Access control: both documents signed by the permissions CA; the grant for this subject.
  CAGE_ASSIGN_OR_RETURN(Cert pca, ReadCertificate(perm_ca));
  CAGE_RETURN_IF_ERROR(CheckDates(perm_ca, pca.get(), now));
  CAGE_ASSIGN_OR_RETURN(const std::string gov_xml, VerifiedDocument(gov, perm_ca, pca.get(), now));
  CAGE_ASSIGN_OR_RETURN(XmlDoc gov_doc, ParseXml(gov, gov_xml));
  CAGE_RETURN_IF_ERROR(CheckGovernance(gov, xmlDocGetRootElement(gov_doc.get()), domain));
  CAGE_ASSIGN_OR_RETURN(const std::string perm_xml, VerifiedDocument(perm, perm_ca, pca.get(), now));
  CAGE_ASSIGN_OR_RETURN(XmlDoc perm_doc, ParseXml(perm, perm_xml));
  CAGE_ASSIGN_OR_RETURN(const Grant grant,
                        FindGrant(perm, xmlDocGetRootElement(perm_doc.get()), report.subject, domain, now));
  report.grant = grant.name;
  report.grant_not_before = grant.not_before;
  report.grant_not_after = grant.not_after;
  return report;
}

}  // namespace cage::api
