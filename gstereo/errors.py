"""The one exception type users see, and the exit codes of the ``gstereo`` command.

Exit codes (what scripts and SLURM can rely on): :data:`EXIT_OK` everything asked for was done;
:data:`EXIT_FAILED` the command ran but some runs or trainings failed (its summary names them);
:data:`EXIT_USAGE` bad input or usage (one ``error: ...`` line on stderr); :data:`EXIT_INTERRUPTED`
interrupted (Ctrl-C / SIGINT), finished work is saved. :func:`exit_code` maps an exception that left a
command to its code and its one line.
"""

import difflib
import sys
from typing import Iterable

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class GStereoError(Exception):
    """A user-facing error (bad input, missing file, unknown name). Message is one line."""


def did_you_mean(name: object, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the entry of ``known`` closest to a misspelt ``name``, else ``""``."""
    close = difflib.get_close_matches(str(name), list(known), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _echo(text: str) -> None:
    print(text.splitlines()[0], file=sys.stderr)


def _usage_message(e: BaseException) -> str:
    """One line for a click-style usage error (typer's bundled click or click itself)."""
    msg = " ".join(str(e.format_message()).split())
    ctx = getattr(e, "ctx", None)
    return f"{msg} (see `{ctx.command_path} --help`)" if ctx is not None else msg


def exit_code(e: BaseException) -> int:
    """The exit code of an exception that left a command, its one ``error: ...`` line printed on stderr;
    -1 for a bug (the caller keeps its traceback)."""
    if isinstance(e, GStereoError):
        _echo(f"error: {e}")
        return EXIT_USAGE
    if isinstance(e, KeyboardInterrupt) or type(e).__name__ == "Abort":  # typer.Abort: Ctrl-C at a prompt
        return EXIT_INTERRUPTED
    if hasattr(e, "format_message") and hasattr(e, "exit_code"):  # usage errors; never import click
        print(e.format_message() if type(e).__name__ == "NoArgsIsHelpError" else f"error: {_usage_message(e)}",
              file=sys.stderr)
        return EXIT_USAGE
    if isinstance(e, (OSError, ValueError)):
        _echo(f"error: {e}")
        return EXIT_USAGE
    return -1


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """``warnings.showwarning`` of the command line: one ``warning: ...`` line on stderr."""
    _echo(f"warning: {message}")
