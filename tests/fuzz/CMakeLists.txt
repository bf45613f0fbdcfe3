# libFuzzer targets (issue 17), built only with -DCAGE_FUZZ=ON by clang in a build folder of
# their own: `bash scripts/fuzz.sh build`, then `bash scripts/fuzz.sh run SECONDS [TARGET...]`.
# Each target's seed corpus is tests/fuzz/corpus/<target>/ (small, in the repository).
function(cage_add_fuzzer NAME)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;DEFINES" ${ARGN})
  add_executable(${NAME} ${ARG_SOURCES})
  target_link_libraries(${NAME} PRIVATE ${ARG_LIBS})
  target_compile_definitions(${NAME} PRIVATE CAGE_SOURCE_DIR="${PROJECT_SOURCE_DIR}" ${ARG_DEFINES})
  target_link_options(${NAME} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${NAME} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  set_property(GLOBAL APPEND PROPERTY CAGE_FUZZERS ${NAME})
endfunction()

cage_add_fuzzer(fuzz_rank_request SOURCES fuzz_rank_request.cc LIBS cage_embeddings)
cage_add_fuzzer(fuzz_wire SOURCES fuzz_wire.cc LIBS cage_api cage_idl cage_embeddings)
target_include_directories(fuzz_wire PRIVATE ${PROJECT_SOURCE_DIR}/api/src)
cage_add_fuzzer(fuzz_graph_query SOURCES fuzz_graph_query.cc LIBS cage_kg)
cage_add_fuzzer(fuzz_sparql SOURCES fuzz_sparql.cc LIBS cage_kg)
cage_add_fuzzer(fuzz_rdf SOURCES fuzz_rdf.cc LIBS cage_kg)
cage_add_fuzzer(fuzz_sg14000 SOURCES fuzz_sg14000.cc LIBS cage_datasets cage_kg)
cage_add_fuzzer(fuzz_pcd SOURCES fuzz_cloud.cc LIBS cage_perception DEFINES CAGE_FUZZ_CLOUD_EXT=".pcd")
cage_add_fuzzer(fuzz_ply SOURCES fuzz_cloud.cc LIBS cage_perception DEFINES CAGE_FUZZ_CLOUD_EXT=".ply")
cage_add_fuzzer(fuzz_png SOURCES fuzz_png.cc LIBS cage_perception)
# The pipeline on what the readers accept (issue 23: a point at 1e30 aborted in OpenCV).
cage_add_fuzzer(fuzz_perceive_pcd SOURCES fuzz_perceive_cloud.cc LIBS cage_perception DEFINES CAGE_FUZZ_CLOUD_EXT=".pcd")
cage_add_fuzzer(fuzz_perceive_ply SOURCES fuzz_perceive_cloud.cc LIBS cage_perception DEFINES CAGE_FUZZ_CLOUD_EXT=".ply")
cage_add_fuzzer(fuzz_rgbd SOURCES fuzz_rgbd.cc LIBS cage_perception)
# The toy graph of the embeddings tests checks its own batch with a gtest assertion.
find_package(GTest REQUIRED)
cage_add_fuzzer(fuzz_model SOURCES fuzz_model.cc LIBS cage_embeddings cage_kg GTest::gtest)

get_property(fuzzers GLOBAL PROPERTY CAGE_FUZZERS)
add_custom_target(fuzzers DEPENDS ${fuzzers})
