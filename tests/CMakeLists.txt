# One folder per module; each adds its GoogleTest binaries with cage_add_test().

# The throwaway PostgreSQL cluster of the tests marked POSTGRES (scripts/pg_test_cluster.sh):
# started once before the first of them, stopped after the last; its state file is where
# tests/postgres_test_cluster.h finds it.
set(CAGE_PG_STATE ${PROJECT_BINARY_DIR}/pg_test_cluster.state)
add_test(NAME postgres_cluster_start COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/pg_test_cluster.sh start ${CAGE_PG_STATE})
add_test(NAME postgres_cluster_stop COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/pg_test_cluster.sh stop ${CAGE_PG_STATE})
set_tests_properties(postgres_cluster_start PROPERTIES FIXTURES_SETUP postgres LABELS postgres)
set_tests_properties(postgres_cluster_stop PROPERTIES FIXTURES_CLEANUP postgres LABELS postgres)
add_subdirectory(kg)
add_subdirectory(embeddings)
add_subdirectory(datasets)
add_subdirectory(perception)
add_subdirectory(api)
add_subdirectory(robustness)
add_subdirectory(cases)
