"""cage.Client against a `cage serve` this test starts (loopback configuration, DDS domain 221;
domain 222 has no server): rank, explain, query, teach and status give what the offline path
gives, errors arrive as their exception classes, and a call waits without the GIL.

Domains 221 and 222 are used by no other test (grep tests/ python/ for "domain").
Run it inside a private network namespace when others test on the same machine:
    unshare -n bash -c 'ip link set lo up; cd build && ctest -R python --output-on-failure'
"""
import json
import shutil
import signal
import subprocess
import threading
import time

import numpy as np
import pytest

import cage
from conftest import CAGE_BIN, STARTER

DOMAIN = 221
SILENT_DOMAIN = 222


@pytest.fixture(scope="module")
def served(starter_files, tmp_path_factory):
    """(client, offline ranker over the same store and model) with `cage serve` running."""
    db, model = starter_files
    copy = tmp_path_factory.mktemp("served") / "served.db"
    shutil.copy(db, copy)  # the server teaches into its own copy
    log = open(copy.with_suffix(".log"), "w")
    server = subprocess.Popen([CAGE_BIN, "serve", "--store", str(copy), "--model", str(model),
                               "--domain", str(DOMAIN)], stdout=log, stderr=subprocess.STDOUT)
    try:
        client = cage.Client(domain=DOMAIN, timeout_ms=5000)
        deadline = time.monotonic() + 60
        while True:
            try:
                client.wait_for_server(1000)
                client.query("?p cage:affordance cage:handle", limit=1, timeout_ms=2000)
                break
            except (cage.UnavailableError, cage.DeadlineExceededError):
                assert server.poll() is None, f"cage serve exited {server.returncode}: {copy.with_suffix('.log').read_text()}"
                assert time.monotonic() < deadline, "cage serve on domain 221 did not answer within 60 s"
        offline = cage.Ranker(cage.Store(str(db), read_only=True), cage.Model.load(str(model)))
        yield client, offline, copy
        client.close()
    finally:
        server.send_signal(signal.SIGTERM)
        try:
            assert server.wait(timeout=10) == 0, "clean shutdown on SIGTERM"
        finally:
            if server.poll() is None:
                server.kill()
            log.close()


REQUESTS = [STARTER / "requests" / "hot_mug_handover.json", STARTER / "requests" / "bottle_lid_on_pour.json"]


@pytest.mark.parametrize("case", REQUESTS, ids=lambda p: p.stem)
def test_rank_over_dds_equals_offline(served, case):
    client, offline, _ = served
    remote = client.rank(request=case.read_text())
    local = offline.rank(request=case.read_text())
    assert json.loads(remote.to_json()) == json.loads(local.to_json())
    assert remote.ids == local.ids and np.array_equal(remote.p, local.p)
    assert np.array_equal(remote.order, local.order)


def test_arrays_and_stored_grasps_over_dds(served):
    client, offline, _ = served
    kw = dict(task="handover", state="hot", object_class="mug", material="ceramic",
              parts=[("handle", "handle"), ("body", "contain")],
              grasps=np.array([[0.06, 0, 0.06, 1, 0, 0, 0], [-0.04, 0, 0.05, 0, 0, 0, 1]]),
              grasp_parts=["handle", "body"])
    assert np.array_equal(client.rank(**kw).p, offline.rank(**kw).p)
    stored = dict(task="pour", state="hot", object="cage:starter_mug_1")
    remote, local = client.rank(**stored), offline.rank(**stored)
    assert json.loads(remote.to_json()) == json.loads(local.to_json())
    # Over DDS the candidates of stored grasps are the reply's, best first.
    assert remote.ids == [local.ids[i] for i in local.order]
    assert list(remote.order) == list(range(len(remote.ids)))
    with pytest.raises(cage.InvalidArgumentError, match="needs the graph"):
        client.rank(grasps=["starter_mug_1_grasp_0"], **stored)


def test_explain_and_query_over_dds(served):
    client, offline, _ = served
    text = REQUESTS[0].read_text()
    remote, local = client.explain("handle_side", request=text), offline.explain("handle_side", request=text)
    assert remote == local
    pattern = "?p cage:affordance cage:handle"
    assert client.query(pattern) == offline.store.query(pattern)


def test_errors_over_dds(served):
    client, offline, _ = served
    bad = REQUESTS[0].read_text().replace('"handover"', '"juggle"')
    with pytest.raises(cage.NotFoundError) as remote:
        client.rank(request=bad)
    with pytest.raises(cage.NotFoundError) as local:
        offline.rank(request=bad)
    assert remote.value.message == local.value.message
    with pytest.raises(cage.InvalidArgumentError):
        client.rank(request=bad, timeout_ms=0)
    with pytest.raises(cage.InvalidArgumentError):
        cage.Client(domain=999)
    with pytest.raises(cage.NotFoundError):
        cage.Client(domain=DOMAIN, config="/no/such/config.xml")
    with pytest.raises(cage.NotFoundError):
        cage.Client(domain=DOMAIN, security="/no/such/pki", role="robot")
    with pytest.raises(cage.InvalidArgumentError, match="role= goes with security="):
        cage.Client(domain=DOMAIN, role="robot")
    with pytest.raises(cage.InvalidArgumentError, match="timeout_ms must be an int"):
        client.rank(request=bad, timeout_ms="soon")
    with pytest.raises(cage.InvalidArgumentError, match="timeout_ms must be > 0"):
        client.query("?p cage:affordance cage:handle", timeout_ms=-5)


def test_close_while_another_thread_waits():
    silent = cage.Client(domain=SILENT_DOMAIN, timeout_ms=800)
    errors = []

    def call():
        try:
            silent.rank(request=REQUESTS[0].read_text())
        except cage.Error as e:
            errors.append(e)

    t = threading.Thread(target=call)
    t.start()
    time.sleep(0.2)
    silent.close()  # the waiting call keeps its client until it returns
    t.join()
    assert len(errors) == 1 and isinstance(errors[0], cage.UnavailableError)
    with pytest.raises(cage.FailedPreconditionError, match="closed"):
        silent.rank(request=REQUESTS[0].read_text())


def test_no_server_is_unavailable_and_waits_without_the_gil():
    silent = cage.Client(domain=SILENT_DOMAIN, timeout_ms=600)
    counted = [0]
    stop = threading.Event()

    def count():
        while not stop.is_set():
            counted[0] += 1

    t = threading.Thread(target=count)
    t.start()
    try:
        time.sleep(0.05)
        before = counted[0]
        started = time.monotonic()
        with pytest.raises((cage.UnavailableError, cage.DeadlineExceededError)) as err:
            silent.rank(request=REQUESTS[0].read_text())
        waited = time.monotonic() - started
        during = counted[0] - before
    finally:
        stop.set()
        t.join()
    assert isinstance(err.value, cage.UnavailableError), err.value  # no server at all: unavailable
    assert 0.4 < waited < 10.0, waited  # the 600 ms timeout (plus a loaded machine)
    assert during > 1000, f"the other thread ran {during} steps while rank waited {waited:.2f} s: GIL held?"


def test_teach_and_status_over_dds(served):
    client, _, served_db = served
    ack = client.teach("cage:starter_mug_1", "pour", "cage:starter_mug_1_grasp_2", "unsuitable", state="hot",
                       by="pytest", teach_id="pytest-teach-1")
    assert ack["teach_id"] == "pytest-teach-1" and not ack["repeated"]
    assert ack["label_node"].startswith("cage:") and ack["labels_taught"] >= 1
    again = client.teach("cage:starter_mug_1", "pour", "cage:starter_mug_1_grasp_2", -1, state="hot",
                         by="pytest", teach_id="pytest-teach-1")
    assert again["repeated"]
    with pytest.raises(cage.AlreadyExistsError):  # the same teach id for another (context, grasp)
        client.teach("cage:starter_mug_1", "pour", "cage:starter_mug_1_grasp_0", 1, state="hot",
                     teach_id="pytest-teach-1")
    with pytest.raises(cage.NotFoundError):
        client.teach("cage:starter_mug_1", "pour", "cage:starter_mug_1_grasp_99", 1)
    with pytest.raises(cage.InvalidArgumentError):
        client.teach("cage:starter_mug_1", "pour", "cage:starter_mug_1_grasp_2", "maybe")
    # The label is in the server's graph: its own query sees it.
    rows = client.query(f"{ack['label_node']} cage:label ?v")
    assert rows == [{"v": "-1"}]
    replicas = client.status(500)
    assert len(replicas) == 1 and replicas[0]["alive"] and replicas[0]["rank_requests"] >= 1
