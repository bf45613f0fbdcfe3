"""Shared fixtures of the cage Python tests (run by ctest as `python_tests`; docs/python.md).

The environment ctest sets: PYTHONPATH (build/python), CAGE_BIN (the `cage` binary),
CAGE_SOURCE_DIR, CAGE_SHARED_DIR. Run by hand:

    PYTHONPATH=build/python CAGE_BIN=build/bin/cage /usr/bin/python3 -m pytest python/tests
"""
import os
import pathlib
import subprocess

import pytest

SOURCE_DIR = pathlib.Path(os.environ.get("CAGE_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
CAGE_BIN = os.environ.get("CAGE_BIN", str(SOURCE_DIR / "build" / "bin" / "cage"))
SHARED_DIR = pathlib.Path(os.environ.get("CAGE_SHARED_DIR", SOURCE_DIR.parent / "shared"))
STARTER = SOURCE_DIR / "datasets" / "starter"


def run_cage(*args, check=True):
    """Runs the cage binary; returns the CompletedProcess (text)."""
    proc = subprocess.run([CAGE_BIN, *map(str, args)], capture_output=True, text=True, timeout=600)
    if check and proc.returncode not in (0, 3):  # 3 = a rejected context, still a reply
        raise AssertionError(f"cage {' '.join(map(str, args))} exited {proc.returncode}: {proc.stderr}")
    return proc


def without_times(x):
    """An evaluation report without its wall-clock figures (the only entries two runs may differ in)."""
    if isinstance(x, dict):
        return {k: without_times(v) for k, v in x.items() if "seconds" not in k}
    if isinstance(x, list):
        return [without_times(v) for v in x]
    return x


def require_data(path, what):
    """Skips the test when `path` is absent, or fails it under CAGE_REQUIRE_DATA=1 (as tests/test_data.h)."""
    path = pathlib.Path(path)
    if path.exists():
        return path
    if os.environ.get("CAGE_REQUIRE_DATA") == "1":
        pytest.fail(f"{what} not found at {path} and CAGE_REQUIRE_DATA=1 (CI has the data)")
    pytest.skip(f"{what} not found at {path} (needs ../shared)")


@pytest.fixture(scope="session")
def starter_files(tmp_path_factory):
    """The starter KB as a SQLite store and the model `cage train` makes of it (no dense
    descriptors, as `cage demo` and the CLI tests train it): (db path, model path)."""
    d = tmp_path_factory.mktemp("starter")
    db, model = d / "starter.db", d / "starter.cage"
    run_cage("graph", "import", "--store", db, "--rdf", STARTER / "starter.ttl")
    run_cage("train", "--store", db, "--out", model, "--no-grasp-descriptor", "--no-object-descriptor")
    return db, model


@pytest.fixture(scope="session")
def ranker(starter_files):
    import cage
    db, model = starter_files
    return cage.Ranker(cage.Store(str(db), read_only=True), cage.Model.load(str(model)))
