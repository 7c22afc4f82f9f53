"""The one exception root of `evaluate/`."""


class EvaluateError(Exception):
    """A run directory, a stored result or a setting that evaluation cannot use (one line)."""
