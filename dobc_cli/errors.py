"""The project's exceptions.

Each subclasses a builtin so callers that do not know dobc can still catch them; the CLI maps
them to exit codes (``ConfigError`` and ``DesignError`` -> 2).
"""

from __future__ import annotations


class DobcError(Exception):
    """Base class of every error dobc raises on purpose."""


class ConfigError(DobcError, ValueError):
    """A scenario file, override or path is invalid.

    ``str(err)`` is one line that names the YAML path, the bad value, what is allowed and,
    where known, ``file:line``.
    """


class DesignError(DobcError, ValueError):
    """The DOBC design failed a check (controllability, observability, stability).

    ``path`` is the dotted scenario key the failure is attributed to (for ``file:line``).
    """

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path


class ResultError(DobcError, ValueError):
    """A result file is missing, unreadable or not in dobc's layout."""


def one_line(text: str) -> str:
    """``text`` with every control character escaped (``\\n``, ``\\x1b``): a message printed
    from user-controlled strings stays one line and cannot drive the terminal."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
