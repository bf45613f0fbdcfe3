"""The exceptions of the cage package: one class per cage::StatusCode.

Every error the C++ library returns as a Status arrives in Python as the class of its code,
carrying the message unchanged::

    try:
        ranker.rank(task="juggle", ...)
    except cage.NotFoundError as e:       # e.code == "not_found", e.message == "..."
        ...
    except cage.Error:                    # any other CAGE error
        ...

Each class also derives from the built-in exception a Python caller would expect
(InvalidArgumentError is a ValueError, NotFoundError a LookupError, DeadlineExceededError a
TimeoutError, IoError an OSError, ...), so generic handlers keep working.
"""


class Error(Exception):
    """A CAGE error: `code` is the status code's name ("not_found"), `message` its text."""

    code = "unknown"

    def __init__(self, message: str = ""):
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return f"{self.code}: {self.message}"


class InvalidArgumentError(Error, ValueError):
    """Malformed input the caller can fix (syntax, NaN, sizes, a wrong dtype or shape)."""
    code = "invalid_argument"


class NotFoundError(Error, LookupError):
    """Unknown node, file or vocabulary term."""
    code = "not_found"


class AlreadyExistsError(Error):
    """The thing exists already (e.g. a teach id used for another label)."""
    code = "already_exists"


class FailedPreconditionError(Error):
    """The state does not allow the operation (e.g. a read-only store, no model)."""
    code = "failed_precondition"


class OutOfRangeError(Error, ValueError):
    """A bound was exceeded (max grasps, string length)."""
    code = "out_of_range"


class SchemaViolationError(Error, ValueError):
    """A triple breaks the CAGE schema (domain, range, literal type, cardinality)."""
    code = "schema_violation"


class ParseError(Error, ValueError):
    """A file or text could not be parsed (with file:line in the message)."""
    code = "parse_error"


class DataLossError(Error):
    """A corrupt or truncated file, a checksum mismatch."""
    code = "data_loss"


class IoError(Error, OSError):
    """The OS, SQLite or PostgreSQL failed."""
    code = "io_error"


class UnavailableError(Error, ConnectionError):
    """No server, or the server was lost."""
    code = "unavailable"


class DeadlineExceededError(Error, TimeoutError):
    """No reply in time."""
    code = "deadline_exceeded"


class InternalError(Error):
    """A bug in CAGE: should not happen."""
    code = "internal"


class PermissionDeniedError(Error, PermissionError):
    """DDS Security refused the credentials, or the role may not do this."""
    code = "permission_denied"


class ResourceExhaustedError(Error):
    """A limit of this machine was reached (e.g. no free DDS participant slot)."""
    code = "resource_exhausted"


class UnimplementedError(Error, NotImplementedError):
    """The callee does not offer this operation."""
    code = "unimplemented"


# In cage::StatusCode order (index = the code's value; 0 is ok).
BY_CODE = [None, InvalidArgumentError, NotFoundError, AlreadyExistsError, FailedPreconditionError,
           OutOfRangeError, SchemaViolationError, ParseError, DataLossError, IoError,
           UnavailableError, DeadlineExceededError, InternalError, PermissionDeniedError,
           ResourceExhaustedError, UnimplementedError]

__all__ = ["Error"] + [c.__name__ for c in BY_CODE[1:]]
