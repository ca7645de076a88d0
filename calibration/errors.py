"""The one exception type for bad calibration input."""

import re

__all__ = ["CalibrationError", "OneLineError"]


class OneLineError(ValueError):
    """An error whose message is always one line: line breaks inside it (from a library's
    message it quotes, say) become spaces."""

    def __str__(self) -> str:
        return re.sub(r"\s*\n\s*", " ", super().__str__()).strip()


class CalibrationError(OneLineError):
    """Bad calibration input or an ill-posed fit.

    The message is one line a user can act on (it names the file or camera and the problem);
    the command line prints it without a traceback and exits non-zero.
    """
