"""Errors that mean "bad input": the CLI prints them as one line and exits 2."""


class InputError(ValueError):
    """Bad user input: a file, a field or a configuration value out of range.

    The message is one line that names the file or key, the problem and the
    allowed range, so it can be printed as is.
    """


class ConfigError(InputError):
    """A configuration value is missing, mistyped or out of its allowed range."""
