// cage.Client: rank, explain, query, teach and status over DDS against a `cage serve`
// (api/include/cage/api/client.h). Every call waits for its reply without the GIL.
#include <chrono>
#include <mutex>

#include <pybind11/stl.h>

#include "arrays.h"
#include "cage/api/client.h"
#include "cage/api/config.h"
#include "cage/api/security.h"
#include "cage/api/teach.h"
#include "status_py.h"
#include "store_py.h"

namespace cage::python {

namespace py = pybind11;
using Ms = std::chrono::milliseconds;

namespace {

struct ClientHandle {
  // Shared with the calls in flight: close() in one thread while another waits for a reply
  // leaves the waiting call its client, destroyed when it returns.
  std::shared_ptr<api::Client> client;
  int timeout_ms = 2000;
  int domain = 0;
};

std::unique_ptr<ClientHandle> Connect(int domain, const std::string& config, const std::string& security,
                                      const std::string& role, int max_participants, int timeout_ms,
                                      bool validate_before_sending) {
  ThrowIfError(api::CheckDomainId(domain));
  if (timeout_ms <= 0) ThrowInvalid("Client: timeout_ms must be > 0, got " + std::to_string(timeout_ms));
  api::ClientOptions options;
  options.dds.domain = domain;
  options.dds.config_xml = Unwrap(api::ResolveConfigXml(config, max_participants));
  if (!security.empty()) options.dds.security = Unwrap(api::ResolveSecurity(security, role));
  else if (!role.empty()) ThrowInvalid("Client: role= goes with security= (the folder made by `cage security init`)");
  options.validate_before_sending = validate_before_sending;
  auto h = std::make_unique<ClientHandle>();
  h->timeout_ms = timeout_ms;
  h->domain = domain;
  py::gil_scoped_release nogil;
  h->client = Unwrap(api::Client::Connect(options));
  return h;
}

// The client of a call, taken with the GIL held (see ClientHandle::client).
std::shared_ptr<api::Client> Live(const ClientHandle& h) {
  if (!h.client) ThrowStatus(FailedPreconditionError("the client is closed"));
  return h.client;
}

Ms CheckedMs(int ms, const char* what, bool positive) {
  if (positive ? ms <= 0 : ms < 0)
    ThrowInvalid(std::string(what) + " must be " + (positive ? "> 0" : ">= 0") + ", got " + std::to_string(ms));
  return Ms(ms);
}

// The timeout of one call: timeout_ms= if given (and removed from the request's keywords).
Ms TakeTimeout(const ClientHandle& h, py::kwargs* kw) {
  int ms = h.timeout_ms;
  if (kw->contains("timeout_ms")) {
    py::object v = (*kw)["timeout_ms"];
    PyDict_DelItemString(kw->ptr(), "timeout_ms");
    if (!v.is_none()) {
      if (!py::isinstance<py::int_>(v) || py::isinstance<py::bool_>(v))
        ThrowInvalid("timeout_ms must be an int (milliseconds), got " + std::string(py::str(py::type::handle_of(v).attr("__name__"))));
      ms = v.cast<int>();
    }
  }
  return CheckedMs(ms, "timeout_ms", true);
}

// Over DDS the client has no graph: stored grasps are the server's to expand, all of them.
RankCall RemoteCall(const py::kwargs& kw, const char* where) {
  RankCall call = RequestFromKwargs(kw, where);
  if (!call.stored_ids.empty())
    ThrowInvalid(std::string(where) +
                 ": a list of stored grasp ids needs the graph; over DDS give grasps=None to rank every stored "
                 "grasp of the object, or rank offline with cage.Ranker");
  return call;
}

int LabelOf(const py::handle& v) {
  if (py::isinstance<py::str>(v)) return Unwrap(api::ParseTeachLabel(v.cast<std::string>()));
  if (py::isinstance<py::int_>(v)) return v.cast<int>();
  ThrowInvalid("Client.teach: label must be -1, 0, 1 or \"unsuitable\", \"neutral\", \"suitable\"");
}

py::dict ReplicaDict(const api::ReplicaInfo& r) {
  py::dict d;
  d["name"] = r.name;
  d["model_version"] = r.model_version;
  d["store"] = r.store;
  d["host"] = r.host;
  d["pid"] = r.pid;
  d["started_unix_ms"] = r.started_unix_ms;
  d["rank_requests"] = r.rank_requests;
  d["explain_requests"] = r.explain_requests;
  d["query_requests"] = r.query_requests;
  d["other_replicas_requests"] = r.other_replicas_requests;
  d["alive"] = r.alive;
  return d;
}

}  // namespace

void RegisterClient(py::module_& m) {
  py::class_<ClientHandle>(m, "Client", R"(A client of a CAGE server (`cage serve`) over DDS.

    client = cage.Client(domain=7)                          # loopback configuration
    client = cage.Client(domain=7, security="pki", role="robot")
    client.wait_for_server(2000)
    result = client.rank(task="pour", object="cage:perceived_mug_1")

Calls return within their timeout (timeout_ms=, default the client's) plus a few ms; errors raise
the cage.Error subclass of their code: cage.UnavailableError (no server, server lost),
cage.DeadlineExceededError (no reply in time), cage.PermissionDeniedError (DDS Security), or
the server's error reply (cage.NotFoundError for unknown vocabulary, ...). The GIL is released
while a call waits. Calls of one client are serialised; use one client per thread to send in
parallel.)")
      .def(py::init(&Connect), py::arg("domain") = api::kDefaultDomain, py::kw_only(), py::arg("config") = "loopback",
           py::arg("security") = "", py::arg("role") = "", py::arg("max_participants") = 0, py::arg("timeout_ms") = 2000,
           py::arg("validate_before_sending") = true,
           R"(Joins DDS domain `domain` (0..232). config: "loopback" (lo only, as `cage serve` uses by
default), "default" (Cyclone's own / CYCLONEDDS_URI), inline XML or an XML file. security: a
folder made by `cage security init` (or a profile), with role ("robot", "operator", ...).
timeout_ms: the default timeout of every call.)")
      .def(
          "wait_for_server",
          [](ClientHandle& h, int timeout_ms) {
            const Ms timeout = CheckedMs(timeout_ms, "timeout_ms", false);
            auto c = Live(h);
            py::gil_scoped_release nogil;
            ThrowIfError(c->WaitForServer(timeout));
          },
          py::arg("timeout_ms") = 2000, "Returns once a server is matched; cage.UnavailableError after timeout_ms.")
      .def_property_readonly("server_available", [](const ClientHandle& h) { return Live(h)->ServerAvailable(); })
      .def(
          "rank",
          [](ClientHandle& h, py::kwargs kw) {
            const Ms timeout = TakeTimeout(h, &kw);
            RankCall call = RemoteCall(kw, "Client.rank");
            embeddings::RankReply reply;
            {
              auto c = Live(h);
              py::gil_scoped_release nogil;
              reply = Unwrap(c->Rank(call.request, timeout));
            }
            std::vector<std::string> candidates;
            for (auto& g : call.request.grasps) candidates.push_back(std::move(g.id));
            return std::make_unique<RankResult>(std::move(reply), std::move(candidates));
          },
          (std::string("rank(*, timeout_ms=None, **request) -> RankResult\n\nRanks a request on the server (as "
                       "Ranker.rank does offline). With an object's stored\ngrasps (grasps=None) the candidates are "
                       "the reply's grasps, best first.\n\n") +
           RankArgumentsDoc())
              .c_str())
      .def(
          "explain",
          [](ClientHandle& h, const std::string& grasp_id, py::kwargs kw) {
            const Ms timeout = TakeTimeout(h, &kw);
            RankCall call = RemoteCall(kw, "Client.explain");
            embeddings::ExplainReply reply;
            {
              auto c = Live(h);
              py::gil_scoped_release nogil;
              reply = Unwrap(c->Explain(call.request, grasp_id, timeout));
            }
            py::dict d = RankedGraspToDict(reply.grasp);
            d["model_version"] = reply.model_version;
            return d;
          },
          py::arg("grasp_id"),
          (std::string("explain(grasp_id, *, timeout_ms=None, **request) -> dict\n\nOne grasp's full trace from the "
                       "server (as Ranker.explain).\n\n") +
           RankArgumentsDoc())
              .c_str())
      .def(
          "query",
          [](ClientHandle& h, const std::string& pattern, size_t limit, std::optional<int> timeout_ms) {
            const Ms timeout = CheckedMs(timeout_ms.value_or(h.timeout_ms), "timeout_ms", true);
            kg::QueryResult result;
            {
              auto c = Live(h);
              py::gil_scoped_release nogil;
              result = Unwrap(c->Query(pattern, limit, timeout));
            }
            return QueryRows(result);
          },
          py::arg("pattern"), py::kw_only(), py::arg("limit") = 0, py::arg("timeout_ms") = py::none(),
          "A graph query on the server's graph (Store.query's language and rows); limit 0 = the server's cap.")
      .def(
          "teach",
          [](ClientHandle& h, const std::string& object, const std::string& task, const std::string& grasp,
             const py::object& label, const std::string& state, const std::string& by, const std::string& teach_id,
             std::optional<int> timeout_ms) {
            api::TeachRequest t{.teach_id = teach_id, .object = object, .task = task, .state = state, .grasp = grasp,
                                .label = LabelOf(label), .by = by};
            const Ms timeout = CheckedMs(timeout_ms.value_or(h.timeout_ms), "timeout_ms", true);
            api::TeachAck ack;
            {
              auto c = Live(h);
              py::gil_scoped_release nogil;
              ack = Unwrap(c->Teach(t, timeout));
            }
            py::dict d;
            d["teach_id"] = ack.teach_id;
            d["label_node"] = ack.label_node;
            d["context_node"] = ack.context_node;
            d["created_context"] = ack.created_context;
            d["repeated"] = ack.repeated;
            d["taught_at"] = ack.taught_at;
            d["labels_taught"] = ack.labels_taught;
            return d;
          },
          py::arg("object"), py::arg("task"), py::arg("grasp"), py::arg("label"), py::kw_only(), py::arg("state") = "",
          py::arg("by") = "", py::arg("teach_id") = "", py::arg("timeout_ms") = py::none(),
          R"(Teaches one label (docs/service.md, "Teach"): `grasp` of the stored `object` is
label (1 / "suitable", 0 / "neutral", -1 / "unsuitable") for `task` (and `state`). Returns
once the server has committed it: {teach_id, label_node, context_node, created_context,
repeated, taught_at, labels_taught}. Give a teach_id of your own to make retries safe.)")
      .def(
          "status",
          [](ClientHandle& h, int settle_ms) {
            std::vector<api::ReplicaInfo> replicas;
            const Ms settle = CheckedMs(settle_ms, "settle_ms", false);
            {
              auto c = Live(h);
              py::gil_scoped_release nogil;
              replicas = c->Replicas(settle);
            }
            py::list out;
            for (const auto& r : replicas) out.append(ReplicaDict(r));
            return out;
          },
          py::arg("settle_ms") = 500,
          "The live servers (replicas) as their statuses show them, after waiting up to settle_ms: dicts\n"
          "{name, model_version, store, host, pid, started_unix_ms, rank_requests, ..., alive} (`cage status`).")
      .def_property_readonly("last_replica", [](const ClientHandle& h) { return Live(h)->last_replica(); })
      .def_property_readonly("id", [](const ClientHandle& h) { return Live(h)->id(); })
      .def_property_readonly("domain", [](const ClientHandle& h) { return h.domain; })
      .def("close", [](ClientHandle& h) {
        std::shared_ptr<api::Client> c = std::move(h.client);  // with the GIL: calls copy it with it
        py::gil_scoped_release nogil;
        c.reset();  // leaves DDS now, or when the last call in flight returns
      }, "Leaves DDS now (also done when the client is garbage-collected); later calls raise\n"
         "cage.FailedPreconditionError.")
      .def("__enter__", [](py::object self) { return self; })
      .def("__exit__", [](ClientHandle& h, py::args) {
        std::shared_ptr<api::Client> c = std::move(h.client);
        py::gil_scoped_release nogil;
        c.reset();
      });

  // The baseline of python/bench/rank_timing.py: the same request ranked `iterations` times by
  // api::Client::Rank in a C++ loop over this client. Returns seconds per call.
  m.def(
      "_native_client_rank_seconds",
      [](ClientHandle& h, int iterations, py::kwargs kw) {
        const Ms timeout = TakeTimeout(h, &kw);
        RankCall call = RemoteCall(kw, "_native_client_rank_seconds");
        auto c = Live(h);
        py::gil_scoped_release nogil;
        const auto t0 = std::chrono::steady_clock::now();
        for (int i = 0; i < iterations; ++i) Unwrap(c->Rank(call.request, timeout));
        return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / std::max(1, iterations);
      },
      py::arg("client"), py::arg("iterations"));
}

}  // namespace cage::python
