// cage::Status and cage::StatusOr<T> — errors as values, used by every CAGE module.
//
// Expected failures (bad input, unknown vocabulary, missing files, schema violations, solver
// failures, DDS return codes) are returned, never thrown. Third-party exceptions are caught at
// the call site and turned into a Status. Programmer errors may abort.
//
//   cage::StatusOr<int> ParsePort(std::string_view s);
//   auto port = ParsePort(text);
//   if (!port.ok()) return port.status();
//   Use(*port);
#pragma once

#include <cstdlib>
#include <optional>
#include <string>
#include <utility>

namespace cage {

enum class StatusCode {
  kOk = 0,
  kInvalidArgument,    // malformed input the caller can fix (syntax, NaN, sizes)
  kNotFound,           // unknown node / file / vocabulary term
  kAlreadyExists,
  kFailedPrecondition, // state does not allow the operation (e.g. no model loaded)
  kOutOfRange,         // a bound (max grasps, string length) exceeded
  kSchemaViolation,    // a triple breaks the schema (domain, range, literal type, cardinality)
  kParseError,         // a file or text could not be parsed (with file:line in the message)
  kDataLoss,           // corrupt or truncated file, checksum mismatch
  kIoError,            // the OS or SQLite failed
  kUnavailable,        // no server, server lost
  kDeadlineExceeded,   // timeout
  kInternal,           // a bug: should not happen
  kPermissionDenied,   // DDS Security: credentials refused, or the role may not do this
  kResourceExhausted,  // a limit of this machine was reached (e.g. no free DDS participant slot)
  kUnimplemented,      // the callee does not offer this operation (e.g. a backend that cannot teach)
};
// The last code (the wire accepts codes up to it; a later one reads as kInternal).
inline constexpr StatusCode kLastStatusCode = StatusCode::kUnimplemented;

// Stable lower-case name of a code ("invalid_argument"), used on the wire and in JSON.
const char* StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // ok
  Status(StatusCode code, std::string message) : code_(code), message_(std::move(message)) {}

  static Status Ok() { return Status(); }

  bool ok() const { return code_ == StatusCode::kOk; }
  StatusCode code() const { return code_; }
  const std::string& message() const { return message_; }
  // "invalid_argument: message" (or "ok").
  std::string ToString() const;

  // Returns a copy whose message is "context: message" (for adding file names, etc).
  Status WithContext(const std::string& context) const;

 private:
  StatusCode code_ = StatusCode::kOk;
  std::string message_;
};

inline Status InvalidArgumentError(std::string m) { return {StatusCode::kInvalidArgument, std::move(m)}; }
inline Status NotFoundError(std::string m) { return {StatusCode::kNotFound, std::move(m)}; }
inline Status AlreadyExistsError(std::string m) { return {StatusCode::kAlreadyExists, std::move(m)}; }
inline Status FailedPreconditionError(std::string m) { return {StatusCode::kFailedPrecondition, std::move(m)}; }
inline Status OutOfRangeError(std::string m) { return {StatusCode::kOutOfRange, std::move(m)}; }
inline Status SchemaViolationError(std::string m) { return {StatusCode::kSchemaViolation, std::move(m)}; }
inline Status ParseError(std::string m) { return {StatusCode::kParseError, std::move(m)}; }
inline Status DataLossError(std::string m) { return {StatusCode::kDataLoss, std::move(m)}; }
inline Status IoError(std::string m) { return {StatusCode::kIoError, std::move(m)}; }
inline Status UnavailableError(std::string m) { return {StatusCode::kUnavailable, std::move(m)}; }
inline Status DeadlineExceededError(std::string m) { return {StatusCode::kDeadlineExceeded, std::move(m)}; }
inline Status InternalError(std::string m) { return {StatusCode::kInternal, std::move(m)}; }
inline Status PermissionDeniedError(std::string m) { return {StatusCode::kPermissionDenied, std::move(m)}; }
inline Status ResourceExhaustedError(std::string m) { return {StatusCode::kResourceExhausted, std::move(m)}; }
inline Status UnimplementedError(std::string m) { return {StatusCode::kUnimplemented, std::move(m)}; }

// A value or an error. Accessing the value of an error aborts (programmer error).
template <typename T>
class [[nodiscard]] StatusOr {
 public:
  StatusOr(T value) : value_(std::move(value)) {}                      // NOLINT: implicit by design
  StatusOr(Status status) : status_(std::move(status)) {                // NOLINT: implicit by design
    if (status_.ok()) status_ = Status(StatusCode::kInternal, "StatusOr constructed from ok Status");
  }

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }

  T& value() & { Check(); return *value_; }
  const T& value() const& { Check(); return *value_; }
  T&& value() && { Check(); return std::move(*value_); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  T&& operator*() && { return std::move(*this).value(); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }

 private:
  void Check() const {
    if (!value_) std::abort();
  }
  Status status_;
  std::optional<T> value_;
};

}  // namespace cage

#define CAGE_STATUS_CONCAT_INNER_(a, b) a##b
#define CAGE_STATUS_CONCAT_(a, b) CAGE_STATUS_CONCAT_INNER_(a, b)

// Returns the Status from the enclosing function if `expr` is not ok.
#define CAGE_RETURN_IF_ERROR(expr)              \
  do {                                          \
    ::cage::Status cage_status_ = (expr);       \
    if (!cage_status_.ok()) return cage_status_; \
  } while (0)

// `CAGE_ASSIGN_OR_RETURN(auto x, F());` — declares x from a StatusOr or returns its error.
#define CAGE_ASSIGN_OR_RETURN(lhs, expr) \
  CAGE_ASSIGN_OR_RETURN_IMPL_(CAGE_STATUS_CONCAT_(cage_statusor_, __LINE__), lhs, expr)
#define CAGE_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                \
  if (!tmp.ok()) return tmp.status();               \
  lhs = std::move(tmp).value()
