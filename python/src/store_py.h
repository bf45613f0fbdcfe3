// cage::python — the store a Python cage.Store wraps, shared with the rankers made from it.
//
// The C++ TripleStore may be read concurrently but not read while it is written
// (triple_store.h), and Python threads may do both once the GIL is released; so every access
// goes through `mu`: shared for reads (rank, query), exclusive for writes (imports). The GIL is
// always released BEFORE `mu` is taken, never the other way round, so that a thread waiting for
// the lock cannot hold the GIL that the lock's holder needs to return.
#pragma once

#include <memory>
#include <shared_mutex>
#include <string>

#include <pybind11/pybind11.h>
#include <pybind11/stl.h>  // in every file of the module: one conversion of std types

#include "cage/kg/query.h"
#include "cage/kg/triple_store.h"

namespace cage::python {

struct StoreHandle {
  std::unique_ptr<kg::TripleStore> store;
  std::string path;  // as given ("" = in memory)
  mutable std::shared_mutex mu;
};

// The handle inside a cage.Store (InvalidArgument naming `what` for anything else).
std::shared_ptr<StoreHandle> StoreOf(const pybind11::handle& obj, const std::string& what);

// A query result as Python rows: one dict per row, variable -> compact term.
pybind11::list QueryRows(const kg::QueryResult& result);

void RegisterStore(pybind11::module_& m);

}  // namespace cage::python
