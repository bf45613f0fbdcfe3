# cage_add_library(NAME <target> SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
# One library per module; public headers in <module>/include/cage/<module>/.
function(cage_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SOURCES})
  target_include_directories(${ARG_NAME} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                         PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  target_compile_options(${ARG_NAME} PRIVATE -Wall -Wextra -Wno-unused-parameter)
endfunction()

# cage_add_test(NAME <target> SOURCES ... LIBS ... [LABELS ...] [TIMEOUT seconds] [POSTGRES])
# A GoogleTest binary; every TEST becomes its own ctest entry. Tests run from the build dir
# and get CAGE_SOURCE_DIR / CAGE_SHARED_DIR as environment variables. TIMEOUT (default 1500,
# ctest's) turns a hang into a quick failure. POSTGRES: the tests use the throwaway PostgreSQL
# cluster (tests/postgres_test_cluster.h): ctest starts it before them (fixture "postgres").
function(cage_add_test)
  cmake_parse_arguments(ARG "POSTGRES" "NAME;TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 1500)
  endif()
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main Threads::Threads)
  # tests/ itself: helpers every folder shares (test_data.h).
  target_include_directories(${ARG_NAME} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(${ARG_NAME} PRIVATE
    CAGE_SOURCE_DIR="${PROJECT_SOURCE_DIR}" CAGE_SHARED_DIR="${CAGE_SHARED_DIR}"
    CAGE_BINARY_DIR="${PROJECT_BINARY_DIR}")
  set_target_properties(${ARG_NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/tests)
  set(fixtures "")
  if(ARG_POSTGRES)
    target_link_libraries(${ARG_NAME} PRIVATE PkgConfig::PQXX)
    set(fixtures postgres)
  endif()
  gtest_discover_tests(${ARG_NAME} DISCOVERY_MODE PRE_TEST
    PROPERTIES LABELS "${ARG_LABELS}" ENVIRONMENT "CAGE_SHARED_DIR=${CAGE_SHARED_DIR}" TIMEOUT ${ARG_TIMEOUT}
               FIXTURES_REQUIRED "${fixtures}")
endfunction()
