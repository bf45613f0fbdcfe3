#include "peer_process.h"

#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "cage/api/config.h"

namespace cage::api::internal {
namespace {

std::string ThisHost() {
  char name[256] = {0};
  if (gethostname(name, sizeof name - 1) != 0) return "";
  return name;
}

// The state of process `pid` of this host, from /proc/<pid>/stat (its third field).
PeerProcess::State StateOf(long pid) {
  if (pid <= 0) return PeerProcess::State::kUnknown;
  if (kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH) return PeerProcess::State::kGone;
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat;
  if (!std::getline(in, stat)) return PeerProcess::State::kGone;
  const size_t close = stat.rfind(')');  // the command name may hold spaces and parentheses
  if (close == std::string::npos || close + 2 >= stat.size()) return PeerProcess::State::kUnknown;
  switch (stat[close + 2]) {
    case 'T':
    case 't': return PeerProcess::State::kStopped;
    case 'Z':
    case 'X':
    case 'x': return PeerProcess::State::kGone;
    default: return PeerProcess::State::kRunning;
  }
}

std::string Property(const dds_qos_t* qos, const char* name) {
  char* value = nullptr;
  if (qos == nullptr || !dds_qget_prop(qos, name, &value) || value == nullptr) return "";
  std::string out(value);
  dds_free(value);
  return out;
}

// "cage serve --store s.db ..." from /proc/<pid>/cmdline (NULs between the arguments), cut.
std::string CommandOf(long pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/cmdline", std::ios::binary);
  std::string raw(512, '\0');
  in.read(raw.data(), static_cast<std::streamsize>(raw.size()));
  raw.resize(static_cast<size_t>(in.gcount()));
  while (!raw.empty() && raw.back() == '\0') raw.pop_back();
  std::replace(raw.begin(), raw.end(), '\0', ' ');
  if (raw.size() > 120) raw = raw.substr(0, 117) + "...";
  return raw;
}

// Socket inodes of the UDP ports `ports` bound on this host (/proc/net/udp and udp6: local
// address column "ADDR:PORT" in hex, inode the tenth column).
std::set<unsigned long> InodesOfUdpPorts(const std::set<unsigned>& ports) {
  std::set<unsigned long> inodes;
  for (const char* table : {"/proc/net/udp", "/proc/net/udp6"}) {
    std::ifstream in(table);
    std::string line;
    std::getline(in, line);  // header
    while (std::getline(in, line)) {
      std::istringstream fields(line);
      std::string slot, local, remote, st, queues, timer, retr, uid, timeout;
      unsigned long inode = 0;
      if (!(fields >> slot >> local >> remote >> st >> queues >> timer >> retr >> uid >> timeout >> inode)) continue;
      const size_t colon = local.rfind(':');
      if (colon == std::string::npos) continue;
      const unsigned port = static_cast<unsigned>(std::strtoul(local.c_str() + colon + 1, nullptr, 16));
      if (ports.count(port) && inode != 0) inodes.insert(inode);
    }
  }
  return inodes;
}

}  // namespace

std::vector<PeerProcess> ProcessesHoldingSlots(int domain) {
  std::vector<PeerProcess> out;
  if (domain < 0 || domain > kMaxDomainId) return out;
  std::set<unsigned> ports;
  for (int i = 0; i < kMaxParticipantsLimit; ++i) ports.insert(static_cast<unsigned>(7410 + 250 * domain + 2 * i));
  const std::set<unsigned long> inodes = InodesOfUdpPorts(ports);
  if (inodes.empty()) return out;
  const long self = static_cast<long>(getpid());
  std::map<long, PeerProcess> found;
  std::error_code ec;
  for (const auto& proc : std::filesystem::directory_iterator("/proc", ec)) {
    const std::string name = proc.path().filename().string();
    if (name.empty() || name.find_first_not_of("0123456789") != std::string::npos) continue;
    const long pid = std::atol(name.c_str());
    if (pid == self || found.count(pid)) continue;
    std::error_code fd_ec;
    for (const auto& fd : std::filesystem::directory_iterator(proc.path() / "fd", fd_ec)) {
      std::error_code link_ec;
      const std::string target = std::filesystem::read_symlink(fd.path(), link_ec).string();
      if (link_ec || target.rfind("socket:[", 0) != 0) continue;
      if (!inodes.count(std::strtoul(target.c_str() + 8, nullptr, 10))) continue;
      PeerProcess peer;
      peer.pid = pid;
      peer.host = ThisHost();
      peer.state = StateOf(pid);
      peer.command = CommandOf(pid);
      found.emplace(pid, std::move(peer));
      break;
    }
  }
  for (auto& [pid, peer] : found) out.push_back(std::move(peer));
  return out;
}

std::string PeerProcess::Describe() const {
  const std::string p = "process " + std::to_string(pid) + (command.empty() ? "" : " (" + command + ")") + " on this host";
  switch (state) {
    case State::kGone: return p + " is gone";
    case State::kStopped: return p + " is stopped (SIGSTOP?)";
    case State::kRunning: return p + " is running but silent (hung, or starved of CPU?)";
    case State::kUnknown: break;
  }
  if (!host.empty()) return "it runs on host '" + host + "': whether it is stopped, hung or gone cannot be told from here";
  return "its process cannot be looked at from here";
}

dds_entity_t MakeParticipantReader(dds_entity_t participant) {
  return dds_create_reader(participant, DDS_BUILTIN_TOPIC_DCPSPARTICIPANT, nullptr, nullptr);
}

std::vector<PeerProcess> ProcessesOfMatchedWriters(dds_entity_t reader, dds_entity_t participants) {
  std::vector<PeerProcess> out;
  dds_instance_handle_t writers[16];
  const dds_return_t n = dds_get_matched_publications(reader, writers, 16);
  if (n <= 0) return out;
  const std::string here = ThisHost();
  std::set<dds_instance_handle_t> seen;
  for (dds_return_t i = 0; i < std::min<dds_return_t>(n, 16); ++i) {
    dds_builtintopic_endpoint_t* ep = dds_get_matched_publication_data(reader, writers[i]);
    if (ep == nullptr) continue;
    const dds_instance_handle_t pp = ep->participant_instance_handle;
    dds_builtintopic_free_endpoint(ep);
    if (!seen.insert(pp).second) continue;
    PeerProcess peer;
    void* samples[1] = {nullptr};
    dds_sample_info_t info;
    if (participants > 0 && dds_read_instance(participants, samples, &info, 1, 1, pp) > 0) {
      const auto* data = static_cast<const dds_builtintopic_participant_t*>(samples[0]);
      peer.pid = std::atol(Property(data->qos, "__Pid").c_str());
      peer.host = Property(data->qos, "__Hostname");
      dds_return_loan(participants, samples, 1);
    }
    if (!peer.host.empty() && peer.host == here) peer.state = StateOf(peer.pid);
    out.push_back(peer);
  }
  return out;
}

}  // namespace cage::api::internal
