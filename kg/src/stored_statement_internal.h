// Internal: the stored statement (s, p, o) with its provenance, for the reasoning helpers that
// cite the triples they rest on (reasoning.cc, affordances.cc). Not part of the public API.
#pragma once

#include <optional>

#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg::internal {

// The statement (s, p, o) as stored (its provenance included), or nothing.
std::optional<Statement> StoredStatement(const TripleStore& store, const Term& s, const Term& p, const Term& o);

}  // namespace cage::kg::internal
