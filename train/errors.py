"""The one error type of the trainer: a clear, one-line message naming the file and reason."""


class TrainError(Exception):
    """Bad shards, stages file, config or run directory; the CLI prints it and exits 1."""
