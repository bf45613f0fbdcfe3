#include "status_py.h"

namespace cage::python {

namespace py = pybind11;

void RegisterErrors(py::module_& m) {
  // Never destroyed: the translator may run until the interpreter is gone.
  static py::object& by_code = *new py::object(py::module_::import("cage.errors").attr("BY_CODE"));
  m.attr("_errors_by_code") = by_code;
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const StatusError& e) {
      const int code = static_cast<int>(e.status.code());
      const int last = static_cast<int>(kLastStatusCode);
      py::object cls = by_code[py::int_(code >= 1 && code <= last ? code : static_cast<int>(StatusCode::kInternal))];
      PyErr_SetObject(cls.ptr(), py::str(e.status.message()).ptr());
    }
  });
}

}  // namespace cage::python
