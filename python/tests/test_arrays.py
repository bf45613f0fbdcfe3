"""NumPy and argument mistakes are clear errors (cage.InvalidArgumentError naming the argument,
TypeError for an unknown keyword), never a crash; layouts NumPy can convert are accepted."""
import numpy as np
import pytest

import cage

MUG = dict(task="handover", state="hot", object_class="mug", material="ceramic",
           parts=[("handle", "handle"), ("body", "contain"), ("base", "support")])
POSES = np.array([[0.06, 0, 0.06, 1, 0, 0, 0],
                  [-0.04, 0, 0.05, 0, 0, 0, 1],
                  [0, 0, 0.10, 0.7071068, 0, 0, 0.7071068],
                  [0, 0, 0, 1, 0, 0, 0]])
PARTS = ["handle", "body", "body", "base"]


def rank(ranker, **kw):
    args = dict(MUG, grasps=POSES, grasp_parts=PARTS)
    args.update(kw)
    return ranker.rank(**args)


def test_float32_int_lists_fortran_and_strided_arrays_rank_alike(ranker):
    base = rank(ranker).p
    assert np.array_equal(rank(ranker, grasps=POSES.tolist()).p, base)
    assert np.allclose(rank(ranker, grasps=POSES.astype(np.float32)).p, base, atol=1e-6)
    assert np.array_equal(rank(ranker, grasps=np.asfortranarray(POSES)).p, base)
    wide = np.zeros((4, 14))
    wide[:, ::2] = POSES
    assert np.array_equal(rank(ranker, grasps=wide[:, ::2]).p, base)
    ints = np.array([[0, 0, 0, 1, 0, 0, 0]] * 4, dtype=np.int64)
    assert rank(ranker, grasps=ints).p.shape == (4, 3)


@pytest.mark.parametrize("grasps, words", [
    (np.zeros((4, 6)), "shape N x 7"),
    (np.zeros(7), "got shape (7,)"),
    (np.zeros((2, 4, 7)), "got shape (2, 4, 7)"),
    (np.array([["a"] * 7] * 4), "real-valued"),
    (np.array([[object()] * 7] * 4, dtype=object), "real-valued"),
    (np.array([[1 + 2j] * 7] * 4), "real-valued"),
    ("not an array", "expected"),
    (42, "shape"),
])
def test_bad_pose_arrays(ranker, grasps, words):
    with pytest.raises(cage.InvalidArgumentError, match="grasps") as err:
        rank(ranker, grasps=grasps, grasp_parts=None)
    assert words in str(err.value)


def test_nan_pose_and_non_unit_quaternion_name_the_grasp(ranker):
    bad = POSES.copy()
    bad[2, 0] = np.nan
    with pytest.raises(cage.InvalidArgumentError, match=r"grasps\[2\]"):
        rank(ranker, grasps=bad)
    bad = POSES.copy()
    bad[1, 3:] = [2, 0, 0, 0]
    with pytest.raises(cage.InvalidArgumentError, match=r"grasps\[1\]\.orientation"):
        rank(ranker, grasps=bad)


def test_companion_lists_must_match_the_rows(ranker):
    with pytest.raises(cage.InvalidArgumentError, match="grasp_parts: 3 entries for 4 grasps"):
        rank(ranker, grasp_parts=PARTS[:3])
    with pytest.raises(cage.InvalidArgumentError, match="grasp_ids"):
        rank(ranker, grasp_ids="g0")
    with pytest.raises(cage.InvalidArgumentError, match=r"grasp_parts\[1\]: expected str"):
        rank(ranker, grasp_parts=["handle", 3, "body", "base"])
    with pytest.raises(cage.InvalidArgumentError, match="descriptors: 2 rows for 4 grasps"):
        rank(ranker, descriptors=np.zeros((2, 5)))
    with pytest.raises(cage.InvalidArgumentError, match="descriptors"):
        rank(ranker, descriptors=np.zeros(5))
    with pytest.raises(cage.OutOfRangeError, match="descriptors"):
        rank(ranker, descriptors=np.zeros((4, 5000), dtype=np.float32))
    with pytest.raises(cage.InvalidArgumentError, match="object_descriptor"):
        rank(ranker, object_descriptor=np.zeros((2, 2)))


def test_too_many_grasps_is_out_of_range_before_any_work(ranker):
    many = np.tile(POSES[:1], (100_000, 1))
    with pytest.raises(cage.OutOfRangeError, match="at most 512"):
        rank(ranker, grasps=many, grasp_parts=None)
    with pytest.raises(cage.OutOfRangeError):
        rank(ranker, grasps=np.tile(POSES[:1], (600, 1)), grasp_parts=None)


def test_argument_mistakes(ranker):
    with pytest.raises(TypeError, match="unexpected keyword argument 'grasp'"):
        rank(ranker, grasp=POSES)
    with pytest.raises(cage.InvalidArgumentError, match="task= is required"):
        ranker.rank(object_class="mug", grasps=POSES)
    with pytest.raises(cage.InvalidArgumentError, match="task: expected str"):
        rank(ranker, task=7)
    with pytest.raises(cage.InvalidArgumentError, match="object= .* or object_class="):
        ranker.rank(task="pour", grasps=POSES)
    with pytest.raises(cage.InvalidArgumentError, match="give one of them"):
        rank(ranker, object="cage:starter_mug_1")
    with pytest.raises(cage.InvalidArgumentError, match=r"parts\[0\]"):
        rank(ranker, parts=[("handle",)])
    with pytest.raises(cage.InvalidArgumentError, match="unknown key 'afordance'"):
        rank(ranker, parts=[{"id": "handle", "afordance": "handle"}])
    with pytest.raises(cage.InvalidArgumentError, match="whole request"):
        ranker.rank(request="{}", task="pour")
    with pytest.raises(cage.InvalidArgumentError, match="grasps= is required"):
        ranker.rank(**MUG)
    with pytest.raises(cage.InvalidArgumentError, match="need object="):
        ranker.rank(**dict(MUG, grasps=["g0"]))


def test_unknown_vocabulary_is_not_found(ranker):
    with pytest.raises(cage.NotFoundError) as err:
        rank(ranker, task="juggle")
    assert isinstance(err.value, LookupError) and isinstance(err.value, cage.Error)
    assert err.value.code == "not_found" and "juggle" in err.value.message
    with pytest.raises(cage.NotFoundError):
        ranker.rank(task="pour", object="cage:no_such_object")


def test_every_error_class_has_its_code():
    names = [c.code for c in cage.errors.BY_CODE[1:]]
    assert len(names) == len(set(names)) == 15
    assert issubclass(cage.InvalidArgumentError, ValueError)
    assert issubclass(cage.DeadlineExceededError, TimeoutError)
    assert issubclass(cage.UnavailableError, ConnectionError)
    assert str(cage.NotFoundError("x")) == "not_found: x"


def test_model_and_store_errors(tmp_path):
    with pytest.raises(cage.NotFoundError):
        cage.Model.load(str(tmp_path / "missing.cage"))
    junk = tmp_path / "junk.cage"
    junk.write_bytes(b"not a model file at all")
    with pytest.raises((cage.ParseError, cage.DataLossError)):
        cage.Model.load(str(junk))
    with pytest.raises(cage.NotFoundError):
        cage.Store(str(tmp_path / "missing.db"), read_only=True)
    with pytest.raises(cage.InvalidArgumentError, match="expected a cage.Store"):
        cage.Ranker("store.db", None)


def test_none_where_an_object_is_needed(ranker):
    with pytest.raises(cage.InvalidArgumentError, match="got None"):
        cage.Ranker(None, ranker.model)
    with pytest.raises(cage.InvalidArgumentError, match="got None"):
        cage.train(None)
    with pytest.raises(cage.InvalidArgumentError, match="model is None"):
        cage.Ranker(ranker.store, None)
    with pytest.raises(cage.InvalidArgumentError, match="top_k must be int"):
        rank(ranker, top_k=1.5)
    with pytest.raises(cage.InvalidArgumentError, match="explain must be bool"):
        rank(ranker, explain="yes")


def test_ragged_lists_say_why(ranker):
    with pytest.raises(cage.InvalidArgumentError, match=r"grasps: expected a NumPy array of numbers, got list \(.*inhomogeneous"):
        rank(ranker, grasps=[[0, 0, 0, 1, 0, 0, 0], [0, 0, 0, 1]], grasp_parts=None)
    with pytest.raises(cage.InvalidArgumentError, match="descriptors"):
        rank(ranker, descriptors=[[1, 2], [3]] * 2)
