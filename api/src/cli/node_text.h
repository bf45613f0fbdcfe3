// A node as a user writes it on the command line or in the inspector: `cage:x`, `x` (taken as
// cage:x), `<iri>` or a full IRI — kg::vocab::NodeFromText, the rule rank requests and teach use
// too (node_text.cc).
#pragma once

#include <string>

#include "cage/kg/status.h"
#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::cli {

// The node `text` names (kg::vocab::NodeFromText), or kNotFound with the closest known IRI
// ("did you mean cage:sg14000_obj_1?").
StatusOr<kg::Term> ResolveNode(const kg::TripleStore& store, const std::string& text);

}  // namespace cage::cli
