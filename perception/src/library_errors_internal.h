// Third-party exceptions at perception's boundary. Internal: include only from perception/src/*.cc.
//
// OpenCV (cv::Exception), PCL (pcl::PCLException), Ceres and the standard library report
// failures by throwing; CAGE's errors are values. The public entry points (Perceive,
// DrawPerception, CheckPartRule) run their stages inside CatchLibraryErrors, so an exception a
// stage did not expect becomes a kInternal Status naming the input, never an abort:
//
//   return CatchLibraryErrors("perceive " + input.source, [&] { return PerceiveStages(input, options); });
#pragma once

#include <exception>
#include <string>

#include "cage/kg/status.h"

namespace cage::perception::internal {

template <typename F>
auto CatchLibraryErrors(const std::string& what, F&& body) -> decltype(body()) {
  try {
    return body();
  } catch (const std::bad_alloc&) {
    return ResourceExhaustedError(what + ": out of memory");
  } catch (const std::exception& e) {  // cv::Exception and pcl::PCLException derive from it
    return InternalError(what + ": a library failed on this input: " + e.what());
  } catch (...) {
    return InternalError(what + ": a library failed on this input (an unknown exception)");
  }
}

}  // namespace cage::perception::internal
