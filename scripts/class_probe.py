#!/usr/bin/env python3
"""Probe outside the product: how far does ONE grasp coordinate carry on the object-class protocol?

For every (task, held-out class) cell of SG14000-R (the release's class protocol, as
`cage eval --protocol class`), count p(suitable | bin of one grasp feature) over the same task's
other classes (add-one smoothing), rank each test context's 20 grasps by it, and report the mean
over cells of the per-cell mean AP. AP follows cage's rule (ties are one threshold, contexts
without a suitable grasp left out). Bins split the feature's range over all grasps, which
grasps.csv gives without labels. Standard library only; deterministic.

  python3 scripts/class_probe.py [--data ../shared/datasets/sg14000] [--bins 8]
"""
import argparse
import collections
import csv
import os
import sys

FEATURES = ["grasp_relative_position_0", "grasp_relative_position_1", "grasp_relative_position_2",
            "grasp_opening_angle", "grasp_opening_distance"]


def average_precision(scores, relevant):
    """AP with tied scores entering the ranking together; None without a relevant item."""
    total_relevant = sum(relevant)
    if total_relevant == 0:
        return None
    order = sorted(range(len(scores)), key=lambda i: -scores[i])
    ap, hits, seen, previous_recall, i = 0.0, 0, 0, 0.0, 0
    while i < len(order):
        j = i
        while j < len(order) and scores[order[j]] == scores[order[i]]:
            j += 1
        hits += sum(relevant[order[k]] for k in range(i, j))
        seen = j
        recall = hits / total_relevant
        ap += (recall - previous_recall) * hits / seen
        previous_recall, i = recall, j
    return ap


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "datasets", "sg14000"))
    parser.add_argument("--bins", type=int, default=8)
    args = parser.parse_args()
    if not os.path.isfile(os.path.join(args.data, "labels.csv")):
        sys.exit(f"class_probe: SG14000-R not found at {args.data} (needs ../shared beside the repository)")
    if args.bins < 1:
        sys.exit("class_probe: --bins must be >= 1")
    classes = {}
    with open(os.path.join(args.data, "objects.csv"), newline="") as f:
        for row in csv.DictReader(f):
            classes[int(row["object_id"])] = row["object_class"]
    grasps = {}
    with open(os.path.join(args.data, "grasps.csv"), newline="") as f:
        for row in csv.DictReader(f):
            grasps[(int(row["object_id"]), int(row["grasp_idx"]))] = [float(row[n]) for n in FEATURES]
    labels = []
    with open(os.path.join(args.data, "labels.csv"), newline="") as f:
        for row in csv.DictReader(f):
            labels.append((int(row["object_id"]), int(row["grasp_idx"]), row["task"], row["state"], int(row["label"])))
    tasks = sorted({l[2] for l in labels})
    class_names = sorted(set(classes.values()))

    for k, name in enumerate(FEATURES):
        lo = min(g[k] for g in grasps.values())
        hi = max(g[k] for g in grasps.values())
        width = (hi - lo) / args.bins or 1.0

        def bin_of(obj, idx):
            return min(int((grasps[(obj, idx)][k] - lo) / width), args.bins - 1)

        cells = []
        for task in tasks:
            for held_out in class_names:
                counts = collections.defaultdict(lambda: [1, 2])  # suitable + 1, rows + 2
                for obj, idx, t, _, y in labels:
                    if t == task and classes[obj] != held_out:
                        c = counts[bin_of(obj, idx)]
                        c[0] += y == 1
                        c[1] += 1
                contexts = collections.defaultdict(lambda: ([], []))
                for obj, idx, t, state, y in labels:
                    if t == task and classes[obj] == held_out:
                        c = counts[bin_of(obj, idx)]
                        contexts[(obj, state)][0].append(c[0] / c[1])
                        contexts[(obj, state)][1].append(y == 1)
                aps = [a for a in (average_precision(s, r) for s, r in contexts.values()) if a is not None]
                if aps:
                    cells.append(sum(aps) / len(aps))
        print(f"{name:28s} {args.bins} bins: class-protocol MAP {sum(cells) / len(cells):.4f} over {len(cells)} cells")


if __name__ == "__main__":
    main()
