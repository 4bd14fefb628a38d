"""Errors raised by the data layer."""


class DatasetError(ValueError):
    """A dataset directory or an input file is missing, malformed or inconsistent.

    The message names the offending file and says how to fix it.
    """


class SourceError(ValueError):
    """A mesh source was asked for something it cannot give (unknown attribute, bad option)."""


class DatasetWarning(UserWarning):
    """A dataset was written with less than asked (e.g. fewer held-out pairs than requested)."""
