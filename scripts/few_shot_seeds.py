#!/usr/bin/env python3
"""Asked vs random labels over many seeds: `cage eval --protocol few-shot` once per seed, then the
paired means (both strategies scored on the grasps neither taught) per k, and a two-sided
one-sample t-test of the per-seed differences asked - random over the seeds.

One seed's comparison carries +-0.01-0.02 MAP of noise (one random draw and one warm retraining
per strategy, docs/results.md "Few-shot"), the size of the effects measured, so a verdict needs
tens of seeds. Each run takes 10-15 s on two cores with one criterion (minutes with --ask-choose).
Deterministic: the same seeds give the same figures.

  python3 scripts/few_shot_seeds.py --first 2030 --count 40 -- --ask-criterion distinct
  python3 scripts/few_shot_seeds.py --cage build/bin/cage --first 2020 --count 5 -- --ask-choose spread,cover

Arguments after `--` go to every `cage eval` run (never --seed, --json or --protocol).
"""
import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile


def incomplete_beta(a, b, x):
    """The regularised incomplete beta function I_x(a, b), by its continued fraction (modified
    Lentz), on the side of x where the fraction converges fast."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    if x > (a + 1.0) / (a + b + 2.0):
        return 1.0 - incomplete_beta(b, a, 1.0 - x)
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log(1.0 - x)) / a
    tiny = 1e-300
    f, c, d = 1.0, 1.0, 0.0
    for i in range(400):
        m = i // 2
        if i == 0:
            numerator = 1.0
        elif i % 2 == 0:
            numerator = (m * (b - m) * x) / ((a + 2.0 * m - 1.0) * (a + 2.0 * m))
        else:
            numerator = -((a + m) * (a + b + m) * x) / ((a + 2.0 * m) * (a + 2.0 * m + 1.0))
        d = 1.0 + numerator * d
        d = tiny if abs(d) < tiny else d
        d = 1.0 / d
        c = 1.0 + numerator / c
        c = tiny if abs(c) < tiny else c
        f *= c * d
        if abs(1.0 - c * d) < 1e-12:
            break
    return front * (f - 1.0)


def t_test(differences):
    """(mean, sd, t, two-sided p) of a one-sample t-test against 0."""
    n = len(differences)
    mean = statistics.mean(differences)
    if n < 2:
        return mean, float("nan"), float("nan"), float("nan")
    sd = statistics.stdev(differences)
    if sd == 0.0:
        return mean, sd, math.copysign(math.inf, mean) if mean else float("nan"), 0.0 if mean else 1.0
    t = mean / (sd / math.sqrt(n))
    dof = n - 1
    return mean, sd, t, incomplete_beta(dof / 2.0, 0.5, dof / (dof + t * t))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cage", default=os.path.join("build", "bin", "cage"))
    parser.add_argument("--first", type=int, default=2030, help="first seed (default 2030)")
    parser.add_argument("--count", type=int, default=40, help="seeds (default 40)")
    parser.add_argument("--target", type=float, default=0.85, help="MAP every class should reach at k = 3")
    parser.add_argument("eval_args", nargs="*", help="after --: arguments for every cage eval run")
    args = parser.parse_args()
    if args.count < 1:
        parser.error("--count must be at least 1")
    for bad in ("--seed", "--json", "--protocol"):
        if any(a == bad or a.startswith(bad + "=") for a in args.eval_args):
            parser.error(f"{bad} is set by this script")
    if not os.access(args.cage, os.X_OK):
        sys.exit(f"few_shot_seeds: {args.cage} is not an executable (build first, or pass --cage)")

    per_k = {}  # k -> list of (ask, random) paired means, one per seed
    lowest = []  # per seed: the lowest class's asked MAP at k = 3, ((paired, class), (unpaired, class))
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.first, args.first + args.count):
            out = os.path.join(tmp, f"{seed}.json")
            command = [args.cage, "eval", "--protocol", "few-shot", "--seed", str(seed), "--json", out] + args.eval_args
            run = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            if run.returncode != 0:
                sys.exit(f"few_shot_seeds: seed {seed}: {' '.join(command)} exited {run.returncode}:\n{run.stderr}")
            with open(out) as f:
                report = json.load(f)
            shots = report["shots"]
            line = []
            for k, paired in zip(shots, report["paired_mean"]):
                if k == 0:
                    continue
                per_k.setdefault(k, []).append((paired["ask_map"], paired["random_map"]))
                line.append(f"k={k} {paired['ask_map']:.4f}/{paired['random_map']:.4f}")
            if 3 in shots:  # paired, and on the grasps the asked strategy did not teach (the target's)
                i = shots.index(3)
                lowest.append((min((c["paired"][i]["ask_map"], c["class"]) for c in report["classes"]),
                               min((c["ask_map"][i], c["class"]) for c in report["classes"])))
            print(f"seed {seed}: " + "  ".join(line) +
                  (f"  lowest k=3 {lowest[-1][0][1]} {lowest[-1][0][0]:.4f} / {lowest[-1][1][1]} {lowest[-1][1][0]:.4f}"
                   if lowest else ""), flush=True)

    print(f"\nover {args.count} seeds ({args.first}-{args.first + args.count - 1}), paired asked / random, "
          "difference mean (sd), seeds ahead, t-test over the seeds:")
    for k in sorted(per_k):
        ask = [a for a, _ in per_k[k]]
        rnd = [r for _, r in per_k[k]]
        mean, sd, t, p = t_test([a - r for a, r in per_k[k]])
        ahead = sum(a > r for a, r in per_k[k])
        print(f"  k={k}: {statistics.mean(ask):.4f} / {statistics.mean(rnd):.4f}, {mean:+.4f} ({sd:.4f}), "
              f"ahead {ahead}/{len(ask)}, t {t:+.2f}, p {p:.2g}")
    for which, name in ((0, "paired"), (1, "on the grasps it did not teach")):
        if not lowest:
            break
        worst = min(seed_lowest[which] for seed_lowest in lowest)
        below = sum(seed_lowest[which][0] < args.target for seed_lowest in lowest)
        print(f"  lowest class at k=3, asked, {name}: {worst[1]} {worst[0]:.4f}; below {args.target} at {below} of "
              f"{len(lowest)} seeds")


if __name__ == "__main__":
    main()
