"""pushbot: few-shot planar pushing of unknown objects."""

__version__ = "0.1.0"
