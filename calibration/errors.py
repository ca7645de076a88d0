"""The one exception type for bad calibration input."""

__all__ = ["CalibrationError"]


class CalibrationError(ValueError):
    """Bad calibration input or an ill-posed fit.

    The message is one line a user can act on (it names the file or camera and the problem);
    the command line prints it without a traceback and exits non-zero.
    """
