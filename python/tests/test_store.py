"""cage.Store's graph verbs agree with `cage graph ... --json`, imports are atomic, and
cage.train / Model round-trip."""
import json

import numpy as np
import pytest

import cage
from conftest import STARTER, run_cage, without_times


@pytest.fixture()
def starter():
    return cage.Store(str(STARTER / "starter.ttl"))


def test_query_rows_equal_cli(starter_files, starter):
    db, _ = starter_files
    pattern = "?p cage:affordance cage:handle"
    cli = json.loads(run_cage("graph", "query", "--store", db, "--json", pattern).stdout)
    rows = starter.query(pattern)
    assert rows == cli["rows"] and len(rows) > 0
    assert starter.query(pattern, limit=1) == rows[:1]
    with pytest.raises((cage.ParseError, cage.InvalidArgumentError)):
        starter.query("?p cage:affordance")


def test_stats_equal_cli_json(starter_files):
    db, _ = starter_files
    cli = json.loads(run_cage("graph", "stats", "--store", db, "--json").stdout)
    assert cage.Store(str(db), read_only=True).stats() == cli


def test_show(starter):
    shown = starter.show("starter_mug_1")
    assert shown["node"] == "cage:starter_mug_1"
    assert "cage:Object" in shown["classes"]
    assert {"predicate": "cage:instanceOf", "object": "cage:mug", "origin": "asserted",
            "source": "rdf:starter.ttl"}.items() <= {k: v for o in shown["out"] if o["predicate"] == "cage:instanceOf"
                                                   for k, v in o.items()}.items()
    assert {p["affordance"] for p in shown["parts"]} >= {"cage:handle", "cage:contain"}
    assert any(i["predicate"] == "cage:graspOf" for i in shown["in"])
    with pytest.raises(cage.NotFoundError, match="unknown node cage:starter_mug_9"):
        starter.show("cage:starter_mug_9")


def test_import_is_atomic_and_export_round_trips(tmp_path, starter):
    db = cage.Store(str(tmp_path / "g.db"))
    assert len(db) == 0
    summary = db.import_rdf(str(STARTER / "starter.ttl"))
    assert summary["added"] == len(db) == len(starter) and summary["triples_read"] >= summary["added"]
    before = len(db)
    with pytest.raises(cage.ParseError):
        db.import_rdf(text="cage:a cage:b .", format="turtle")
    with pytest.raises(cage.SchemaViolationError, match="needs a xsd:integer literal"):
        db.import_rdf(text='@prefix cage: <https://w3id.org/cage/ns#> .\n'
                           'cage:l cage:context cage:starter_ctx_handover_mug_1 ; cage:label "yes" .')
    assert len(db) == before, "a failed import changes nothing"
    nt = tmp_path / "out.nt"
    assert db.export(str(nt)) is None
    again = cage.Store(str(nt))
    assert len(again) == before
    assert db.export(format="ntriples").count("\n") == before
    with pytest.raises(cage.InvalidArgumentError, match="not both"):
        db.import_rdf(str(nt), text="x")
    ro = cage.Store(str(tmp_path / "g.db"), read_only=True)
    with pytest.raises(cage.FailedPreconditionError):
        ro.import_rdf(str(nt))


RDF_CASES = sorted(p for p in (STARTER.parents[1] / "tests" / "cases" / "rdf").iterdir() if p.suffix in (".ttl", ".nt"))


@pytest.mark.parametrize("case", RDF_CASES, ids=lambda p: p.name)
def test_rdf_golden_cases(case):
    """Each RDF golden case imported into the starter KB: the counts, or the error's class and message."""
    store = cage.Store(str(STARTER / "starter.ttl"))
    before = len(store)
    expected = case.with_suffix(".expected").read_text().strip()
    if expected.startswith("ok: "):
        got = store.import_rdf(str(case))
        assert expected == f"ok: {got['triples_read']} triples read, {got['added']} added, {got['unchanged']} unchanged"
        return
    code, message = expected[len("error "):].split(": ", 1)
    with pytest.raises(cage.Error) as err:
        store.import_rdf(str(case))
    assert err.value.code == code
    # The case driver names the file by its name, an import from a path by the path.
    assert err.value.message.replace(str(case.parent) + "/", "") == message
    assert len(store) == before


def test_train_save_load_rank_alike(tmp_path, starter):
    epochs = []
    model = cage.train(starter, epochs=20, seed=3, grasp_descriptor=False, object_descriptor=False,
                       on_epoch=lambda e, loss: epochs.append((e, loss)))
    assert model.summary["epochs"] == 20 and [e for e, _ in epochs] == list(range(1, 21))
    assert model.summary["epoch_loss"][-1] < model.summary["epoch_loss"][0]
    assert model.parameter_count > 0 and model.in_vocabulary("task", "pour")
    # Seeded: the same options train the same weights.
    twin = cage.train(starter, epochs=20, seed=3, grasp_descriptor=False, object_descriptor=False)
    path = tmp_path / "m.cage"
    model.save(str(path))
    loaded = cage.Model.load(str(path))
    kw = dict(task="pour", state="hot", object="cage:starter_mug_1")
    p = cage.Ranker(starter, model).rank(**kw).p
    assert np.array_equal(cage.Ranker(starter, twin).rank(**kw).p, p)
    assert np.array_equal(cage.Ranker(starter, loaded).rank(**kw).p, p)
    assert loaded.version.split("@")[0] == model.version.split("@")[0]  # same bytes, same hash


def test_train_option_errors(starter):
    with pytest.raises(cage.InvalidArgumentError, match="epochs must be int"):
        cage.train(starter, epochs="many")
    with pytest.raises(cage.InvalidArgumentError, match="pooling"):
        cage.train(starter, pooling="sum")
    with pytest.raises(cage.InvalidArgumentError):
        cage.train(starter, ablation="no_such_ablation")
    with pytest.raises(cage.InvalidArgumentError):
        cage.train(starter, batch_size=0)
    with pytest.raises(TypeError, match="unexpected keyword argument 'epoch'"):
        cage.train(starter, epoch=3)
    with pytest.raises(cage.FailedPreconditionError, match="no labelled"):
        cage.train(cage.Store(), epochs=1)


def test_evaluate_on_the_starter_kb_equals_cage_eval_json(starter_files, tmp_path):
    db, _ = starter_files
    out = tmp_path / "eval.json"
    run_cage("eval", "--store", db, "--protocol", "context", "--methods", "wd,ft,no_state", "--splits", "3",
             "--epochs", "3", "--no-object-descriptor", "--json", out)
    report = cage.evaluate(store=cage.Store(str(db), read_only=True), protocol="context",
                           methods=["wd", "ft", "no_state"], splits=3, epochs=3, object_descriptor=False)
    assert without_times(report) == without_times(json.loads(out.read_text()))
    assert [r["method"] for r in report["results"]] == ["wd", "ft", "no_state"]
    with pytest.raises(TypeError, match="unexpected keyword argument 'epoch'"):
        cage.evaluate(store=cage.Store(str(db), read_only=True), epoch=3)
    with pytest.raises(cage.InvalidArgumentError, match="store= .* or data="):
        cage.evaluate()


def test_a_postgresql_store_holds_what_a_file_does(postgres_database, starter):
    uri = postgres_database()
    pg = cage.Store(uri)
    assert pg.import_rdf(str(STARTER / "starter.ttl"))["added"] == len(starter)
    pattern = "?o a cage:Object . ?o cage:instanceOf cage:mug"
    assert pg.query(pattern) == starter.query(pattern)
    again = cage.Store(uri, read_only=True)  # persisted
    assert len(again) == len(starter)
    model = cage.train(starter, epochs=5, grasp_descriptor=False, object_descriptor=False)
    kw = dict(task="pour", state="hot", object="cage:starter_mug_1")
    assert np.array_equal(cage.Ranker(again, model).rank(**kw).p, cage.Ranker(starter, model).rank(**kw).p)
