// cage::python — the request and reply of a rank call between Python and the C++ structs
// (embeddings/rank_request.h), shared by cage.Ranker (offline) and cage.Client (DDS).
//
// A request comes from keyword arguments (RequestFromKwargs; docs/python.md lists them):
// grasp poses as an N x 7 array (x y z qw qx qy qz), descriptors as an N x D array, both read
// once in C++ without a Python loop; the result (RankResult) keeps the C++ reply and hands out
// its probabilities and order as NumPy arrays that view its own buffers (no copy), and the
// traces as plain dicts and lists when asked.
//
// Everything here needs the GIL; the rank call itself runs without it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>  // in every file of the module: one conversion of std types

#include "cage/embeddings/rank_request.h"

namespace cage::python {

// What a rank / explain call was given, besides the request itself.
struct RankCall {
  embeddings::RankRequest request;
  // The grasps were given as stored ids (a list of str): to be resolved against the store.
  std::vector<std::string> stored_ids;
  bool wants_stored = false;  // stored_ids given (possibly all: grasps=None with an object id)
};

// Reads the keyword arguments of rank() / explain() (see RankDoc()); `where` names the
// method in messages ("Ranker.rank"). Dtype, shape and type mistakes raise
// cage.InvalidArgumentError naming the argument; unknown keywords raise TypeError.
RankCall RequestFromKwargs(const pybind11::kwargs& kwargs, const char* where);

// The docstring part describing the keyword arguments, shared by every rank/explain method.
const char* RankArgumentsDoc();

// The Python face of a RankReply.
class RankResult {
 public:
  // `candidates`: the ids of the grasps in the order the caller gave them (empty: the
  // reply's own order, e.g. a server ranking an object's stored grasps).
  RankResult(embeddings::RankReply reply, std::vector<std::string> candidates);

  const embeddings::RankReply& reply() const { return reply_; }
  const std::vector<std::string>& ids() const { return ids_; }
  // Indices into ids(), best first (at most top_k).
  const std::vector<int64_t>& order() const { return order_; }
  // ids().size() x 3, row-major, LabelColumn order; NaN for a grasp top_k left out.
  const std::vector<double>& p() const { return p_; }

 private:
  embeddings::RankReply reply_;
  std::vector<std::string> ids_;
  std::vector<int64_t> order_;
  std::vector<double> p_;
};

// Plain Python objects of a reply's parts.
pybind11::dict StepToDict(const embeddings::TraceStep& step);
pybind11::list StepsToList(const std::vector<embeddings::TraceStep>& steps);
// {"id", "rank", "p_suitable", "p_neutral", "p_not_suitable", "position", "orientation",
//  "frame", "summary", "steps"} (position/orientation None without a pose).
pybind11::dict RankedGraspToDict(const embeddings::RankedGrasp& grasp);

// 1-D float32 vector from any real-valued array-like (`what` names it in errors).
std::vector<float> FloatVector(const pybind11::handle& obj, const std::string& what);
// A C-contiguous float64 2-D array with `cols` columns (cols < 0: any), from any real-valued
// array-like; InvalidArgument naming `what` and the expected shape otherwise.
pybind11::array_t<double, pybind11::array::c_style> RealMatrix(const pybind11::handle& obj, const std::string& what,
                                                               long cols, const char* shape_text);

// A read-only NumPy view of `data` whose memory `owner` keeps alive.
pybind11::array ReadOnlyView(const double* data, std::vector<pybind11::ssize_t> shape, pybind11::handle owner);
pybind11::array ReadOnlyView(const int64_t* data, std::vector<pybind11::ssize_t> shape, pybind11::handle owner);

void RegisterRankResult(pybind11::module_& m);

}  // namespace cage::python
