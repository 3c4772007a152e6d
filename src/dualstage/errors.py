"""Errors that mean "bad input": the CLI prints them as one line and exits 2."""


class InputError(ValueError):
    """Bad user input: a file, a field or a configuration value out of range.

    The message is one line that names the file or key, the problem and the
    allowed range, so it can be printed as is.
    """


class ConfigError(InputError):
    """A configuration value is missing, mistyped or out of its allowed range."""


def did_you_mean(name: object, choices) -> str:
    """' (did you mean X?)' for the choice closest to a mistyped ``name``, or '' when none is close."""
    import difflib

    close = difflib.get_close_matches(str(name), [str(c) for c in choices], n=1, cutoff=0.6)
    return f"; did you mean {close[0]}?" if close else ""
