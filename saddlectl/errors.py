"""Exception hierarchy of saddlectl.

User mistakes (bad configuration, bad study parameters) raise :class:`ConfigError`; the CLI prints its
one-line message and exits with code 2. Numerical failures raise :class:`SolverError`.
"""


class SaddlectlError(Exception):
    """Base class of every error raised on purpose by saddlectl."""


class ConfigError(SaddlectlError, ValueError):
    """A setup or study value is missing, unknown, of the wrong dimension or non-physical.

    The message names the key path, the value found and what was expected.
    """


class SolverError(SaddlectlError, RuntimeError):
    """A numerical method failed to converge or met an ill-posed problem."""


class ConfigWarning(UserWarning):
    """A setup that runs but is near or beyond the validity of the models (names the key)."""
