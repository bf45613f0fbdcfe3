#!/usr/bin/python3
"""Rank grasp candidates held in a NumPy array, offline and (optionally) over DDS.

    PYTHONPATH=build/python /usr/bin/python3 examples/rank_from_numpy.py
    PYTHONPATH=build/python /usr/bin/python3 examples/rank_from_numpy.py --domain 7   # a running `cage serve`

Trains the starter model (the one `cage demo` uses) on datasets/starter/starter.ttl, then ranks
five grasps around a hot mug for a handover: poses as an N x 7 array (x y z qw qx qy qz), the
part each grasp lies on, and prints p(suitable) best first with the explanation of the best one.
"""
import argparse
import pathlib

import numpy as np

import cage

ROOT = pathlib.Path(__file__).resolve().parents[1]

ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
ap.add_argument("--domain", type=int, help="also rank over DDS against a `cage serve` on this domain")
args = ap.parse_args()

store = cage.Store(str(ROOT / "datasets" / "starter" / "starter.ttl"))
model = cage.train(store, grasp_descriptor=False, object_descriptor=False)  # about a second
ranker = cage.Ranker(store, model)

poses = np.array([
    [0.06, 0.00, 0.06, 1.0, 0.0, 0.0, 0.0],              # on the handle
    [-0.04, 0.00, 0.05, 0.0, 0.0, 0.0, 1.0],             # around the body
    [0.00, 0.00, 0.10, 0.7071068, 0.0, 0.0, 0.7071068],  # over the rim
    [0.00, 0.00, 0.00, 1.0, 0.0, 0.0, 0.0],              # under the base
    [0.05, 0.02, 0.04, 0.9659258, 0.0, 0.0, 0.2588190],  # the handle, turned
])
request = dict(task="handover", state="hot", object_class="mug", material="ceramic",
               parts=[("handle", "handle"), ("body", "contain"), ("base", "support")],
               grasps=poses, grasp_ids=["handle", "body", "rim", "base", "handle_turned"],
               grasp_parts=["handle", "body", "body", "base", "handle"], frame="mug", explain=True)

result = ranker.rank(**request)
print(f"model {result.model_version}: {'REJECTED' if result.rejected else 'best ' + result.best}")
for rank, i in enumerate(result.order, 1):
    print(f"  {rank}. {result.ids[i]:<14} p(suitable) {result.p[i, 2]:.3f}   pose {poses[i].round(3).tolist()}")
print("why:", result.explanations[0]["summary"])

if args.domain is not None:
    with cage.Client(domain=args.domain, timeout_ms=2000) as client:
        client.wait_for_server(5000)
        remote = client.rank(**request)
        same = np.array_equal(remote.p, result.p)
        print(f"over DDS (domain {args.domain}): best {remote.best}, "
              f"{'the same' if same else 'NOT the same'} probabilities (the server's model may differ)")
