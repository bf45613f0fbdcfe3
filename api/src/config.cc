#include "cage/api/config.h"

#include "cage/kg/input.h"

namespace cage::api {

const std::string& LoopbackConfigXml() {
  // Measured on Cyclone DDS 0.10.2 (docs/service.md): without multicast the participant index
  // must be "auto" or nothing is discovered; the default MaxAutoParticipantIndex (9) is too
  // small for several clients; shared memory without a RouDi daemon blocks participant creation.
  // Loopback carries 64 KB datagrams: large fragments halve the round trip of big samples
  // (traced replies are tens of KB; ddsperf 60 KB ping/pong here: 109 -> 58 µs median).
  static const std::string kXml =
      "<CycloneDDS><Domain Id=\"any\">"
      "<General>"
      "<Interfaces><NetworkInterface name=\"lo\" multicast=\"false\"/></Interfaces>"
      "<AllowMulticast>false</AllowMulticast>"
      "<EnableMulticastLoopback>false</EnableMulticastLoopback>"
      "<MaxMessageSize>65500B</MaxMessageSize>"
      "<FragmentSize>62000B</FragmentSize>"
      "</General>"
      "<Discovery>"
      "<ParticipantIndex>auto</ParticipantIndex>"
      "<MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>"
      "<Peers><Peer Address=\"127.0.0.1\"/></Peers>"
      "</Discovery>"
      "<SharedMemory><Enable>false</Enable></SharedMemory>"
      "</Domain></CycloneDDS>";
  return kXml;
}

StatusOr<std::string> ResolveConfigXml(const std::string& arg) {
  if (arg.empty() || arg == "loopback") return LoopbackConfigXml();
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
