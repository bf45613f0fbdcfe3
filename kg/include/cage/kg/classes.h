// The class ontology: what an object class is, as its WordNet 3.0 hypernyms, in the graph.
//
// SG14000-R knows four classes (bottle, bowl, pan, spatula); a capture brings a mug. WordNet
// says what they have in common: a bottle, a bowl and a mug are vessels and containers, a pan
// and a spatula are cooking utensils. kg/vocab/classes.ttl (embedded; generated from WordNet's
// own files by scripts/wordnet_classes.py from a curated class -> synset map) holds, for each
// class CAGE meets, its synset and the whole hypernym graph above it:
//
//   cage:bottle cage:synset "bottle.n.01" ; cage:hypernym cage:wn_vessel_n_03 .
//   cage:wn_vessel_n_03 a cage:Synset ; cage:synset "vessel.n.03" ; rdfs:label "vessel" ;
//     cage:source "WordNet 3.0 noun 04531098" ; cage:hypernym cage:wn_container_n_01 .
//
// Importers and perception write it into the store beside the affordance ontology
// (AddClassOntology; source kClassOntologySource), so `cage graph show cage:bottle` shows the
// chain. A class the store holds (an object of cage:instanceOf) with no cage:synset is reported
// (UnmappedClasses: `cage graph stats`, the import), never silent.
//
// These are facts for the graph and for a reader; no model input reads them yet (docs/results.md,
// "Meeting a new object"). Thread-safe (reads only).
#pragma once

#include <string_view>
#include <vector>

#include "cage/kg/term.h"
#include "cage/kg/triple_store.h"

namespace cage::kg {

// The provenance source of the class ontology's triples in a store.
inline constexpr std::string_view kClassOntologySource = "ontology:cage-classes-wordnet-3.0-v1";

// The class ontology's triples, parsed once from the embedded kg/vocab/classes.ttl (asserted,
// source kClassOntologySource).
const std::vector<Statement>& ClassOntology();

// Adds the class ontology to `batch` (applying it twice adds nothing the second time).
void AddClassOntology(Batch* batch);

// Whether the store holds the class ontology (WordNet's root, entity.n.01, is a cage:Synset in it).
bool HasClassOntology(const TripleStore& store);

// Every hypernym of `node` (a class or a synset) in the store, nearest first: breadth-first over
// cage:hypernym, each node once, ties in term order. Empty for a node with none.
std::vector<Term> Hypernyms(const TripleStore& store, const Term& node);

// Every object class of the store (an object of cage:instanceOf) without a cage:synset, in term
// order.
std::vector<Term> UnmappedClasses(const TripleStore& store);

}  // namespace cage::kg
