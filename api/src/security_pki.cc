// `cage security init`: a demo PKI made with the `openssl` command — two CAs, a key and a
// certificate per role, the governance document and one permissions document per role, both
// S/MIME-signed by the permissions CA as DDS Security requires. Everything is made in a staging
// folder beside the target, checked with CheckSecurity, and renamed into place only when whole,
// so a failure leaves nothing behind and an existing PKI is never overwritten.
#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <algorithm>
#include <map>
#include <random>
#include <regex>
#include <sstream>

#include "security_internal.h"

extern char** environ;

namespace cage::api {

namespace fs = std::filesystem;
using Clock = std::chrono::system_clock;

bool DemoPkiOptions::IsValid(std::string* error) const {
  auto fail = [&](std::string why) {
    if (error) *error = std::move(why);
    return false;
  };
  if (dir.empty()) return fail("no folder given");
  if (days < 1 || days > 36500) return fail("--days " + std::to_string(days) + ": must be in [1, 36500]");
  static const std::regex kSubject(R"((/[A-Za-z][A-Za-z0-9.]*=[^/=]+)+)");
  if (!std::regex_match(subject, kSubject)) {
    return fail("--subject '" + subject + "': expected OpenSSL's form /K=V/K=V..., e.g. /C=DE/O=My Lab");
  }
  if (std::regex_search(subject, std::regex("/CN=", std::regex::icase))) {
    return fail("--subject '" + subject + "': must not set CN (each certificate's CN is its role or CA name)");
  }
  if (roles.empty()) return fail("no roles");
  static const std::regex kRole("[a-z0-9_-]+");
  for (const std::string& r : roles) {
    if (!std::regex_match(r, kRole) || r == internal::kCaKeyFolder) {
      return fail("role '" + r + "': a role name is [a-z0-9_-]+ (and not 'ca')");
    }
  }
  return true;
}

std::string DemoPkiSummary::ToString() const {
  std::string out = "cage security init: a demo PKI in " + dir + "\n";
  size_t width = 0;
  for (const auto& f : files) width = std::max(width, f.first.size());
  for (const auto& [path, what] : files) out += "  " + path + std::string(width - path.size() + 2, ' ') + what + "\n";
  out += "certificates valid from " + internal::FormatUtc(not_before) + " to " + internal::FormatUtc(not_after) +
         "; permissions grants from " + internal::FormatUtc(grant_not_before) + " to " +
         internal::FormatUtc(grant_not_after) + "\n";
  out += "use: cage serve --security " + dir + " --role server ...; cage rank --security " + dir + " --role <";
  for (size_t i = 0; i < roles.size(); ++i) out += (i ? "|" : "") + roles[i];
  out += "> ...\nkeep " + dir + "/" + internal::kCaKeyFolder +
         "/ (the CA keys) off the robots: only signing needs it (docs/security.md)\n";
  return out;
}

namespace {

// `openssl <args>` with OPENSSL_CONF set to `config`; its standard output, or an error naming
// the step and quoting what openssl said.
class Openssl {
 public:
  Openssl(std::string command, std::string config) : command_(std::move(command)), config_(std::move(config)) {}

  StatusOr<std::string> Run(const std::string& step, const std::vector<std::string>& args) const {
    std::vector<std::string> env_store = {"OPENSSL_CONF=" + config_};
    for (char** e = environ; *e != nullptr; ++e) {
      if (std::strncmp(*e, "OPENSSL_CONF=", 13) != 0) env_store.emplace_back(*e);
    }
    std::vector<char*> envp, argv;
    for (auto& e : env_store) envp.push_back(e.data());
    envp.push_back(nullptr);
    std::vector<std::string> all = {command_};
    all.insert(all.end(), args.begin(), args.end());
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);

    int out[2], err[2];
    if (pipe2(out, O_CLOEXEC) != 0) return IoError("openssl: pipe: " + std::string(std::strerror(errno)));
    if (pipe2(err, O_CLOEXEC) != 0) {
      close(out[0]);
      close(out[1]);
      return IoError("openssl: pipe: " + std::string(std::strerror(errno)));
    }
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_adddup2(&actions, err[1], STDERR_FILENO);
    posix_spawn_file_actions_addclose(&actions, out[0]);
    posix_spawn_file_actions_addclose(&actions, err[0]);
    posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
    pid_t pid = 0;
    const int rc = posix_spawnp(&pid, command_.c_str(), &actions, nullptr, argv.data(), envp.data());
    posix_spawn_file_actions_destroy(&actions);
    close(out[1]);
    close(err[1]);
    if (rc != 0) {
      close(out[0]);
      close(err[0]);
      if (rc == ENOENT) {
        return NotFoundError("the `" + command_ + "` command was not found on PATH: install openssl (scripts/deps.sh)");
      }
      return IoError("cannot run `" + command_ + "`: " + std::strerror(rc));
    }
    const std::string stdout_text = Drain(out[0]), stderr_text = Drain(err[0]);
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
      std::string said = stderr_text;
      while (!said.empty() && (said.back() == '\n' || said.back() == '\r')) said.pop_back();
      return IoError("openssl failed to " + step + " (`" + command_ + " " + args.front() + " ...`): " +
                     (said.empty() ? "exit status " + std::to_string(WEXITSTATUS(status)) : said));
    }
    return stdout_text;
  }

 private:
  static std::string Drain(int fd) {
    std::string s;
    char buf[4096];
    ssize_t n;
    while ((n = read(fd, buf, sizeof buf)) > 0 || (n < 0 && errno == EINTR)) {
      if (n > 0) s.append(buf, static_cast<size_t>(n));
    }
    close(fd);
    return s;
  }
  std::string command_, config_;
};

Status WriteFile(const fs::path& path, const std::string& text, fs::perms perms = fs::perms::owner_read |
                                                                                  fs::perms::owner_write |
                                                                                  fs::perms::group_read |
                                                                                  fs::perms::others_read) {
  std::ofstream f(path, std::ios::binary);
  f << text;
  f.close();
  if (!f) return IoError("cannot write " + path.string());
  std::error_code ec;
  fs::permissions(path, perms, ec);
  if (ec) return IoError("cannot set the permissions of " + path.string() + ": " + ec.message());
  return Status::Ok();
}

std::string XmlEscape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      default: out += c;
    }
  }
  return out;
}

constexpr const char* kXmlHead = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";

std::string DomainsXml(const std::string& indent) {
  return indent + "<domains><id_range><min>0</min><max>" + std::to_string(internal::kMaxSecureDomainId) +
         "</max></id_range></domains>\n";
}

// The domain's rules (DDS Security 1.1, 9.4.1.2): nobody without credentials, join access
// control, discovery and liveliness encrypted; the CAGE topics with read and write access
// control, their data encrypted and their metadata (heartbeats, acknowledgements) signed.
std::string GovernanceXml() {
  return std::string(kXmlHead) +
         "<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\"\n"
         "     xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd\">\n"
         "  <domain_access_rules>\n"
         "    <domain_rule>\n" +
         DomainsXml("      ") +
         "      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>\n"
         "      <enable_join_access_control>true</enable_join_access_control>\n"
         "      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>\n"
         "      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>\n"
         "      <rtps_protection_kind>NONE</rtps_protection_kind>\n"
         "      <topic_access_rules>\n"
         "        <topic_rule>\n"
         "          <topic_expression>cage_*</topic_expression>\n"
         "          <enable_discovery_protection>true</enable_discovery_protection>\n"
         "          <enable_liveliness_protection>true</enable_liveliness_protection>\n"
         "          <enable_read_access_control>true</enable_read_access_control>\n"
         "          <enable_write_access_control>true</enable_write_access_control>\n"
         "          <metadata_protection_kind>SIGN</metadata_protection_kind>\n"
         "          <data_protection_kind>ENCRYPT</data_protection_kind>\n"
         "        </topic_rule>\n"
         "      </topic_access_rules>\n"
         "    </domain_rule>\n"
         "  </domain_access_rules>\n"
         "</dds>\n";
}

// One role's grant: the rows of the access table that name it, grouped by partition.
std::string PermissionsXml(const std::string& role, const std::string& subject, const std::vector<TopicAccess>& access,
                           Clock::time_point not_before, Clock::time_point not_after) {
  auto criteria = [&](const char* kind, bool publish) {
    std::map<std::string, std::vector<std::string>> by_partition;
    for (const TopicAccess& row : access) {
      const auto& roles = publish ? row.publishers : row.subscribers;
      if (std::find(roles.begin(), roles.end(), role) != roles.end()) by_partition[row.partition].push_back(row.topic);
    }
    std::string out;
    for (const auto& [partition, topics] : by_partition) {
      out += std::string("        <") + kind + "><topics>";
      for (const auto& t : topics) out += "<topic>" + XmlEscape(t) + "</topic>";
      out += "</topics>";
      // No <partitions>: the default partition only (the spec's and the plugin's reading).
      if (!partition.empty()) out += "<partitions><partition>" + XmlEscape(partition) + "</partition></partitions>";
      out += std::string("</") + kind + ">\n";
    }
    return out;
  };
  return std::string(kXmlHead) +
         "<dds xmlns:xsi=\"http://www.w3.org/2001/XMLSchema-instance\"\n"
         "     xsi:noNamespaceSchemaLocation=\"http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd\">\n"
         "  <permissions>\n"
         "    <grant name=\"cage_" + role + "\">\n"
         "      <subject_name>" + XmlEscape(subject) + "</subject_name>\n"
         "      <validity><not_before>" + internal::FormatXmlDate(not_before) + "</not_before><not_after>" +
         internal::FormatXmlDate(not_after) + "</not_after></validity>\n"
         "      <allow_rule>\n" +
         DomainsXml("        ") + criteria("publish", true) + criteria("subscribe", false) +
         "      </allow_rule>\n"
         "      <default>DENY</default>\n"
         "    </grant>\n"
         "  </permissions>\n"
         "</dds>\n";
}

constexpr fs::perms kPrivate = fs::perms::owner_read | fs::perms::owner_write;

class PkiMaker {
 public:
  PkiMaker(const DemoPkiOptions& options, fs::path staging)
      : options_(options), staging_(std::move(staging)), openssl_(options.openssl, (staging_ / "openssl.cnf").string()) {}

  StatusOr<DemoPkiSummary> Make() {
    // A configuration of our own: what the system's openssl.cnf says does not change the PKI.
    CAGE_RETURN_IF_ERROR(WriteFile(staging_ / "openssl.cnf", "[req]\ndistinguished_name = dn\n[dn]\n"));
    const fs::path ca_dir = staging_ / internal::kCaKeyFolder;
    fs::create_directory(ca_dir);
    fs::permissions(ca_dir, fs::perms::owner_all);
    CAGE_RETURN_IF_ERROR(MakeCa("identity", ca_dir / internal::kIdentityCaKeyFile, staging_ / internal::kIdentityCaFile));
    CAGE_RETURN_IF_ERROR(
        MakeCa("permissions", ca_dir / internal::kPermissionsCaKeyFile, staging_ / internal::kPermissionsCaFile));
    Add(internal::kIdentityCaFile, "identity CA certificate (every participant trusts it)");
    Add(internal::kPermissionsCaFile, "permissions CA certificate (it signs the documents below)");

    const Clock::time_point now = Clock::now();
    // A minute back: a participant created in the same second must already be inside the grant
    // (the plugin requires now > not_before).
    const Clock::time_point grant_from = options_.grant_not_before.value_or(now - std::chrono::minutes(1));
    const Clock::time_point grant_until = options_.grant_not_after.value_or(now + std::chrono::hours(24) * options_.days);

    CAGE_RETURN_IF_ERROR(WriteFile(staging_ / internal::kGovernanceXmlFile, GovernanceXml()));
    CAGE_RETURN_IF_ERROR(Sign(internal::kGovernanceXmlFile, internal::kGovernanceFile));
    Add(internal::kGovernanceXmlFile, "governance document (what the domain protects)");
    Add(internal::kGovernanceFile, "  the same, signed by the permissions CA (what participants read)");

    for (const std::string& role : options_.roles) {
      const fs::path dir = staging_ / role;
      fs::create_directory(dir);
      const std::string key = (fs::path(role) / internal::kIdentityKeyFile).string();
      const std::string cert = (fs::path(role) / internal::kIdentityCertFile).string();
      const std::string csr = (fs::path(role) / "identity.csr").string();
      CAGE_RETURN_IF_ERROR(GenerateKey(staging_ / key, "make the " + role + " key"));
      CAGE_RETURN_IF_ERROR(Run("make the " + role + " certificate request",
                               {"req", "-new", "-key", P(key), "-subj", options_.subject + "/CN=" + role, "-addext",
                                "keyUsage=critical,digitalSignature,keyAgreement", "-out", P(csr)}));
      CAGE_RETURN_IF_ERROR(Run("sign the " + role + " certificate",
                               {"x509", "-req", "-in", P(csr), "-CA", P(internal::kIdentityCaFile), "-CAkey",
                                (ca_dir / internal::kIdentityCaKeyFile).string(), "-copy_extensions", "copyall",
                                "-set_serial", Serial(), "-days", std::to_string(options_.days), "-sha256", "-out",
                                P(cert)}));
      fs::remove(staging_ / csr);
      // The subject exactly as the access-control plugin will print it from the certificate.
      CAGE_ASSIGN_OR_RETURN(std::string subject, openssl_.Run("read the " + role + " subject",
                                                     {"x509", "-in", P(cert), "-noout", "-subject", "-nameopt", "RFC2253"}));
      while (!subject.empty() && (subject.back() == '\n' || subject.back() == '\r')) subject.pop_back();
      if (subject.rfind("subject=", 0) == 0) subject = subject.substr(8);
      const std::string xml = (fs::path(role) / internal::kPermissionsXmlFile).string();
      CAGE_RETURN_IF_ERROR(
          WriteFile(staging_ / xml, PermissionsXml(role, subject, options_.access, grant_from, grant_until)));
      CAGE_RETURN_IF_ERROR(Sign(xml, (fs::path(role) / internal::kPermissionsFile).string()));
      Add(cert, role + " identity certificate (" + subject + ")");
      Add(key, role + " private key (EC P-256, readable by its owner only)");
      Add(xml, role + " permissions: " + Rights(role));
      Add((fs::path(role) / internal::kPermissionsFile).string(), "  the same, signed");
    }
    Add(std::string(internal::kCaKeyFolder) + "/", "the two CA keys (EC P-256): needed only to sign; keep offline");
    fs::remove(staging_ / "openssl.cnf");

    DemoPkiSummary summary;
    summary.files = std::move(files_);
    summary.roles = options_.roles;
    summary.grant_not_before = grant_from;
    summary.grant_not_after = grant_until;
    // The certificates' dates as openssl wrote them, read back by the same checks participants
    // get (which also proves the whole set verifies, when the grants are valid now).
    for (const std::string& role : options_.roles) {
      const SecurityOptions s = internal::SecurityForRole(staging_.string(), role);
      auto report = CheckSecurity(s, 0);
      if (report.ok()) {
        summary.not_before = report->certificate_not_before;
        summary.not_after = report->certificate_not_after;
      } else if (now > grant_from && now < grant_until) {
        return InternalError("the PKI just made does not verify (" + report.status().ToString() + ")");
      } else {
        summary.not_before = now;
        summary.not_after = now + std::chrono::hours(24) * options_.days;
      }
    }
    return summary;
  }

 private:
  std::string P(const std::string& relative) const { return (staging_ / relative).string(); }
  Status Run(const std::string& step, const std::vector<std::string>& args) const {
    return openssl_.Run(step, args).status();
  }
  Status GenerateKey(const fs::path& key, const std::string& step) const {
    CAGE_RETURN_IF_ERROR(Run(step, {"genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256", "-out",
                                    key.string()}));
    std::error_code ec;
    fs::permissions(key, kPrivate, ec);
    if (ec) return IoError("cannot make " + key.string() + " private: " + ec.message());
    return Status::Ok();
  }
  Status MakeCa(const std::string& name, const fs::path& key, const fs::path& cert) const {
    CAGE_RETURN_IF_ERROR(GenerateKey(key, "make the " + name + " CA key"));
    // digitalSignature too: the permissions CA signs the documents itself (S/MIME purpose).
    return Run("make the " + name + " CA certificate",
               {"req", "-x509", "-new", "-key", key.string(), "-subj", options_.subject + "/CN=CAGE " + name + " CA",
                "-days", std::to_string(options_.days), "-sha256", "-addext", "basicConstraints=critical,CA:TRUE",
                "-addext", "keyUsage=critical,keyCertSign,cRLSign,digitalSignature", "-set_serial", Serial(), "-out",
                cert.string()});
  }
  Status Sign(const std::string& xml, const std::string& p7s) const {
    return Run("sign " + xml, {"smime", "-sign", "-text", "-in", P(xml), "-out", P(p7s), "-signer",
                               P(internal::kPermissionsCaFile), "-inkey",
                               (staging_ / internal::kCaKeyFolder / internal::kPermissionsCaKeyFile).string()});
  }
  // A random 63-bit serial: two PKIs never share certificate serials.
  static std::string Serial() {
    std::random_device rd;
    const uint64_t v = ((static_cast<uint64_t>(rd()) << 32) ^ rd()) & 0x7fffffffffffffffULL;
    char buf[32];
    std::snprintf(buf, sizeof buf, "0x%016llx", static_cast<unsigned long long>(v | 1));
    return buf;
  }
  std::string Rights(const std::string& role) const {
    std::vector<std::string> pub, sub;
    for (const TopicAccess& row : options_.access) {
      if (!row.partition.empty() && row.partition.rfind("cage-reply-", 0) != 0) continue;  // replica partitions: a detail
      if (std::find(row.publishers.begin(), row.publishers.end(), role) != row.publishers.end()) pub.push_back(row.topic);
      if (std::find(row.subscribers.begin(), row.subscribers.end(), role) != row.subscribers.end()) sub.push_back(row.topic);
    }
    auto join = [](const std::vector<std::string>& v) {
      std::string s;
      for (size_t i = 0; i < v.size(); ++i) s += (i ? " " : "") + v[i];
      return s.empty() ? std::string("nothing") : s;
    };
    return "writes " + join(pub) + "; reads " + join(sub);
  }
  void Add(std::string path, std::string what) { files_.emplace_back(std::move(path), std::move(what)); }

  const DemoPkiOptions& options_;
  fs::path staging_;
  Openssl openssl_;
  std::vector<std::pair<std::string, std::string>> files_;
};

}  // namespace

StatusOr<DemoPkiSummary> MakeDemoPki(const DemoPkiOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return InvalidArgumentError("cage security init: " + why);
  const fs::path dir = fs::path(options.dir);
  std::error_code ec;
  if (fs::exists(dir, ec)) {
    if (!fs::is_directory(dir, ec)) return AlreadyExistsError(options.dir + " exists and is not a folder: not overwritten");
    if (!fs::is_empty(dir, ec)) {
      return AlreadyExistsError(options.dir + " exists and is not empty: a PKI is never overwritten "
                                "(remove it, or choose another folder)");
    }
  }
  const fs::path parent = fs::absolute(dir, ec).parent_path();
  if (!fs::is_directory(parent, ec)) return NotFoundError("the folder " + parent.string() + " does not exist");
  const fs::path staging = parent / ("." + dir.filename().string() + ".partial-" + std::to_string(getpid()));
  fs::remove_all(staging, ec);
  if (!fs::create_directory(staging, ec)) return IoError("cannot create " + staging.string() + ": " + ec.message());
  fs::permissions(staging, fs::perms::owner_all | fs::perms::group_read | fs::perms::group_exec |
                               fs::perms::others_read | fs::perms::others_exec, ec);
  PkiMaker maker(options, staging);
  StatusOr<DemoPkiSummary> summary = maker.Make();
  if (summary.ok()) {
    // rename(2) replaces an empty folder and refuses a non-empty one: never an overwrite.
    if (std::rename(staging.c_str(), fs::absolute(dir).c_str()) != 0) {
      summary = AlreadyExistsError("cannot move the PKI into " + options.dir + ": " + std::strerror(errno));
    }
  }
  if (!summary.ok()) {
    fs::remove_all(staging, ec);
    return summary.status();
  }
  summary->dir = options.dir;
  return summary;
}

}  // namespace cage::api
