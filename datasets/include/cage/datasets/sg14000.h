// SG14000-R import: the recoverable real part of the SG14000 semantic grasping dataset
// (../shared/datasets/sg14000, see its README) loaded into the CAGE knowledge graph.
//
// Loads objects, classes, parts (from the object descriptions; class defaults via
// cage:typicalPart for objects that list none), materials, tasks, states, the 448 contexts, the
// 640 grasp candidates with their visual descriptors and the 8,960 labels, as ONE batch:
// malformed rows are reported by file and line and nothing is half-imported. Importing twice
// changes nothing (idempotent).
#pragma once

#include <string>

#include "cage/datasets/grasp_parts.h"
#include "cage/kg/status.h"
#include "cage/kg/triple_store.h"

namespace cage::datasets {

struct Sg14000ImportOptions {
  // Folder with objects.csv, grasps.csv, labels.csv.
  std::string dir;
  // Also infer which part each grasp lies on from geometry only (never labels), stored as
  // cage:onPart facts marked inferred (see grasp_parts.h).
  bool assign_grasp_parts = false;
  // The rule assign_grasp_parts uses (grasp_parts.h).
  GraspPartRule grasp_part_rule = GraspPartRule::kGeometricV1;
  // Derive the class-agnostic shape and grasp-site facts (kg/grasp_semantics.h) of every object
  // and grasp from the recorded descriptors (never labels), stored inferred.
  bool derive_grasp_semantics = true;
};

struct Sg14000ImportSummary {
  size_t objects = 0, contexts = 0, grasps = 0, labels = 0;
  size_t labels_not_suitable = 0, labels_neutral = 0, labels_suitable = 0;
  size_t nan_values_imputed = 0;    // NaN grasp features replaced (see docs/datasets.md)
  size_t grasp_parts_assigned = 0;  // onPart facts from the geometric rule (assign_grasp_parts)
  size_t grasp_semantics_facts = 0;  // shape / grasp-site facts derived (derive_grasp_semantics)
  size_t ontology_triples = 0;       // the affordance ontology written with the data (kg/affordances.h)
  size_t class_ontology_triples = 0;  // the class ontology (WordNet 3.0 hypernyms) written with it (kg/classes.h)
  size_t triples_added = 0, triples_unchanged = 0;
  std::string ToString() const;
};

StatusOr<Sg14000ImportSummary> ImportSg14000(kg::TripleStore& store, const Sg14000ImportOptions& options);

// Node naming used by the importer (all in the cage: namespace).
std::string Sg14000ObjectNode(int object_id);                  // sg14000_obj_<id>
std::string Sg14000GraspNode(int object_id, int grasp_idx);    // sg14000_obj_<id>_grasp_<idx>
std::string Sg14000ContextNode(const std::string& task, int object_id, const std::string& state);
std::string Sg14000PartNode(int object_id, int part_idx);                        // sg14000_obj_<id>_part_<k>
std::string Sg14000TypicalPartNode(const std::string& object_class, int part_idx);  // sg14000_<class>_typical_part_<k>
std::string Sg14000LabelNode(const std::string& task, int object_id, const std::string& state, int grasp_idx);

}  // namespace cage::datasets
