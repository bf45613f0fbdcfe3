"""What needs ../shared (SG14000-R, the real RGB-D captures): cage.evaluate returns what
`cage eval --json` writes, Store.import_sg14000 counts what `cage graph import` counts, and
cage.perceive writes the facts `cage perceive` writes. Without the data they skip, saying
what is missing; with CAGE_REQUIRE_DATA=1 (CI) they fail instead."""
import json

import numpy as np
import pytest

import cage
from conftest import SHARED_DIR, require_data, run_cage, without_times

SG14000 = SHARED_DIR / "datasets" / "sg14000"
MUG_1 = SHARED_DIR / "datasets" / "real_rgbd" / "mug_1"


def test_evaluate_equals_cage_eval_json(tmp_path):
    require_data(SG14000 / "labels.csv", "SG14000-R")
    out = tmp_path / "eval.json"
    run_cage("eval", "--data", SG14000, "--protocol", "context,instance", "--methods", "wd,ft,vf",
             "--splits", "2", "--epochs", "2", "--json", out)
    report = cage.evaluate(data=str(SG14000), protocol="context,instance", methods=["wd", "ft", "vf"],
                           splits=2, epochs=2)
    assert without_times(report) == without_times(json.loads(out.read_text()))
    assert report["best_baseline"]
    with pytest.raises(cage.InvalidArgumentError):
        cage.evaluate(data=str(SG14000), methods=["no_such_method"])
    with pytest.raises(cage.InvalidArgumentError):
        cage.evaluate(data=str(SG14000), protocol="sideways")


def test_import_sg14000_counts(tmp_path):
    require_data(SG14000 / "labels.csv", "SG14000-R")
    store = cage.Store()
    summary = store.import_sg14000(str(SG14000))
    assert summary["labels"] == 8960 and summary["contexts"] == 448 and summary["grasps"] == 640
    assert summary["triples_added"] == len(store)
    again = store.import_sg14000(str(SG14000))
    assert again["triples_added"] == 0, "importing twice changes nothing"
    with pytest.raises(cage.NotFoundError):
        store.import_sg14000(str(tmp_path / "nothing_here"))


def test_perceive_writes_what_cage_perceive_writes(tmp_path, ranker):
    require_data(MUG_1 / "depth.png", "the real RGB-D capture mug_1")
    db = tmp_path / "cli.db"
    cli = run_cage("perceive", "--rgbd", MUG_1, "--grasps", MUG_1 / "grasps.csv", "--store", db,
                   "--id", "perceived_mug_1")
    store = cage.Store()
    obj = cage.perceive(rgbd=str(MUG_1), object_class="mug", grasps_csv=str(MUG_1 / "grasps.csv"), store=store,
                        id="perceived_mug_1")
    expected = cage.Store(str(db), read_only=True).stats()
    got = store.stats()
    for key in ("triples", "terms", "classes", "predicates"):
        assert got[key] == expected[key], key
    lines = lambda text: [l for l in text.splitlines() if not l.startswith("timing:")]
    assert lines(obj["report"]) == lines(cli.stdout)[:len(lines(obj["report"]))]
    g = obj["grasps"]
    n = len(g["index"])
    assert n > 0 and g["poses"].shape == (n, 7) and g["descriptors"].shape[0] == n
    assert np.allclose(np.linalg.norm(g["poses"][:, 3:], axis=1), 1.0, atol=1e-4)
    assert obj["points"].shape[1] == 3 and obj["labels"].shape == (obj["points"].shape[0],)
    assert {p["affordance"] for p in obj["parts"]} >= {"handle"}
    assert obj["written"]["node"] == "cage:perceived_mug_1" and obj["written"]["removed"] == 0
    # Writing again replaces the object's facts instead of piling them up.
    again = cage.perceive(rgbd=str(MUG_1), object_class="mug", grasps_csv=str(MUG_1 / "grasps.csv"), store=store,
                          id="perceived_mug_1")
    assert len(store) == got["triples"] and again["written"]["added"] == again["written"]["removed"]
    # The perceived cloud as an array (a cut-out object: no table), grasps sampled.
    from_array = cage.perceive(cloud=obj["points"], object_class="mug", sample=10, descriptors=False)
    assert from_array["from_cut_out"] and 0 < len(from_array["grasps"]["index"]) <= 10
    with pytest.raises(cage.InvalidArgumentError, match="cloud"):
        cage.perceive(cloud=np.zeros((10, 2)), object_class="mug")
    with pytest.raises(cage.InvalidArgumentError, match="object_class"):
        cage.perceive(rgbd=str(MUG_1))
    with pytest.raises(cage.InvalidArgumentError, match="needs id="):
        cage.perceive(rgbd=str(MUG_1), object_class="mug", store=store)
