"""The estwork error tree.

Every error a user can cause derives from :class:`EstworkError`; the CLI turns
it into one ``estwork: error: ...`` line and exit code 1.  ``ValueError`` and
``TypeError`` stay reserved for programmer misuse of the library API.
"""

from __future__ import annotations

__all__ = [
    "AmbiguousStreamError",
    "ConfigError",
    "CovarianceError",
    "DataError",
    "DataWarning",
    "EstworkError",
    "FilterDivergedError",
    "FilterError",
    "NotInitializedError",
    "OosmError",
    "OutputError",
    "ScenarioWarning",
    "SchemaError",
    "one_line",
    "show_warning_once",
    "warning_line",
]


class EstworkError(Exception):
    """Base of every error estwork raises on bad input."""


class DataError(EstworkError):
    """A log cannot be read or fails validation (missing topic, bad stamps, bad values)."""


class AmbiguousStreamError(DataError):
    """Several topics or streams could serve one role; the message lists them."""


class SchemaError(DataError):
    """A DataFrame column is missing or has the wrong type."""


class ConfigError(EstworkError):
    """A configuration file has an unknown, missing or mistyped key."""


class FilterError(EstworkError):
    """A filter cannot run."""


class NotInitializedError(FilterError):
    """A filter was used before ``initialize``."""


class CovarianceError(FilterError):
    """A covariance became non-finite or lost positive definiteness."""


class FilterDivergedError(CovarianceError):
    """A health check failed: the state or covariance left the plausible range (filters/health.py)."""


class OosmError(EstworkError):
    """A delayed measurement is older than the history horizon."""


class OutputError(EstworkError):
    """An output path cannot be written: it is an input, exists, or is not estwork's own."""


class DataWarning(UserWarning):
    """The data was usable but something was dropped or repaired; the message says what."""


class ScenarioWarning(DataWarning):
    """A scenario runs but will not do what it says (a gust that starts after the flight ends)."""


def one_line(text: str) -> str:
    """A library's multi-line message as one line: source echoes and caret lines dropped.

    YAML and similar parsers print the offending source line after a line ending in ``:`` and a
    ``^`` under it; both are dropped, the rest is joined with spaces.
    """
    kept: list[str] = []
    skip = False
    for raw in text.splitlines():
        line = raw.strip()
        if skip or not line or line.startswith("^"):
            skip = False
            continue
        kept.append(line)
        skip = line.endswith(":") and len(kept) > 1  # the next line echoes the source
    return " ".join(kept)


def warning_line(message: Warning | str, category: type[Warning]) -> str:
    """How estwork shows a warning: ``estwork: warning: …`` for a :class:`DataWarning`."""
    if issubclass(category, DataWarning):
        return f"estwork: warning: {message}"
    return f"estwork: {category.__name__}: {message}"


SHOWN: set[str] = set()
"""The warnings :func:`show_warning_once` has printed (a command clears it when it starts)."""


def show_warning_once(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: object = None,
    line: str | None = None,
) -> None:
    """A ``warnings.showwarning``: the warning as :func:`warning_line` on stderr, each text once
    (the same file read twice in one command says it once), without Python's source line."""
    import sys

    del filename, lineno, file, line
    if str(message) in SHOWN:
        return
    SHOWN.add(str(message))
    print(warning_line(message, category), file=sys.stderr)
