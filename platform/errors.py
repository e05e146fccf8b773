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
