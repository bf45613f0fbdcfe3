#!/usr/bin/env python3
"""Writes kg/vocab/classes.ttl: the object classes CAGE meets, their WordNet 3.0 synsets and
every hypernym on the way up, as Turtle in the cage: namespace (docs/knowledge-graph.md).

The class -> synset map (CLASS_SYNSETS below) is curated: a word has many senses and only a
person can say that SG14000-R's "bowl" is bowl.n.01 (a round vessel open at the top) and not
bowl.n.05 (a stadium). Everything else is read from WordNet's own files (wndb(5)): index.noun
gives a word's senses in order, data.noun a synset's words, gloss and pointers; "@" pointers
are hypernyms (instance hypernyms "@i" are not followed: a class is not an instance).

Synset names are NLTK's: the synset's first word, lowercased, ".n.", and the synset's sense
number among that word's senses (bottle.n.01). Output is deterministic (sorted), so the
committed file can be compared with a fresh run (tests/kg/classes_test.cc).

Usage: python3 scripts/wordnet_classes.py [--wordnet /usr/share/wordnet] [--out FILE]
(Debian: apt-get install wordnet-base; --out - writes to standard output.)
"""
import argparse
import os
import re
import sys

# The curated map: a class name as CAGE writes it (cage:<name>, the object of cage:instanceOf)
# -> its WordNet 3.0 noun synset. Where a word has several artefact senses, the one chosen and
# why. A class node is cage:<name>, so a name CAGE already uses for another kind of node cannot be
# a class: "glass" is a material (the class is drinking_glass), "hammer" and "scoop" are
# SG14000-R tasks (not mapped; mallet is).
CLASS_SYNSETS = {
    # SG14000-R's four classes.
    "bottle": "bottle.n.01",    # glass or plastic vessel for liquids (not .03, a feeding bottle)
    "bowl": "bowl.n.01",        # round vessel open at the top (not .03, a serving dish)
    "pan": "pan.n.01",          # cooking pan (not .03, any shallow metal container)
    "spatula": "spatula.n.01",  # a turner (not .02, a hand tool for spreading)
    # The real captures' class (../shared/datasets/real_rgbd).
    "mug": "mug.n.04",          # with a handle, usually cylindrical (.01-.03: a mugful, a person, a face)
    # Classes of the golden cases and docs, and likely next ones.
    "cup": "cup.n.01",
    "teacup": "teacup.n.02",    # .01 is a teacupful
    "drinking_glass": "glass.n.02",  # (.01 is the material)
    "jar": "jar.n.01",
    "jug": "jug.n.01",
    "pitcher": "pitcher.n.02",  # a vessel with a handle and a spout (.01 is a baseball player)
    "kettle": "kettle.n.01",
    "pot": "pot.n.01",          # cooking vessel (.04 is a flowerpot)
    "saucepan": "saucepan.n.01",
    "frying_pan": "frying_pan.n.01",
    "teapot": "teapot.n.01",
    "plate": "plate.n.04",      # dish food is served on (.02 is a sheet of metal)
    "tray": "tray.n.01",
    "can": "can.n.01",
    "box": "box.n.01",
    "knife": "knife.n.01",      # edge tool (not .02, a weapon)
    "spoon": "spoon.n.01",
    "fork": "fork.n.01",        # cutlery (not .04, an agricultural tool)
    "ladle": "ladle.n.01",
    "whisk": "whisk.n.01",      # a kitchen mixer (not .02, a broom)
    "scissors": "scissors.n.01",
    "mallet": "mallet.n.03",    # a hammer-like tool (not .01, a sports implement)
    "screwdriver": "screwdriver.n.01",
    "wrench": "wrench.n.03",
    "trowel": "trowel.n.01",
}

SOURCE = "ontology:cage-classes-wordnet-3.0-v1"  # kg/classes.h: kClassOntologySource
NAME_RE = re.compile(r"^(.+)\.n\.(\d\d)$")


def read_index(path):
    """word -> [synset offsets, in sense order] (index.noun)."""
    senses = {}
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith(" "):  # the license header
                continue
            fields = line.split()
            pointer_count = int(fields[3])
            senses[fields[0]] = fields[4 + pointer_count + 2:]
    return senses


class DataNoun:
    """Synsets of data.noun, read by byte offset (the offset is the synset's id)."""

    def __init__(self, path):
        with open(path, "rb") as f:
            self.data = f.read()
        self.license = []
        for line in self.data.decode("utf-8").splitlines():
            if not line.startswith("  "):
                break
            self.license.append(re.sub(r"^  \d+ ?", "", line).rstrip())

    def synset(self, offset):
        end = self.data.index(b"\n", int(offset))
        line = self.data[int(offset):end].decode("utf-8")
        body, gloss = line.split(" | ", 1)
        fields = body.split()
        if fields[0] != offset or fields[2] != "n":
            sys.exit(f"wordnet_classes: data.noun has no noun synset at offset {offset}")
        word_count = int(fields[3], 16)
        words = [fields[4 + 2 * i] for i in range(word_count)]
        at = 4 + 2 * word_count
        hypernyms = []
        for i in range(int(fields[at])):
            symbol, target, pos = fields[at + 1 + 4 * i:at + 4 + 4 * i]
            if symbol == "@" and pos == "n":
                hypernyms.append(target)
        return words, hypernyms, gloss.strip()


def lemma_key(word):
    """index.noun's key of a data.noun word: lowercased, without an adjective marker."""
    return re.sub(r"\([a-z]+\)$", "", word).lower()


def synset_name(index, offset, words):
    key = lemma_key(words[0])
    return f"{key}.n.{index[key].index(offset) + 1:02d}"


def node(name):
    return "cage:wn_" + re.sub(r"[^a-z0-9_]", "_", name.replace(".", "_").lower())


def literal(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def generate(wordnet_dir):
    index = read_index(os.path.join(wordnet_dir, "index.noun"))
    data = DataNoun(os.path.join(wordnet_dir, "data.noun"))
    synsets = {}  # offset -> (name, words, hypernym offsets, gloss)

    def visit(offset):
        if offset in synsets:
            return
        words, hypernyms, gloss = data.synset(offset)
        synsets[offset] = (synset_name(index, offset, words), words, hypernyms, gloss)
        for h in hypernyms:
            visit(h)

    classes = []
    for cls, name in sorted(CLASS_SYNSETS.items()):
        m = NAME_RE.match(name)
        if not m or m.group(1) not in index or int(m.group(2)) > len(index[m.group(1)]):
            sys.exit(f"wordnet_classes: {cls}: WordNet 3.0 has no noun synset {name}")
        offset = index[m.group(1)][int(m.group(2)) - 1]
        visit(offset)
        classes.append((cls, name, offset))

    out = [
        "# Object classes and their WordNet 3.0 hypernyms (https://w3id.org/cage/ns#).",
        "#",
        "# GENERATED by scripts/wordnet_classes.py from WordNet 3.0 (/usr/share/wordnet, Debian",
        "# wordnet-base): do not edit; change the curated map in the script and run",
        "#   python3 scripts/wordnet_classes.py",
        "# tests/kg/classes_test.cc regenerates it and compares (docs/knowledge-graph.md).",
        "#",
        "# What a class is, in a vocabulary that reaches past the classes the data holds: each class",
        "# CAGE meets is mapped to one WordNet noun synset (cage:synset, NLTK's name), and",
        "# cage:hypernym links it to its synset's direct hypernyms, each of those to theirs, up to",
        "# entity.n.01 (WordNet's \"@\" pointers; a synset may have two). So bottle -> vessel ->",
        "# container and mug -> drinking vessel -> vessel -> container are facts in the graph, and",
        "# `cage graph show cage:bottle` shows them. A hypernym node is cage:wn_<synset name>, a",
        "# cage:Synset with its name, rdfs:label (the synset's first word), rdfs:comment (WordNet's",
        "# gloss) and cage:source (the synset's WordNet 3.0 data.noun offset).",
        "#",
        "# Data, not schema: the SG14000-R import and `cage perceive` write these triples (asserted,",
        f"# source \"{SOURCE}\") beside the affordance ontology (kg/classes.h). A class",
        "# the store holds that is not mapped here is reported (`cage graph stats`, the import).",
        "#",
        "# Source: [WN30] Princeton University, WordNet 3.0 (2006); G. A. Miller, \"WordNet: A Lexical",
        "# Database for English\", CACM 38(11), 1995; C. Fellbaum (ed.), WordNet: An Electronic Lexical",
        "# Database, MIT Press, 1998. Its license, which asks that it appear on all copies:",
        "#",
    ]
    out += [("#   " + line).rstrip() for line in data.license]
    out += [
        "",
        "@prefix cage: <https://w3id.org/cage/ns#> .",
        "@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .",
        "",
        "# ---- Classes: the curated class -> synset map --------------------------------------------",
    ]
    for cls, name, offset in classes:
        hypernyms = ", ".join(node(synsets[h][0]) for h in sorted(synsets[offset][2], key=lambda h: synsets[h][0]))
        out.append(f"cage:{cls} cage:synset {literal(name)} ;" + (f" cage:hypernym {hypernyms} ." if hypernyms else " ."))
    out += ["", "# ---- Synsets on the classes' hypernym paths [WN30] -----------------------------------------"]
    for offset in sorted(synsets, key=lambda o: synsets[o][0]):
        name, words, hypernyms, gloss = synsets[offset]
        out.append(f"{node(name)} a cage:Synset ; cage:synset {literal(name)} ; "
                   f"rdfs:label {literal(words[0].replace('_', ' '))} ;")
        out.append(f"  rdfs:comment {literal(gloss)} ;")
        tail = f"  cage:source {literal('WordNet 3.0 noun ' + offset)}"
        if hypernyms:
            tail += " ; cage:hypernym " + ", ".join(node(synsets[h][0]) for h in sorted(hypernyms, key=lambda h: synsets[h][0]))
        out.append(tail + " .")
    return "\n".join(out) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--wordnet", default="/usr/share/wordnet", help="folder with index.noun and data.noun")
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "kg", "vocab", "classes.ttl"),
                        help="where to write (- for standard output)")
    args = parser.parse_args()
    for f in ("index.noun", "data.noun"):
        if not os.path.isfile(os.path.join(args.wordnet, f)):
            sys.exit(f"wordnet_classes: {os.path.join(args.wordnet, f)} is missing (Debian: apt-get install wordnet-base)")
    text = generate(args.wordnet)
    if args.out == "-":
        sys.stdout.write(text)
    else:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)


if __name__ == "__main__":
    main()
