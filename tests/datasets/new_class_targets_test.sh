#!/usr/bin/env bash
# Issue 22's targets on classes never seen, as a test: `cage eval --protocol class-all`
# (leave-one-class-out, trained on every task) on SG14000-R, checked from its JSON report:
#   - the product's p(suitable) is calibrated on the held-out class: ECE <= 0.05;
#   - the reject option (every p(suitable) < 0.01) rejects <= 5 % of the held-out contexts that
#     have a suitable grasp;
#   - on every held-out class the product ranks at or above the class-agnostic linear peer (LR).
# What is not a target met (the product below FT on bottle; the same-task protocol's ECE) is in
# docs/results.md, with its figure. Usage: new_class_targets_test.sh CAGE_BINARY SHARED_DIR
set -euo pipefail
cage=$1 shared=$2
source "$(dirname "$0")/sg14000_data.sh" "$shared"
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
if ! "$cage" eval --data "$data" --protocol class-all --methods wd,lr --jobs 2 --json "$out/report.json" \
    >"$out/report.txt" 2>"$out/stderr.txt"; then
  echo "cage eval failed:"; cat "$out/stderr.txt"; exit 1
fi
python3 - "$out/report.json" <<'EOF'
import json, sys
report = json.load(open(sys.argv[1]))
results = {r["method"]: r for r in report["results"] if r["protocol"] == "class-all"}
wd, lr = results["wd"], results["lr"]
failures = []
ece, rejected = wd["ece"]["mean"], wd["false_rejection"]["mean"]
print(f"class-all: ECE {ece:.4f} (target <= 0.05), false rejections {100 * rejected:.1f} % (target <= 5 %)")
if not ece <= 0.05:
    failures.append(f"ECE {ece:.4f} > 0.05")
if not rejected <= 0.05:
    failures.append(f"false rejections {100 * rejected:.1f} % > 5 %")
if sorted(wd["class_map"]) != sorted(lr["class_map"]) or len(wd["class_map"]) != 4:
    failures.append(f"held-out classes {sorted(wd['class_map'])} vs LR's {sorted(lr['class_map'])}")
for cls in sorted(wd["class_map"]):
    a, b = wd["class_map"][cls]["mean"], lr["class_map"].get(cls, {}).get("mean", float("nan"))
    print(f"  {cls}: Wide&Deep {a:.4f}, LR {b:.4f}")
    if not a >= b - 1e-9:
        failures.append(f"{cls}: Wide&Deep {a:.4f} below LR {b:.4f}")
if failures:
    print("FAIL: " + "; ".join(failures))
    sys.exit(1)
print("issue 22's leave-one-class-out targets hold")
EOF
