// The extension module cage._cage; `import cage` re-exports it (python/cage/__init__.py).
// What each part binds: store_py.cc (Store), rank_py.cc (Model, train, Ranker), arrays.cc
// (requests from keywords and arrays, RankResult), client_py.cc (Client over DDS),
// perceive_py.cc (perceive), evaluate_py.cc (evaluate), status_py.cc (errors).
#include <pybind11/pybind11.h>

#include "arrays.h"
#include "cage/kg/status.h"
#include "rank_py.h"
#include "status_py.h"
#include "store_py.h"

namespace cage::python {
void RegisterClient(pybind11::module_& m);
void RegisterPerceive(pybind11::module_& m);
void RegisterEvaluate(pybind11::module_& m);
}  // namespace cage::python

PYBIND11_MODULE(_cage, m) {
  namespace cp = cage::python;
  m.doc() = "CAGE, the context-aware grasping engine, from Python (docs/python.md).";
  cp::RegisterErrors(m);
  cp::RegisterStore(m);
  cp::RegisterRankResult(m);
  cp::RegisterRanking(m);
  cp::RegisterClient(m);
  cp::RegisterPerceive(m);
  cp::RegisterEvaluate(m);
  m.attr("__version__") = CAGE_VERSION;
}
