"""Shared fixtures of the cage Python tests (run by ctest as `python_tests`; docs/python.md).

The environment ctest sets: PYTHONPATH (build/python), CAGE_BIN (the `cage` binary),
CAGE_SOURCE_DIR, CAGE_BINARY_DIR, CAGE_SHARED_DIR. Run by hand:

    PYTHONPATH=build/python CAGE_BIN=build/bin/cage /usr/bin/python3 -m pytest python/tests
"""
import os
import pathlib
import subprocess

import pytest

SOURCE_DIR = pathlib.Path(os.environ.get("CAGE_SOURCE_DIR", pathlib.Path(__file__).resolve().parents[2]))
CAGE_BIN = os.environ.get("CAGE_BIN", str(SOURCE_DIR / "build" / "bin" / "cage"))
BINARY_DIR = pathlib.Path(os.environ.get("CAGE_BINARY_DIR", SOURCE_DIR / "build"))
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


@pytest.fixture(scope="session")
def postgres_database(tmp_path_factory):
    """A function making a fresh empty database of the throwaway PostgreSQL cluster
    (scripts/pg_test_cluster.sh; under ctest the one of the "postgres" fixture, by hand one of
    our own) and returning its URI. Skips only where PostgreSQL is not installed (fails then
    under CAGE_REQUIRE_DATA=1), as tests/postgres_test_cluster.h does."""
    script = SOURCE_DIR / "scripts" / "pg_test_cluster.sh"
    state = BINARY_DIR / "pg_test_cluster.state"
    own = None
    if not state.exists():
        own = tmp_path_factory.mktemp("pg") / "state"
        subprocess.run(["bash", str(script), "start", str(own)], capture_output=True, text=True, timeout=300)
        state = own
    words = state.read_text().split(maxsplit=2) if state.exists() else ["failed", "no state file"]
    if words[0] != "ok":
        why = " ".join(words[1:])
        if words[0] == "absent" and os.environ.get("CAGE_REQUIRE_DATA") != "1":
            pytest.skip(f"PostgreSQL is not installed: {why} (bash scripts/deps.sh installs it)")
        pytest.fail(f"PostgreSQL is required or installed but unusable: {words[0]} {why}")
    socket_dir, port = words[1], words[2].strip()
    counter = [0]

    def make():
        counter[0] += 1
        name = f"cage_py_{os.getpid()}_{counter[0]}"
        uri = f"postgresql:///postgres?host={socket_dir}&port={port}&user=postgres"
        psql = subprocess.run(["psql", uri, "-qc", f"CREATE DATABASE {name}"], capture_output=True, text=True, timeout=60)
        assert psql.returncode == 0, f"cannot create a test database: {psql.stderr}"
        return f"postgresql:///{name}?host={socket_dir}&port={port}&user=postgres"

    yield make
    if own is not None:
        subprocess.run(["bash", str(script), "stop", str(own)], capture_output=True, timeout=300)
