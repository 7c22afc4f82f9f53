"""The one exception root of `sim`."""


class SimError(Exception):
    """A task, environment or recording problem, with a one-line message for the user."""
