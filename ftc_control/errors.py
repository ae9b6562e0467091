"""Exception types of ftc_control.

Every error the package raises on purpose derives from :class:`FtcError` and from
the builtin that fits it, so callers can catch either.
"""
from __future__ import annotations


class FtcError(Exception):
    """Base class of every ftc_control error."""


class FtcParameterError(FtcError, ValueError):
    """A parameter is missing, of the wrong type or shape, or out of range.

    The message names the parameter, says what was expected and what came.
    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"parameter '{name}': {message}")
        self.name = name


class FtcInputError(FtcError, ValueError):
    """A measurement or message cannot be used (NaN, wrong length, unknown joint ...)."""


class FtcNumericalError(FtcError, ArithmeticError):
    """A computation left the finite numbers (a diverging integration, a NaN state)."""


class FtcBagError(FtcError, OSError):
    """A bag cannot be read or written (missing, truncated, exists already ...)."""


class FtcTrajectoryError(FtcInputError):
    """A trajectory command is refused (trajectory_msgs/JointTrajectory semantics).

    ``field`` names the culprit as the message's fields are written, e.g.
    ``points[3].positions[1]``, ``joint_names[2]`` or ``header.stamp``; the message says
    what was expected and what came. A refused command changes nothing.
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


class FtcClusterError(FtcError, ConnectionError):
    """A Dask cluster cannot be reached or cannot finish a study (no scheduler answers,
    no worker is left, a task keeps failing)."""
