# Seeded mutation tests of every parser of outside input (queries, RDF, rank requests, model
# files, SG14000 folders): typed errors, nothing changed, no crash.
cage_add_test(NAME robustness_fuzz_test
  SOURCES fuzz_test.cc
  LIBS cage_datasets cage_embeddings cage_kg
  LABELS robustness
  TIMEOUT 120)
# Perception's file readers (PCL, OpenCV underneath): clouds, grasp CSVs, camera matrices, PNGs.
cage_add_test(NAME robustness_perception_test
  SOURCES perception_fuzz_test.cc
  LIBS cage_perception
  LABELS robustness perception
  TIMEOUT 120)
# SPARQL: mutants of the query files of tests/kg/sparql/ (kg/sparql.h).
cage_add_test(NAME robustness_sparql_test
  SOURCES sparql_fuzz_test.cc
  LIBS cage_kg
  LABELS robustness kg
  TIMEOUT 120)
