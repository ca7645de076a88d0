"""The exception type for bad movie, experiment or table input."""

from calibration.errors import OneLineError

__all__ = ["InputError"]


class InputError(OneLineError):
    """Bad input at the level of movies, experiments or kinematics tables.

    The message is one line that names the file and the problem; the command line prints it
    without a traceback and exits non-zero.
    """
