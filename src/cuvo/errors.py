"""User-facing errors.

A `UserError` is a mistake in the user's input (a bad file, a wrong option, a broken dataset tree). The CLI
prints its message as one line and exits with status 1, without a traceback. Library callers can catch it
like any `ValueError`.
"""


class UserError(ValueError):
    """An error caused by user input; the message names the file, key or value at fault."""


class WeightsError(UserError):
    """A weights file or mapping does not fit the model, or cannot be read safely."""


class DataFormatError(UserError):
    """A file exists but its content does not follow the expected format."""

    def __init__(self, path, message, line=None):
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {message}")
        self.path = path
        self.line = line
