"""Exception hierarchy of saddlectl and the one helper that quotes a rejected value in a message.

User mistakes (bad configuration, bad study parameters) raise :class:`ConfigError`; the CLI prints its
one-line message and exits with code 2. A file that cannot be written raises :class:`OutputError` (a
:class:`ConfigError`: one line, exit 2). Numerical failures raise :class:`SolverError`, whose
:attr:`~SolverError.status` (a :class:`SolverStatus`) says what kind of failure it was. A point of a
grid that could not be computed records a :class:`PointStatus` instead of aborting the grid.
"""

import enum
import reprlib
from typing import Any

#: at most this many characters of a rejected value go into a message (:func:`show_value`)
MAX_SHOWN_CHARS = 80

_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxstring, _SHORT.maxother = 3, MAX_SHOWN_CHARS, MAX_SHOWN_CHARS
_SHORT.maxlist = _SHORT.maxtuple = _SHORT.maxdict = _SHORT.maxset = 6


class SaddlectlError(Exception):
    """Base class of every error raised on purpose by saddlectl."""


class ConfigError(SaddlectlError, ValueError):
    """A setup or study value is missing, unknown, of the wrong dimension or non-physical.

    The message names the key path, the value found and what was expected.
    """


class OutputError(ConfigError):
    """A file or folder cannot be written (a full disk, a read-only or removed folder...).

    The message names the path and the operating system's reason; :attr:`path` and :attr:`reason`
    hold them for callers that add what was kept and how to go on.
    """

    def __init__(self, message: str, *, path=None, reason: str = ""):
        super().__init__(message)
        self.path = path
        self.reason = reason


class SolverStatus(enum.StrEnum):
    """What kind of numerical failure a :class:`SolverError` reports (its :attr:`~SolverError.status`).

    ``not converged``: an iteration did not reach its tolerance (step refinement, doubling, QR
    sweeps); ``ill posed``: the problem has no (unique, stabilising) solution (a singular pencil, an
    eigenvalue on the unit circle, an unstabilisable pair, a non-definite weight); ``unstable``: the
    dynamics or the loop is not stable, so the requested stationary quantity does not exist;
    ``nonfinite``: a value overflowed or is not finite; ``failed``: any other failure.
    """

    NOT_CONVERGED = "not converged"
    ILL_POSED = "ill posed"
    UNSTABLE = "unstable"
    NONFINITE = "nonfinite"
    FAILED = "failed"


class SolverError(SaddlectlError, RuntimeError):
    """A numerical method failed to converge or met an ill-posed problem.

    Parameters
    ----------
    message : str
        One line: what failed and how to go on.
    status : SolverStatus or str
        The kind of failure (default ``failed``); a string is read as a :class:`SolverStatus` value.

    Attributes
    ----------
    status : SolverStatus
    """

    def __init__(self, message: str = "", *, status: SolverStatus | str = SolverStatus.FAILED):
        super().__init__(message)
        self.status = SolverStatus(status)

    def __reduce__(self):  # keep the status through pickling (process pools, Dask)
        return _rebuild_solver_error, (type(self), str(self), self.status.value)


def _rebuild_solver_error(cls, message: str, status: str) -> "SolverError":
    return cls(message, status=status)


class PointStatus(enum.StrEnum):
    """Outcome of one point of a grid (a column of a map, a pressure of a scan), stored by its value.

    A failed point keeps the grid going: its status reads ``"<value>: <one-line reason>"``
    (:meth:`describe`), e.g. ``failed: gas.pressure: got -1 ...``; :meth:`of` gives the enumeration
    back from a stored text. Members compare equal to their value (``PointStatus.OK == "ok"``).

    ``ok``: computed; ``failed``: the computation raised (the reason follows); ``no design``: the
    point had nothing to check (e.g. no controller design at that pressure).
    """

    OK = "ok"
    FAILED = "failed"
    NO_DESIGN = "no design"

    def describe(self, reason: str = "") -> str:
        """The stored text: the value, then ``": " + reason`` when a reason is given (<= 300 characters)."""
        return f"{self.value}: {reason}"[:300] if reason else self.value

    @classmethod
    def of(cls, text: str) -> "PointStatus":
        """The status of a stored text (``"failed: ..."`` is :attr:`FAILED`)."""
        head = str(text).split(":", 1)[0].strip()
        try:
            return cls(head)
        except ValueError:
            raise ConfigError(f"status: got {show_value(text)}, expected one of "
                              f"{', '.join(m.value for m in cls)} (optionally followed by ': reason')"
                              ) from None


class ConfigWarning(UserWarning):
    """A setup that runs but is near or beyond the validity of the models (names the key)."""


def show_value(value: Any) -> str:
    """A rejected value as a user wrote it, quoted in a message in at most about 80 characters.

    Numpy scalars show as plain numbers (no ``np.float64(...)``), floats with 6 significant digits.
    A longer value is cut with ``...`` and followed by its size: ``'aaaa...' (10000 characters)``,
    ``[0, 1, 2, ...] (a list of 1000000 items)``; only the part shown is looked at, so a huge or
    deeply nested value costs no more than a small one.
    """
    if hasattr(value, "item") and getattr(value, "ndim", None) == 0:
        value = value.item()
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 256:
        return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
    text = _SHORT.repr(value)
    size = ""
    if isinstance(value, str | bytes) and len(value) > MAX_SHOWN_CHARS:
        size = f" ({len(value)} characters)"
    elif isinstance(value, list | tuple | dict | set | frozenset) and text.endswith(("...]", "...)", "...}")):
        size = f" (a {type(value).__name__} of {len(value)} items)"
    if len(text) > MAX_SHOWN_CHARS:
        text = text[:MAX_SHOWN_CHARS - 3] + "..."
    return text + size


def show_key(path: str) -> str:
    """A key path as a message names it (unquoted), cut to about 80 characters like :func:`show_value`;
    control characters (a line break in a key) are shown escaped, so the message stays on one line."""
    if not path.isprintable():
        path = "".join(c if c.isprintable() else repr(c)[1:-1] for c in path)
    if len(path) <= MAX_SHOWN_CHARS:
        return path
    return f"{path[:MAX_SHOWN_CHARS - 3]}... ({len(path)} characters)"
