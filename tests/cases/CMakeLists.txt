# The golden cases (tests/cases/README.md): one driver runs every case file; the service's wire
# conversions (api/src/wire.h) are used without DDS, so no domain id is needed.
cage_add_test(NAME cases_test SOURCES cases_test.cc
  LIBS cage_api cage_idl cage_datasets cage_embeddings cage_kg LABELS cases)
target_include_directories(cases_test PRIVATE ${PROJECT_SOURCE_DIR}/api/src)
