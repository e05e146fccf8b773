"""Errors the CLI reports as one line (``error: <file>: <problem>``) with a non-zero exit.

Raise a subclass of :class:`FcgError` for anything caused by the user's input (a bad file, a bad
setting, a missing run); let programming errors propagate with their traceback.
"""


class FcgError(Exception):
    """A problem with the user's input; the message names the file or key and the problem."""

    exit_code = 2


class ConfigError(FcgError):
    pass


class DatasetError(FcgError):
    pass


class RunError(FcgError):
    pass


class RecordingError(FcgError):
    pass


class OutputError(FcgError, OSError):
    """A file or folder could not be written (disk full, read-only folder, no permission).

    Also an ``OSError`` (``errno`` kept), so callers that handle storage errors still catch it.
    """

    def __str__(self) -> str:
        return str(self.strerror)
