// The local graph inspector behind `cage inspect` (docs/inspector.md): one HTTP server
// (cpp-httplib) serving the SPARQL 1.1 Protocol at /sparql, the web inspector's pages and the
// JSON they read (/api/...), over one store.
//
//   auto server = InspectServer::Start(store, {.host = "127.0.0.1", .port = 8080});
//   if (!server.ok()) ...;            // kInvalidArgument (options), kUnavailable (cannot bind)
//   ... (*server)->port() ...;       // the bound port (options.port 0: any free one)
//   (*server)->Stop();                // cancels running queries, closes, joins
//
// Guarantees: it binds a loopback address unless `allow_remote`; the request line (8 KiB: 414),
// each header line (8 KiB) and the body (`max_body_bytes`: 413) are bounded; a connection idle
// or slow past `io_timeout` is closed; one request per connection, at most 16 connections served
// at once (others wait); every query runs under a QueryBudget (rows scanned,
// `query_max_time`, cancelled by Stop); nothing writes to the store unless `writable`, and then
// only POST /store (RDF added as one validated batch). No handler can throw past the server:
// every failure is an HTTP status with a text/plain message.
//
// Thread safety: Start and Stop from one thread; requests are served on the server's pool.
#pragma once

#include <chrono>
#include <cstddef>
#include <memory>
#include <string>

#include "cage/kg/query.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::inspect {

struct InspectOptions {
  std::string host = "127.0.0.1";  // the address to bind
  int port = 8080;                 // 0: any free port
  bool allow_remote = false;       // binding a non-loopback address needs this
  bool writable = false;           // offer POST /store (adding RDF); otherwise nothing writes
  size_t max_body_bytes = 1 << 20;                   // a POST body (413 above)
  std::chrono::milliseconds io_timeout{5000};        // reading a request, writing a reply
  size_t query_max_rows_scanned = kg::QueryBudget::kDefaultMaxRowsScanned;
  std::chrono::milliseconds query_max_time{10000};   // per SPARQL query
  size_t max_result_rows = 100000;                   // rows of one SPARQL answer (then truncated)

  // Ok, or kInvalidArgument naming the option (a port out of range, a non-loopback host
  // without allow_remote, zero bounds).
  Status Validate() const;
};

// True for 127.0.0.0/8, ::1 and "localhost".
bool IsLoopbackHost(const std::string& host);

class InspectServer {
 public:
  static StatusOr<std::unique_ptr<InspectServer>> Start(kg::TripleStore& store, const InspectOptions& options);
  ~InspectServer();  // Stop()
  InspectServer(const InspectServer&) = delete;
  InspectServer& operator=(const InspectServer&) = delete;

  int port() const;
  std::string url() const;  // "http://127.0.0.1:8080/"
  void Stop();

  class Impl;

 private:
  explicit InspectServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace cage::inspect
