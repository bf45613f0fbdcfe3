// What a client can tell about the process behind a matched server (internal to cage_api).
//
// DDS sees a server whose liveliness lapsed the same way whether the process was killed,
// stopped (SIGSTOP), or is hung: no more messages. Cyclone DDS puts each participant's pid and
// host name in its discovery data (participant properties "__Pid" and "__Hostname"); when the
// server runs on this host (same host name, same pid namespace), its process can be looked at:
// gone (or a zombie), stopped, or running. That is what lets the client say "lost" only for a
// server that is gone and "not answering" for one that is there but silent.
//
//   std::vector<PeerProcess> peers = ProcessesOfMatchedWriters(reply_reader, builtin_reader);
//
// A server stopped before a client starts never answers the client's discovery, so DDS shows
// the client nothing at all. Its participant slot still shows: with Cyclone's default port
// mapping (PortBase 7400, DomainGain 250, ParticipantGain 2, discovery unicast offset 10 — the
// loopback configuration keeps them), the process holding participant index i of domain d has
// UDP port 7410 + 250 d + 2 i bound. ProcessesHoldingSlots finds those processes of this host
// (/proc/net/udp, then /proc/<pid>/fd) and their state, so "no server" can say that a stopped
// process of the domain is there.
//
//   for (const PeerProcess& p : ProcessesHoldingSlots(domain)) if (p.state == kStopped) ...
//
// Thread safety: as the DDS calls it makes (any thread).
#pragma once

#include <dds/dds.h>

#include <string>
#include <vector>

namespace cage::api::internal {

struct PeerProcess {
  enum class State { kUnknown, kRunning, kStopped, kGone };
  State state = State::kUnknown;  // kUnknown: another host, or no pid published
  long pid = 0;
  std::string host;
  std::string command;  // its command line, cut (ProcessesHoldingSlots only)
  // "process 1234 on this host is stopped (SIGSTOP?)", "it runs on host 'robot-2'", ...
  std::string Describe() const;
};

// A reader on DDS_BUILTIN_TOPIC_DCPSPARTICIPANT of `participant` (where the properties are read).
dds_entity_t MakeParticipantReader(dds_entity_t participant);

// The processes of the participants whose writers `reader` is matched with (one per
// participant), looked up in `participants` (MakeParticipantReader).
std::vector<PeerProcess> ProcessesOfMatchedWriters(dds_entity_t reader, dds_entity_t participants);

// The processes of this host, other than this one, that hold a participant slot (index
// 0 .. kMaxParticipantsLimit - 1) of DDS domain `domain`, by pid; each with its state and command.
std::vector<PeerProcess> ProcessesHoldingSlots(int domain);

}  // namespace cage::api::internal
