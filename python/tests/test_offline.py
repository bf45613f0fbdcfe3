"""Offline ranking from Python equals `cage rank --offline --json` on the golden cases, both
with the request given whole and rebuilt from NumPy arrays; failing cases raise the exception
of the code the CLI prints, with its message."""
import json
import re

import numpy as np
import pytest

import cage
from conftest import SOURCE_DIR, STARTER, run_cage

CASES = sorted((SOURCE_DIR / "tests" / "cases" / "rank").glob("*.json")) + sorted((STARTER / "requests").glob("*.json"))
CODE_CLASS = {cls.code: cls for cls in cage.errors.BY_CODE[1:]}


def test_there_are_golden_cases():
    assert len(CASES) >= 10, CASES


def cli_rank(starter_files, case):
    db, model = starter_files
    return run_cage("rank", "--offline", "--store", db, "--model", model, "--json", "--request", case, check=False)


def arrays_of(request):
    """The keyword arguments of a request written with arrays instead of JSON grasps."""
    obj = request["object"]
    kw = {"task": request["task"], "state": request.get("state", "")}
    if "id" in obj:
        kw["object"] = obj["id"]
    else:
        kw["object_class"] = obj["class"]
        kw["material"] = obj.get("material", "")
        kw["parts"] = [(p["id"], p["affordance"], p.get("material")) for p in obj.get("parts", [])]
        if "descriptor" in obj:
            kw["object_descriptor"] = np.array(obj["descriptor"], dtype=np.float32)
    grasps = request.get("grasps", [])
    if grasps:
        kw["grasps"] = np.array([g.get("position", [0, 0, 0]) + g.get("orientation", [1, 0, 0, 0]) for g in grasps])
        kw["grasp_ids"] = [g["id"] for g in grasps]
        kw["grasp_parts"] = [g.get("part") for g in grasps]
        frames = {g.get("frame", "") for g in grasps}
        assert len(frames) == 1, "a case with several frames cannot be one array"
        kw["frame"] = frames.pop()
        if any("descriptor" in g for g in grasps):
            width = max(len(g.get("descriptor", [])) for g in grasps)
            d = np.full((len(grasps), width), np.nan, dtype=np.float32)
            for i, g in enumerate(grasps):
                d[i, :len(g.get("descriptor", []))] = g.get("descriptor", [])
            kw["descriptors"] = d
    for key in ("top_k", "explain", "reject_threshold"):
        if key in request:
            kw[key] = request[key]
    return kw


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_rank_equals_cli(ranker, starter_files, case):
    text = case.read_text()
    cli = cli_rank(starter_files, case)
    if cli.returncode in (0, 3):
        expected = json.loads(cli.stdout)
        result = ranker.rank(request=text)
        assert json.loads(result.to_json()) == expected
        assert result.rejected == (cli.returncode == 3)
        # The arrays agree with the JSON: p rows follow the candidates, order sorts them.
        got = {g["id"]: g for g in expected["grasps"]}
        for k, i in enumerate(result.order):
            g = got[result.ids[i]]
            assert result.p[i].tolist() == [g["p_not_suitable"], g["p_neutral"], g["p_suitable"]]
            assert g["rank"] == k + 1
        assert len(result.order) == len(expected["grasps"])
        # The same request rebuilt from NumPy arrays ranks the same, when JSON grasps can be
        # written as one array (cases that test the JSON parser itself cannot).
        try:
            request = json.loads(text)
            kw = arrays_of(request)
        except (ValueError, KeyError, TypeError, AssertionError, AttributeError):
            return
        assert json.loads(ranker.rank(**kw).to_json()) == expected
    else:
        # The CLI prints "error: <code>: [<file>: ]<message>"; Python raises that code's class.
        m = re.match(r"error: (\w+): (.*)", cli.stderr.strip(), re.S)
        assert m, cli.stderr
        code, message = m.group(1), m.group(2)
        with pytest.raises(CODE_CLASS[code]) as err:
            ranker.rank(request=text)
        assert err.value.code == code
        assert message.endswith(err.value.message), (message, err.value.message)


def test_explain_equals_cli(ranker, starter_files):
    db, model = starter_files
    case = STARTER / "requests" / "hot_mug_handover.json"
    cli = run_cage("explain", "--offline", "--store", db, "--model", model, "--json", "--request", case,
                   "--grasp", "handle_side")
    expected = json.loads(cli.stdout)["grasps"][0]
    got = ranker.explain("handle_side", request=case.read_text())
    assert got["id"] == "handle_side"
    assert got["p_suitable"] == expected["p_suitable"]
    assert got["summary"] == expected["trace"]["summary"]
    assert got["part"] == expected["part"] == "handle"  # the part the request put the grasp on
    assert [s["kind"] for s in got["steps"]] == [s["kind"] for s in expected["trace"]["steps"]]
    assert got["model_version"] == ranker.version
    with pytest.raises(cage.NotFoundError):
        ranker.explain("no_such_grasp", request=case.read_text())


def test_stored_grasps_by_object_and_by_id(ranker, starter_files):
    db, model = starter_files
    cli = run_cage("rank", "--offline", "--store", db, "--model", model, "--json",
                   "--object", "cage:starter_mug_1", "--task", "pour", "--state", "hot")
    expected = json.loads(cli.stdout)
    every = ranker.rank(task="pour", state="hot", object="cage:starter_mug_1")
    assert json.loads(every.to_json()) == expected
    assert every.ids[0] == "cage:starter_mug_1_grasp_0"  # cage:graspIndex order
    assert len(every.ids) == len(expected["grasps"])
    # A subset by id, in the order given, scores each grasp as ranking them all does.
    subset = ranker.rank(task="pour", state="hot", object="cage:starter_mug_1",
                         grasps=["starter_mug_1_grasp_2", "cage:starter_mug_1_grasp_0"])
    assert subset.ids == ["cage:starter_mug_1_grasp_2", "cage:starter_mug_1_grasp_0"]
    for i, gid in enumerate(subset.ids):
        assert subset.p[i, 2] == pytest.approx(every.p[every.ids.index(gid), 2], abs=1e-12)
    with pytest.raises(cage.NotFoundError, match="not a stored grasp"):
        ranker.rank(task="pour", object="cage:starter_mug_1", grasps=["starter_mug_1_grasp_99"])


def test_result_arrays_are_read_only_views(ranker):
    r = ranker.rank(request=(STARTER / "requests" / "hot_mug_handover.json").read_text())
    assert r.p.shape == (4, 3) and r.p.dtype == np.float64
    assert r.order.dtype == np.int64
    assert not r.p.flags.writeable
    with pytest.raises(ValueError):
        r.p[0, 0] = 1.0
    p = r.p
    del r  # the view keeps the result alive
    assert np.all(np.isfinite(p)) and np.allclose(p.sum(axis=1), 1.0)


def test_explanations_are_plain_python(ranker):
    r = ranker.rank(request=(STARTER / "requests" / "hot_mug_handover.json").read_text())
    assert r.explanations, "the request asks for explain"
    first = r.explanations[0]
    assert first["id"] == r.ids[r.order[0]]
    assert isinstance(first["summary"], str) and first["summary"]
    assert all(set(s) == {"kind", "subject", "predicate", "object", "weight", "text"} for s in first["steps"])
    assert json.loads(json.dumps(r.explanations)) == r.explanations  # plain data
    assert r.context_steps and r.context_steps[0]["kind"] == "fact"
    quiet = ranker.rank(request=(STARTER / "requests" / "hot_mug_handover.json").read_text(), explain=False)
    assert quiet.explanations == [] and quiet.context_steps == []


def test_top_k_leaves_nan_rows(ranker):
    kw = arrays_of(json.loads((STARTER / "requests" / "hot_mug_handover.json").read_text()))
    kw["top_k"] = 2
    r = ranker.rank(**kw)
    assert len(r.order) == 2
    left_out = [i for i in range(4) if i not in r.order]
    assert np.isnan(r.p[left_out]).all() and np.isfinite(r.p[r.order]).all()
