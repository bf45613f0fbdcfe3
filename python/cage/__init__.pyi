# Type stubs of the cage package (see _cage.pyi for the extension's classes).
from ._cage import (Client as Client, Model as Model, RankResult as RankResult, Ranker as Ranker,
                    Store as Store, __version__ as __version__, evaluate as evaluate,
                    perceive as perceive, train as train)
from .errors import (AlreadyExistsError as AlreadyExistsError, DataLossError as DataLossError,
                     DeadlineExceededError as DeadlineExceededError, Error as Error,
                     FailedPreconditionError as FailedPreconditionError, InternalError as InternalError,
                     InvalidArgumentError as InvalidArgumentError, IoError as IoError,
                     NotFoundError as NotFoundError, OutOfRangeError as OutOfRangeError,
                     ParseError as ParseError, PermissionDeniedError as PermissionDeniedError,
                     ResourceExhaustedError as ResourceExhaustedError,
                     SchemaViolationError as SchemaViolationError, UnavailableError as UnavailableError,
                     UnimplementedError as UnimplementedError)

__all__: list[str]
