// The inspector's HTTP server (inspect_server.h) on cpp-httplib: the SPARQL 1.1 Protocol at
// /sparql (query via GET or POST, form-encoded or application/sparql-query; the result format
// by the Accept header or `format`), the pages' JSON at /api/..., the pages and their assets
// (built into the binary, inspect_assets.h) everywhere else.
#include "inspect_server.h"

// Debian's cpp-httplib is a compiled library: its bounds on the request line (8,192 bytes: 414
// above) and on each header line (8,192) are the ones it was built with.
#include <httplib.h>

#include <arpa/inet.h>

#include <atomic>
#include <nlohmann/json.hpp>
#include <thread>

#include "cage/kg/rdf_io.h"
#include "cage/kg/sparql.h"
#include "inspect_api.h"
#include "inspect_assets.h"

namespace cage::inspect {
namespace {

constexpr size_t kThreads = 16;  // connections served at once (more wait for a thread)

int HttpStatusFor(const Status& s) {
  switch (s.code()) {
    case StatusCode::kInvalidArgument:
    case StatusCode::kParseError:
    case StatusCode::kSchemaViolation: return 400;
    case StatusCode::kNotFound: return 404;
    case StatusCode::kPermissionDenied: return 403;
    case StatusCode::kFailedPrecondition: return 409;
    case StatusCode::kOutOfRange:
    case StatusCode::kDeadlineExceeded:
    case StatusCode::kUnavailable: return 503;  // the query's bound, or the server stopping
    case StatusCode::kUnimplemented: return 501;
    default: return 500;
  }
}

// The reply's body, sent as it is. (cpp-httplib compresses a body given with set_content for a
// client that accepts brotli, at brotli's slowest setting: 1.2-3.3 s for cytoscape.min.js, per
// request. A body of known length from a content provider is sent uncompressed; on loopback
// compression saves nothing.)
void Body(httplib::Response& res, std::string body, const std::string& type) {
  auto shared = std::make_shared<const std::string>(std::move(body));
  res.set_content_provider(shared->size(), type, [shared](size_t offset, size_t length, httplib::DataSink& sink) {
    return sink.write(shared->data() + offset, length);
  });
}
void Body(httplib::Response& res, std::string_view static_body, const std::string& type) {
  res.set_content_provider(static_body.size(), type, [static_body](size_t offset, size_t length, httplib::DataSink& sink) {
    return sink.write(static_body.data() + offset, length);
  });
}

void Error(httplib::Response& res, const Status& s) {
  res.status = HttpStatusFor(s);
  Body(res, s.ToString() + "\n", "text/plain; charset=utf-8");
}

void Json(httplib::Response& res, const StatusOr<std::string>& json) {
  if (!json.ok()) return Error(res, json.status());
  Body(res, *json, "application/json");
}

std::string Param(const httplib::Request& req, const char* name) {
  return req.has_param(name) ? req.get_param_value(name) : std::string();
}

// The results format a SPARQL request asks for: `format` (json, csv, tsv) first, then Accept.
std::string ResultsFormat(const httplib::Request& req) {
  const std::string format = Param(req, "format");
  if (!format.empty()) return format;
  const std::string accept = req.get_header_value("Accept");
  if (accept.find("text/csv") != std::string::npos) return "csv";
  if (accept.find("text/tab-separated-values") != std::string::npos) return "tsv";
  return "json";
}

}  // namespace

bool IsLoopbackHost(const std::string& host) {
  if (host == "localhost" || host == "::1") return true;
  in_addr addr{};
  if (inet_pton(AF_INET, host.c_str(), &addr) != 1) return false;
  return (ntohl(addr.s_addr) >> 24) == 127;
}

Status InspectOptions::Validate() const {
  if (port < 0 || port > 65535) return InvalidArgumentError("port " + std::to_string(port) + ": must be in [0, 65535]");
  if (host.empty()) return InvalidArgumentError("host: empty");
  if (!IsLoopbackHost(host) && !allow_remote)
    return InvalidArgumentError("host " + host + " is not a loopback address: the inspector serves every fact of the store "
                                "to whoever connects; bind 127.0.0.1, or pass --allow-remote to mean it");
  if (max_body_bytes == 0) return InvalidArgumentError("max_body_bytes: must be > 0");
  if (io_timeout.count() <= 0) return InvalidArgumentError("io_timeout: must be > 0");
  if (query_max_time.count() <= 0) return InvalidArgumentError("query_max_time: must be > 0");
  if (max_result_rows == 0) return InvalidArgumentError("max_result_rows: must be > 0");
  return Status::Ok();
}

class InspectServer::Impl {
 public:
  Impl(kg::TripleStore& store, const InspectOptions& options) : store_(store), options_(options), ranking_(store) {}

  Status Start() {
    CAGE_RETURN_IF_ERROR(options_.Validate());
    const auto io = options_.io_timeout;
    http_.set_read_timeout(static_cast<time_t>(io.count() / 1000), static_cast<time_t>((io.count() % 1000) * 1000));
    http_.set_write_timeout(static_cast<time_t>(io.count() / 1000), static_cast<time_t>((io.count() % 1000) * 1000));
    // One request per connection: cpp-httplib holds a pool thread for as long as a connection
    // lives, so a browser's idle keep-alive connections would leave later requests waiting for
    // a thread (measured: every page took ~1.4 s instead of milliseconds).
    http_.set_keep_alive_max_count(1);
    http_.set_payload_max_length(options_.max_body_bytes);
    http_.new_task_queue = [] { return new httplib::ThreadPool(kThreads); };
    http_.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
      Error(res, InternalError("the request failed inside the server"));
    });
    Routes();
    const int port = options_.port == 0 ? http_.bind_to_any_port(options_.host)
                                        : (http_.bind_to_port(options_.host, options_.port) ? options_.port : -1);
    if (port < 0)
      return UnavailableError("cannot listen on " + options_.host + ":" + std::to_string(options_.port) +
                              " (in use, or not an address of this machine)");
    port_ = port;
    thread_ = std::thread([this] { http_.listen_after_bind(); });
    return Status::Ok();
  }

  void Stop() {
    if (!thread_.joinable()) return;
    stopping_ = true;  // running queries see it as their cancel flag
    http_.stop();
    thread_.join();
  }

  int port() const { return port_; }
  const InspectOptions& options() const { return options_; }

 private:
  kg::QueryBudget Budget() const {
    kg::QueryBudget b;
    b.max_rows_scanned = options_.query_max_rows_scanned;
    b.deadline = std::chrono::steady_clock::now() + options_.query_max_time;
    b.deadline_source = "the server's query time bound (" + std::to_string(options_.query_max_time.count()) + " ms)";
    b.cancel = &stopping_;
    return b;
  }

  void Sparql(const std::string& query, const httplib::Request& req, httplib::Response& res) {
    if (query.empty()) return Error(res, InvalidArgumentError("no query: send it as the `query` parameter (SPARQL 1.1 Protocol)"));
    const std::string format = ResultsFormat(req);
    if (format != "json" && format != "csv" && format != "tsv")
      return Error(res, InvalidArgumentError("format " + format + ": json, csv or tsv"));
    StatusOr<kg::SparqlResult> result = InternalError("not run");
    {
      const auto reading = store_.LockForReading();
      result = kg::RunSparql(store_, query, options_.max_result_rows, Budget());
    }
    if (!result.ok()) return Error(res, result.status());
    if (format == "csv") Body(res, result->ToCsv(), "text/csv; charset=utf-8");
    else if (format == "tsv") Body(res, result->ToTsv(), "text/tab-separated-values; charset=utf-8");
    else Body(res, result->ToJson(), "application/sparql-results+json");
    if (result->truncated) res.set_header("X-Cage-Truncated", std::to_string(options_.max_result_rows));
  }

  void Routes() {
    http_.Get("/sparql", [this](const httplib::Request& req, httplib::Response& res) {
      Sparql(Param(req, "query"), req, res);
    });
    http_.Post("/sparql", [this](const httplib::Request& req, httplib::Response& res) {
      const std::string type = req.get_header_value("Content-Type");
      if (req.has_param("update") || type.find("application/sparql-update") != std::string::npos)
        return Error(res, PermissionDeniedError("SPARQL Update is not accepted: this endpoint only answers queries"));
      if (type.find("application/sparql-query") != std::string::npos) return Sparql(req.body, req, res);
      if (type.find("application/x-www-form-urlencoded") != std::string::npos) {
        httplib::Params form;
        httplib::detail::parse_query_text(req.body, form);
        auto it = form.find("query");
        return Sparql(it != form.end() ? it->second : Param(req, "query"), req, res);
      }
      Error(res, InvalidArgumentError("POST /sparql takes application/sparql-query or application/x-www-form-urlencoded "
                                      "(got '" + type + "')"));
    });
    http_.Get("/api/search", [this](const httplib::Request& req, httplib::Response& res) {
      const auto reading = store_.LockForReading();
      Json(res, SearchJson(store_, Param(req, "q"), 100));
    });
    http_.Get("/api/node", [this](const httplib::Request& req, httplib::Response& res) {
      const auto reading = store_.LockForReading();
      Json(res, NodeJson(store_, Param(req, "id")));
    });
    http_.Get("/api/graph", [this](const httplib::Request& req, httplib::Response& res) {
      int depth = 1;
      size_t max = 150;
      try {
        if (req.has_param("depth")) depth = std::stoi(Param(req, "depth"));
        if (req.has_param("max")) max = std::stoul(Param(req, "max"));
      } catch (const std::exception&) {
        return Error(res, InvalidArgumentError("depth and max are integers"));
      }
      const auto reading = store_.LockForReading();
      Json(res, GraphJson(store_, Param(req, "id"), depth, max));
    });
    http_.Get("/api/context", [this](const httplib::Request& req, httplib::Response& res) {
      const auto reading = store_.LockForReading();
      Json(res, ranking_.Json(Param(req, "id"), Param(req, "model")));
    });
    http_.Get("/api/models", [this](const httplib::Request&, httplib::Response& res) {
      const auto reading = store_.LockForReading();
      Json(res, ModelsJson(store_));
    });
    http_.Get("/api/info", [this](const httplib::Request&, httplib::Response& res) {
      const auto reading = store_.LockForReading();
      Body(res, nlohmann::json{{"store", store_.location()}, {"triples", store_.size()}, {"writable", options_.writable}}.dump(),
           "application/json");
    });
    if (options_.writable) {
      // The only write: RDF (Turtle or N-Triples) added to the store as one validated batch.
      http_.Post("/store", [this](const httplib::Request& req, httplib::Response& res) {
        const std::string type = req.get_header_value("Content-Type");
        const kg::RdfFormat format = type.find("n-triples") != std::string::npos ? kg::RdfFormat::kNTriples : kg::RdfFormat::kTurtle;
        auto summary = kg::ImportRdfString(store_, req.body, format, "POST /store",
                                           {kg::Origin::kAsserted, "cage inspect POST /store"});
        if (!summary.ok()) return Error(res, summary.status());
        Body(res, "{\"added\": " + std::to_string(summary->added) + ", \"unchanged\": " +
                            std::to_string(summary->unchanged) + "}", "application/json");
      });
    }
    auto refuse = [this](const httplib::Request& req, httplib::Response& res) {
      Error(res, PermissionDeniedError(req.method + " " + req.path + ": the inspector is read-only" +
                                       (options_.writable ? " except POST /store" : " (start it with --writable for POST /store)")));
      res.status = 405;
    };
    for (const char* path : {"/sparql", "/store", "/api/.*", "/.*"}) {
      http_.Put(path, refuse);
      http_.Delete(path, refuse);
      http_.Patch(path, refuse);
    }
    if (!options_.writable) http_.Post("/store", refuse);
    http_.Get("/.*", [](const httplib::Request& req, httplib::Response& res) {
      const Asset* asset = FindAsset(req.path == "/" ? "/index.html" : req.path);
      if (!asset) return Error(res, NotFoundError("no page " + req.path));
      Body(res, asset->body, std::string(asset->content_type));
      res.set_header("Cache-Control", "no-cache");
    });
  }

  kg::TripleStore& store_;
  const InspectOptions options_;
  ContextRanking ranking_;
  httplib::Server http_;
  std::thread thread_;
  std::atomic<bool> stopping_{false};
  int port_ = 0;
};

StatusOr<std::unique_ptr<InspectServer>> InspectServer::Start(kg::TripleStore& store, const InspectOptions& options) {
  auto impl = std::make_unique<Impl>(store, options);
  CAGE_RETURN_IF_ERROR(impl->Start());
  return std::unique_ptr<InspectServer>(new InspectServer(std::move(impl)));
}

InspectServer::InspectServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
InspectServer::~InspectServer() { Stop(); }
int InspectServer::port() const { return impl_->port(); }
std::string InspectServer::url() const {
  const std::string& host = impl_->options().host;
  return "http://" + (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" + std::to_string(port()) + "/";
}
void InspectServer::Stop() { impl_->Stop(); }

}  // namespace cage::inspect
