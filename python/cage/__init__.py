"""CAGE, the context-aware grasping engine, from Python.

    import numpy as np, cage
    store = cage.Store("datasets/starter/starter.ttl")
    model = cage.train(store, grasp_descriptor=False, object_descriptor=False)
    ranker = cage.Ranker(store, model)
    result = ranker.rank(task="handover", state="hot", object_class="mug",
                         parts=[("handle", "handle"), ("body", "contain")],
                         grasps=np.array([[0.06, 0, 0.06, 1, 0, 0, 0],
                                          [-0.04, 0, 0.05, 0, 0, 0, 1]]),
                         grasp_parts=["handle", "body"])
    result.p[result.order]        # N x 3: p(not suitable), p(neutral), p(suitable), best first

Offline: Store, Model, train, Ranker (what `cage rank --offline` does, in this process).
Over DDS against a `cage serve`: Client. Perception: perceive. Benchmarks: evaluate.
Every error is a cage.Error subclass named after its code (cage.NotFoundError, ...).
See docs/python.md.
"""

from .errors import (AlreadyExistsError, DataLossError, DeadlineExceededError, Error,
                     FailedPreconditionError, InternalError, InvalidArgumentError, IoError,
                     NotFoundError, OutOfRangeError, ParseError, PermissionDeniedError,
                     ResourceExhaustedError, SchemaViolationError, UnavailableError,
                     UnimplementedError)
from ._cage import (Client, Model, RankResult, Ranker, Store, __version__, evaluate, perceive,
                    train)

__all__ = [
    "Store", "Model", "train", "Ranker", "RankResult", "Client", "perceive", "evaluate",
    "Error", "InvalidArgumentError", "NotFoundError", "AlreadyExistsError",
    "FailedPreconditionError", "OutOfRangeError", "SchemaViolationError", "ParseError",
    "DataLossError", "IoError", "UnavailableError", "DeadlineExceededError", "InternalError",
    "PermissionDeniedError", "ResourceExhaustedError", "UnimplementedError",
]
