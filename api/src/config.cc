#include "cage/api/config.h"

#include <cstdlib>

#include "cage/kg/input.h"

namespace cage::api {

Status CheckMaxParticipants(int n) {
  if (n < 2 || n > kMaxParticipantsLimit)
    return InvalidArgumentError("max participants " + std::to_string(n) + ": must be in [2, " +
                                std::to_string(kMaxParticipantsLimit) + "]");
  return Status::Ok();
}

StatusOr<int> ResolveMaxParticipants(int max_participants) {
  if (max_participants > 0) {
    CAGE_RETURN_IF_ERROR(CheckMaxParticipants(max_participants));
    return max_participants;
  }
  const char* env = std::getenv("CAGE_DDS_MAX_PARTICIPANTS");
  if (env == nullptr || *env == '\0') return kDefaultMaxParticipants;
  char* end = nullptr;
  const long n = std::strtol(env, &end, 10);
  if (*end != '\0' || n < 2 || n > kMaxParticipantsLimit)
    return InvalidArgumentError(std::string("CAGE_DDS_MAX_PARTICIPANTS=") + env + ": must be an integer in [2, " +
                                std::to_string(kMaxParticipantsLimit) + "]");
  return static_cast<int>(n);
}

std::string LoopbackConfigXml(int max_participants) {
  auto n = ResolveMaxParticipants(max_participants);
  const int slots = n.ok() ? *n : kDefaultMaxParticipants;
  // Measured on Cyclone DDS 0.10.2 (docs/service.md): without multicast the participant index
  // must be "auto" or nothing is discovered; the default MaxAutoParticipantIndex (9) is too
  // small for several clients; shared memory without a RouDi daemon blocks participant creation.
  // Loopback carries 64 KB datagrams: large fragments halve the round trip of big samples
  // (traced replies are tens of KB; ddsperf 60 KB ping/pong here: 109 -> 58 µs median).
  // N slots: MaxAutoParticipantIndex N. (Cyclone 0.10.2 hands out indices 0 .. N-1 only: its
  // search loop steps past the last one before checking it; measured.)
  return "<CycloneDDS><Domain Id=\"any\">"
      "<General>"
      "<Interfaces><NetworkInterface name=\"lo\" multicast=\"false\"/></Interfaces>"
      "<AllowMulticast>false</AllowMulticast>"
      "<EnableMulticastLoopback>false</EnableMulticastLoopback>"
      "<MaxMessageSize>65500B</MaxMessageSize>"
      "<FragmentSize>62000B</FragmentSize>"
      "</General>"
      "<Discovery>"
      "<ParticipantIndex>auto</ParticipantIndex>"
      "<MaxAutoParticipantIndex>" + std::to_string(slots) + "</MaxAutoParticipantIndex>"
      "<Peers><Peer Address=\"127.0.0.1\"/></Peers>"
      "</Discovery>"
      "<SharedMemory><Enable>false</Enable></SharedMemory>"
      "</Domain></CycloneDDS>";
}

StatusOr<std::string> ResolveConfigXml(const std::string& arg, int max_participants) {
  if (arg.empty() || arg == "loopback") {
    CAGE_ASSIGN_OR_RETURN(const int slots, ResolveMaxParticipants(max_participants));
    return LoopbackConfigXml(slots);
  }
  if (arg == "default") return std::string();
  if (arg.front() == '<') return arg;
  return kg::ReadInputFile(arg, kg::InputKind::kConfig);
}

Status CheckDomainId(int domain) {
  if (domain < 0 || domain > kMaxDomainId) {
    return InvalidArgumentError("domain id " + std::to_string(domain) + ": must be in [0, " +
                                std::to_string(kMaxDomainId) + "]");
  }
  return Status::Ok();
}

}  // namespace cage::api
