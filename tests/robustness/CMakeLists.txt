# Seeded mutation tests of every parser of outside input (queries, RDF, rank requests, model
# files, SG14000 folders): typed errors, nothing changed, no crash.
cage_add_test(NAME robustness_fuzz_test
  SOURCES fuzz_test.cc
  LIBS cage_datasets cage_embeddings cage_kg
  LABELS robustness)
