"""The type stubs name what the extension has, and the docstrings are there for help()."""
import ast
import pathlib

import cage
import cage._cage as ext

STUB = pathlib.Path(cage.__file__).with_name("_cage.pyi")


def test_every_stub_name_exists_and_every_public_name_has_a_stub():
    tree = ast.parse(STUB.read_text())
    stubbed = {}
    for node in tree.body:
        if isinstance(node, ast.ClassDef):
            stubbed[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)}
        elif isinstance(node, ast.FunctionDef):
            stubbed[node.name] = set()
    for name, members in stubbed.items():
        assert hasattr(ext, name), f"_cage.pyi names {name}, the extension lacks it"
        for member in members - {"__init__"}:
            assert hasattr(getattr(ext, name), member), f"_cage.pyi names {name}.{member}"
    public = {n for n in dir(ext) if not n.startswith("_")}
    assert public <= set(stubbed), f"no stub for {public - set(stubbed)}"
    for cls in (ext.Store, ext.Model, ext.Ranker, ext.Client, ext.RankResult):
        members = {n for n in dir(cls) if not n.startswith("_")}
        assert members <= stubbed[cls.__name__], f"{cls.__name__}: no stub for {members - stubbed[cls.__name__]}"


def test_help_is_useful():
    doc = cage.Ranker.rank.__doc__
    for words in ("N x 7", "grasp_parts", "descriptors", "InvalidArgumentError", "GIL"):
        assert words in doc, words
    assert "DeadlineExceededError" in cage.Client.__doc__
    assert "cage eval --json" in cage.evaluate.__doc__
    assert cage.perceive.__doc__ and cage.train.__doc__ and cage.Store.__doc__
