# The Python package `cage` (docs/python.md): a pybind11 extension `cage._cage` over the C++ API,
# the pure-Python part (`cage/__init__.py`, the exception classes, type stubs) beside it.
#
# Built into ${CMAKE_BINARY_DIR}/python/cage, so `PYTHONPATH=build/python python3 -c 'import cage'`
# works from the build tree; `cmake --install` copies the package to CAGE_PYTHON_INSTALL_DIR.
#
# The interpreter is Debian's /usr/bin/python3 by default, the one python3-numpy, python3-pybind11
# and python3-pytest are installed for (scripts/deps.sh), whatever python3 comes first on PATH.
set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "Python interpreter the cage package is built for")
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
# pybind11's CMake files live in the python3-pybind11 package (pybind11-dev holds the headers).
execute_process(COMMAND ${Python3_EXECUTABLE} -c "import pybind11; print(pybind11.get_cmake_dir())"
  OUTPUT_VARIABLE CAGE_PYBIND11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE CAGE_PYBIND11_RC)
if(NOT CAGE_PYBIND11_RC EQUAL 0)
  message(FATAL_ERROR "cage python: ${Python3_EXECUTABLE} has no pybind11 (apt-get install python3-pybind11 pybind11-dev, or configure with -DCAGE_BUILD_PYTHON=OFF)")
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 2.10 CONFIG REQUIRED HINTS ${CAGE_PYBIND11_DIR})

set(CAGE_PYTHON_DIR ${CMAKE_BINARY_DIR}/python/cage)
# NO_EXTRAS: no link-time optimisation (the libraries are not LTO objects; it only slows the link).
pybind11_add_module(cage_python NO_EXTRAS
  src/module.cc
  src/status_py.cc
  src/arrays.cc
  src/store_py.cc
  src/rank_py.cc
  src/client_py.cc
  src/perceive_py.cc
  src/evaluate_py.cc
)
set_target_properties(cage_python PROPERTIES OUTPUT_NAME _cage LIBRARY_OUTPUT_DIRECTORY ${CAGE_PYTHON_DIR})
target_link_libraries(cage_python PRIVATE cage_api cage_datasets cage_perception cage_embeddings cage_kg
  Python3::NumPy nlohmann_json::nlohmann_json)
target_compile_options(cage_python PRIVATE -Wall -Wextra -Wno-unused-parameter)
target_compile_definitions(cage_python PRIVATE CAGE_VERSION="${PROJECT_VERSION}")

# The pure-Python files, copied beside the extension at build time.
set(CAGE_PYTHON_FILES __init__.py errors.py __init__.pyi _cage.pyi py.typed)
set(copied "")
foreach(f ${CAGE_PYTHON_FILES})
  add_custom_command(OUTPUT ${CAGE_PYTHON_DIR}/${f}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/cage/${f} ${CAGE_PYTHON_DIR}/${f}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cage/${f})
  list(APPEND copied ${CAGE_PYTHON_DIR}/${f})
endforeach()
add_custom_target(cage_python_files ALL DEPENDS ${copied})
add_dependencies(cage_python cage_python_files)

# Installed where Debian's interpreter looks: <prefix>/lib/python3.X/dist-packages is on its
# sys.path for the prefixes /usr/local (the default) and /usr.
set(CAGE_PYTHON_INSTALL_DIR "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages"
  CACHE PATH "Where cmake --install puts the cage package (relative: under CMAKE_INSTALL_PREFIX)")
install(TARGETS cage_python LIBRARY DESTINATION ${CAGE_PYTHON_INSTALL_DIR}/cage COMPONENT python)
foreach(f ${CAGE_PYTHON_FILES})
  install(FILES ${CMAKE_CURRENT_SOURCE_DIR}/cage/${f} DESTINATION ${CAGE_PYTHON_INSTALL_DIR}/cage COMPONENT python)
endforeach()

# pytest, run by ctest with the same interpreter (python/tests; docs/python.md).
if(CAGE_BUILD_TESTS)
  add_test(NAME python_tests
    COMMAND ${Python3_EXECUTABLE} -m pytest -q -rs -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
  set_tests_properties(python_tests PROPERTIES LABELS "python;dds"
    ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python;CAGE_BIN=$<TARGET_FILE:cage>;CAGE_SOURCE_DIR=${PROJECT_SOURCE_DIR};CAGE_BINARY_DIR=${PROJECT_BINARY_DIR};CAGE_SHARED_DIR=${CAGE_SHARED_DIR};PYTHONDONTWRITEBYTECODE=1"
    TIMEOUT 900 FIXTURES_REQUIRED postgres)
endif()
