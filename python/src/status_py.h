// cage::python — turning cage::Status into the Python exception of its code (cage/errors.py).
//
//   Ranker r = Unwrap(embeddings::Ranker::FromModel(...));   // throws cage.<Code>Error
//   ThrowIfError(store.Apply(batch));
//
// ThrowStatus must be called with the GIL held (pybind11's translator raises the exception when
// the C++ exception reaches the binding boundary).
#pragma once

#include <string>
#include <utility>

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>  // in every file of the module: one conversion of std types

#include "cage/kg/status.h"

namespace cage::python {

// The C++ exception that carries a Status to the binding boundary.
struct StatusError {
  Status status;
};

[[noreturn]] inline void ThrowStatus(Status status) { throw StatusError{std::move(status)}; }
inline void ThrowIfError(const Status& status) {
  if (!status.ok()) ThrowStatus(status);
}
template <typename T>
T Unwrap(StatusOr<T>&& result) {
  if (!result.ok()) ThrowStatus(result.status());
  return std::move(result).value();
}
// A caller mistake found by the binding itself (a dtype, a shape, a missing argument).
[[noreturn]] inline void ThrowInvalid(std::string message) { ThrowStatus(InvalidArgumentError(std::move(message))); }

// Imports cage.errors and registers the translator of StatusError.
void RegisterErrors(pybind11::module_& m);

}  // namespace cage::python
