"""Ranking releases the GIL: with the interpreter's thread switching effectively off, two
threads' rank calls still interleave (each hands the GIL over while it ranks), and they agree."""
import sys
import threading

import numpy as np

POSES = np.tile(np.array([[0.06, 0, 0.06, 1, 0, 0, 0], [-0.04, 0, 0.05, 0, 0, 0, 1]]), (25, 1))
KW = dict(task="handover", state="hot", object_class="mug", material="ceramic",
          parts=[("handle", "handle"), ("body", "contain")], grasps=POSES,
          grasp_parts=["handle", "body"] * 25, explain=True)


def test_two_threads_rank_concurrently(ranker):
    expected = ranker.rank(**KW).p.copy()
    calls = 200
    log, results = [], {}
    start = threading.Barrier(2)

    def work(name):
        start.wait()
        ps = []
        for _ in range(calls):
            ps.append(ranker.rank(**KW).p)
            log.append(name)
        results[name] = ps

    old = sys.getswitchinterval()
    sys.setswitchinterval(100.0)  # a thread keeps the GIL until it releases it itself
    try:
        threads = [threading.Thread(target=work, args=(n,)) for n in "ab"]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(old)
    switches = sum(1 for x, y in zip(log, log[1:]) if x != y)
    # Holding the GIL through rank, one thread would finish all its calls first: 1 switch. With
    # it released, how often the other thread wins the GIL back depends on the OS scheduler: on
    # a loaded 2-core machine 10 switches of 400 calls were seen, unloaded hundreds.
    assert switches >= 3, f"rank calls did not interleave ({switches} switches): is the GIL released?"
    for name in "ab":
        assert len(results[name]) == calls
        assert all(np.array_equal(p, expected) for p in results[name])
