// A node named on the command line or in the inspector, by the one rule from text to node
// (kg::vocab::NodeFromText), with a "did you mean" suggestion when the store does not hold it.
#include "cli/node_text.h"

#include <algorithm>

#include "cage/kg/vocabulary.h"

namespace cage::cli {

StatusOr<kg::Term> ResolveNode(const kg::TripleStore& store, const std::string& text) {
  kg::Term node = kg::vocab::NodeFromText(text);
  if (store.Lookup(node)) return node;
  const std::string wanted = node.LocalName();
  std::string best;
  size_t best_d = 2 * (std::max<size_t>(2, wanted.size() / 4) + 1);  // half steps (vocab::NameDistance)
  for (kg::TermId id = 0; id < store.term_count(); ++id) {
    const kg::Term& t = store.term(id);
    if (!t.is_iri()) continue;
    const std::string local = t.LocalName();
    if (2 * local.size() + best_d < 2 * wanted.size() || 2 * wanted.size() + best_d < 2 * local.size()) continue;
    size_t d = kg::vocab::NameDistance(wanted, local);
    if (d < best_d) { best_d = d; best = t.ToCompact(); }
  }
  std::string message = "unknown node " + node.ToCompact() + " (not in " + store.location() + ")";
  if (!best.empty()) message += "; did you mean " + best + "?";
  else message += "; list nodes with e.g. `cage graph query --store " + store.location() + " '?o a cage:Object'`";
  return NotFoundError(message);
}

}  // namespace cage::cli
