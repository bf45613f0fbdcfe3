#!/usr/bin/python3
"""Timing of the Python bindings against the C++ they call, measured in the same run.

    PYTHONPATH=build/python /usr/bin/python3 python/bench/rank_timing.py --cage build/bin/cage

Prints, for a 50-grasp offline rank of the starter KB's mug (the model `cage demo` trains):
  - Python: cage.Ranker.rank(**arrays) per call (request from NumPy arrays, result read as
    arrays: p and order), and
  - C++: embeddings::Ranker::Rank of the same request in a C++ loop (cage._cage._native_rank_seconds),
  and their ratio (issue 27's target: <= 1.3x);
for the same rank over DDS against a `cage serve` it starts (loopback, --domain, default 223):
  - Python cage.Client.rank vs the C++ api::Client::Rank loop over the same client
    (cage._cage._native_client_rank_seconds), and their ratio (target: <= 1.2x);
and the process's resident memory before and after --calls (default 100,000) Python rank calls.

Each figure is the median of --rounds rounds, Python and C++ rounds interleaved. Run the DDS part
inside a private network namespace on a shared machine:
    unshare -n bash -c 'ip link set lo up; PYTHONPATH=build/python python3 python/bench/rank_timing.py'
"""
import argparse
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import cage

ROOT = pathlib.Path(__file__).resolve().parents[2]
STARTER = ROOT / "datasets" / "starter" / "starter.ttl"


def rss_kib():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return -1


def fifty_grasps():
    """50 grasps around the mug: handle, body and base, seeded."""
    rng = np.random.default_rng(27)
    poses = np.zeros((50, 7))
    poses[:, :3] = rng.uniform(-0.06, 0.06, size=(50, 3))
    q = rng.normal(size=(50, 4))
    poses[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    parts = [("handle", "body", "base")[i % 3] for i in range(50)]
    return dict(task="handover", state="hot", object_class="mug", material="ceramic",
                parts=[("handle", "handle"), ("body", "contain"), ("base", "support")],
                grasps=poses, grasp_parts=parts)


def python_seconds(call, n):
    t0 = time.perf_counter()
    for _ in range(n):
        r = call()
        r.p, r.order  # the arrays a caller reads
    return (time.perf_counter() - t0) / n


def compare(label, py_call, cpp_call, n, rounds, target):
    py, cpp = [], []
    for _ in range(rounds):
        py.append(python_seconds(py_call, n))
        cpp.append(cpp_call(n))
    p, c = statistics.median(py), statistics.median(cpp)
    print(f"{label}: Python {p * 1e6:.1f} us/call, C++ {c * 1e6:.1f} us/call, ratio {p / c:.3f}x "
          f"(target <= {target}x; median of {rounds} rounds of {n} calls)")
    return p / c


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cage", default=str(ROOT / "build" / "bin" / "cage"), help="the cage binary (for cage serve)")
    ap.add_argument("--domain", type=int, default=223, help="DDS domain of the served part")
    ap.add_argument("--calls", type=int, default=100_000, help="rank calls of the memory check")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--no-dds", action="store_true", help="skip the DDS comparison")
    args = ap.parse_args()

    store = cage.Store(str(STARTER))
    model = cage.train(store, grasp_descriptor=False, object_descriptor=False)
    ranker = cage.Ranker(store, model)
    kw = fifty_grasps()
    assert len(ranker.rank(**kw).order) == 50
    print(f"cage {cage.__version__}, model {model.version}, {len(store)} triples, 50 grasps, Python {sys.version.split()[0]}")
    for _ in range(2000):  # warm caches and the allocator
        ranker.rank(**kw)
    compare("offline rank, 50 grasps", lambda: ranker.rank(**kw),
            lambda n: cage._cage._native_rank_seconds(ranker, n, **kw), 5000, args.rounds, 1.3)

    if not args.no_dds:
        with tempfile.TemporaryDirectory() as tmp:
            model_path = os.path.join(tmp, "starter.cage")
            model.save(model_path)
            server = subprocess.Popen([args.cage, "serve", "--store", str(STARTER), "--model", model_path,
                                       "--domain", str(args.domain)], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL)
            try:
                client = cage.Client(domain=args.domain, timeout_ms=5000)
                for _ in range(60):
                    try:
                        client.wait_for_server(1000)
                        client.rank(**kw)
                        break
                    except (cage.UnavailableError, cage.DeadlineExceededError):
                        pass
                for _ in range(200):
                    client.rank(**kw)
                compare("DDS rank, 50 grasps", lambda: client.rank(**kw),
                        lambda n: cage._cage._native_client_rank_seconds(client, n, **kw), 500, args.rounds, 1.2)
                client.close()
            finally:
                server.terminate()
                server.wait(timeout=10)

    before = rss_kib()
    t0 = time.perf_counter()
    for _ in range(args.calls):
        r = ranker.rank(**kw)
        r.p, r.order
    after = rss_kib()
    print(f"memory: RSS {before} KiB before, {after} KiB after {args.calls} rank calls "
          f"({after - before:+d} KiB; {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
    main()
