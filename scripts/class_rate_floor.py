#!/usr/bin/env python3
"""How low can the same-task class protocol's ECE go for a scorer that does not know the class?

ECE over a set of rows is at least the gap between the mean predicted p(suitable) and the share
of suitable rows ("calibration in the large"): |mean(p) - mean(y)| <= sum over bins of
|sum(p) - sum(y)| / n. In the release's class protocol (`cage eval --protocol class`) every split
is one (task, held-out class) cell, and its ECE is taken over that cell's rows, so a cell whose
class is suitable for the task far more or less often than the task's other classes costs its
gap whatever the ranking.

For each task, from labels.csv and objects.csv alone (no model), this prints each class's share
of suitable labels and two figures, averaged over the 28 cells as `cage eval` averages ECE over
splits:
  - loo-mean: |share of the held-out class - mean share of the task's other three classes|, the
    gap of a scorer calibrated on the training classes (which is what a calibration fitted on
    them aims at), if it predicts the same mean for every class;
  - oracle constant: min over r of the mean over the four classes of |r - share|, the best a
    per-task constant could do even if r were chosen knowing the held-out class.
A scorer that reads the object's shape can predict a different mean per class, so neither is a
bound on every model; they say how much of the ECE comes from the class's base rate alone.

  python3 scripts/class_rate_floor.py [--data ../shared/datasets/sg14000]
"""
import argparse
import collections
import csv
import os
import statistics
import sys


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=os.path.join("..", "shared", "datasets", "sg14000"))
    args = parser.parse_args()
    try:
        with open(os.path.join(args.data, "objects.csv"), newline="") as f:
            object_class = {row["object_id"]: row["object_class"] for row in csv.DictReader(f)}
        rows = collections.Counter()
        suitable = collections.Counter()
        with open(os.path.join(args.data, "labels.csv"), newline="") as f:
            for row in csv.DictReader(f):
                key = (row["task"], object_class[row["object_id"]])
                rows[key] += 1
                suitable[key] += row["label"] == "1"
    except (OSError, KeyError) as error:
        sys.exit(f"class_rate_floor: cannot read SG14000-R at {args.data}: {error}")

    tasks = sorted({task for task, _ in rows})
    classes = sorted({cls for _, cls in rows})
    loo_gaps, oracle_gaps = [], []
    print("task      " + "".join(f"{c:>10}" for c in classes) + "   loo-mean per class          oracle constant")
    for task in tasks:
        share = [suitable[(task, c)] / rows[(task, c)] if rows[(task, c)] else 0.0 for c in classes]
        loo = [abs(statistics.mean(share[:i] + share[i + 1:]) - share[i]) for i in range(len(share))]
        # The mean absolute deviation is minimised at a median; the scan is exact to 1e-3.
        oracle = min(statistics.mean(abs(r / 1000 - s) for s in share) for r in range(1001))
        loo_gaps += loo
        oracle_gaps += [oracle] * len(share)
        print(f"{task:10}" + "".join(f"{s:10.3f}" for s in share) + "   " + " ".join(f"{g:.3f}" for g in loo) +
              f"     {oracle:.3f}")
    print(f"mean over the {len(loo_gaps)} cells: loo-mean {statistics.mean(loo_gaps):.4f}, "
          f"oracle constant {statistics.mean(oracle_gaps):.4f}")


if __name__ == "__main__":
    main()
