"""The errors a user can fix, and how the console scripts report them.

Every error that bad input can cause (a config value, a data file, a checkpoint, a run folder) is a
``SuperDepthError``; its message names what is wrong and where (the config key, the file and line). The
console scripts print such an error as one line on stderr and exit with status 2, without a traceback:
the traceback would point into our code, while the fix is in the user's input. ``SUPERDEPTH_DEBUG=1`` (or
Hydra's ``HYDRA_FULL_ERROR=1``) re-raises it for the full traceback. Anything else is a bug and keeps its
traceback.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable
from typing import Any, TypeVar

__all__ = [
    "ConfigError",
    "DataError",
    "RunFolderError",
    "SuperDepthError",
    "USAGE_EXIT_CODE",
    "one_line",
    "report_user_errors",
    "user_error_line",
    "user_error_message",
]

USAGE_EXIT_CODE = 2

F = TypeVar("F", bound=Callable[..., Any])


class SuperDepthError(Exception):
    """Base of the errors a user fixes in their input; the console scripts print them as one line."""


class ConfigError(SuperDepthError, ValueError):
    """A configuration value is missing, of the wrong type or out of range; the message names the key."""


class DataError(SuperDepthError, ValueError):
    """A data file exists but its content is wrong (size, value, format); the message names the file."""


class RunFolderError(SuperDepthError, RuntimeError):
    """A run folder holds another run, or another process is writing into it."""


def one_line(error: BaseException) -> str:
    """An error's message over several lines (Hydra's: the target, the cause, the key) as one, parts joined by
    ``; ``, for a refusal that prints as one line."""
    return "; ".join(line.strip() for line in str(error).splitlines() if line.strip())


def user_error_line(program: str, error: BaseException) -> str:
    """How a console script prints a ``SuperDepthError``: ``<program>: error: <message on one line>``."""
    return f"{program}: error: {user_error_message(error)}"


def user_error_message(error: BaseException) -> str:
    """A ``SuperDepthError``'s message with its line breaks as spaces."""
    return " ".join(str(error).split("\n"))


def _full_traceback_wanted() -> bool:
    return any(os.environ.get(name, "") not in ("", "0") for name in ("SUPERDEPTH_DEBUG", "HYDRA_FULL_ERROR"))


def report_user_errors(program: str) -> Callable[[F], F]:
    """Decorate a console script's body: a ``SuperDepthError`` becomes one line ``<program>: error: ...``
    on stderr and exit status 2 (``SystemExit`` passes through Hydra's own error handler)."""

    def decorate(function: F) -> F:
        @functools.wraps(function)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            try:
                return function(*args, **kwargs)
            except SuperDepthError as error:
                if _full_traceback_wanted():
                    raise
                print(user_error_line(program, error), file=sys.stderr)
                raise SystemExit(USAGE_EXIT_CODE) from None

        return wrapper  # type: ignore[return-value]

    return decorate
