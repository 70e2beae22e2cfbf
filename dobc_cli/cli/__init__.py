"""The ``dobc`` command line: thin typer commands over the library.

Exit codes: 0 ok; 2 invalid input (scenario file, override, path, design); 3 a simulation
diverged (results are still written and say so). Heavy modules (scipy, control, numba,
matplotlib, h5py) are imported inside the commands, so ``dobc --help`` starts fast.

``common`` holds the app, the shared options and the one translation of the project's errors
into an ``error:`` line and exit 2; the commands live in ``flying`` (validate, design, run,
advise), ``files`` (show, compare, export, schema, init), ``studies`` (robustness, check,
sweep; its progress bar and report tables in ``sweep_report``), ``warmup`` (compile the
kernels ahead) and ``tune`` (tune). Importing this package registers them all on :data:`app`.

May import: everything below it (the library); nothing in the library imports it.
"""

from __future__ import annotations

import gc
import sys

import typer

from ..errors import one_line
from . import files, flying, studies, tune, warmup  # noqa: F401  (registers the commands)
from .common import EXIT_INVALID, app, interruptible, own_process
from .studies import parse_axis

for _info in app.registered_commands:  # Ctrl-C in any command: one line, exit 130
    if _info.callback is not None and not hasattr(_info.callback, "__wrapped__"):
        _info.callback = interruptible(_info.callback)

__all__ = ["app", "main", "parse_axis"]


def main() -> None:
    """Console-script entry point.

    A command-line usage error (unknown option or command, a bad option value, a missing
    argument) is one line and exit 2, like a bad scenario file, instead of the framed panel.
    """
    # typer vendors click; its UsageError is reachable through the public BadParameter.
    usage_error = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
    own = own_process()  # this call runs one command: it may tune the collector (common)
    try:
        code = app(standalone_mode=False)
    except usage_error as e:
        ctx = getattr(e, "ctx", None)
        if type(e).__name__ == "NoArgsIsHelpError" and ctx is not None:
            typer.echo(ctx.get_help())
            sys.exit(EXIT_INVALID)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        typer.echo(f"error: {one_line(e.format_message())}{hint}", err=True)
        sys.exit(EXIT_INVALID)
    except (typer.Abort, KeyboardInterrupt):  # pragma: no cover - interactive
        typer.echo("interrupted: nothing was written", err=True)
        sys.exit(130)
    finally:
        own.var.reset(own)  # a caller of main() in its own process gets its state back
    # The interpreter's last collections walk every object the run made (hundreds of
    # thousands after a multi-seed run: up to a second): nothing is left to free by then.
    gc.freeze()
    sys.exit(code if isinstance(code, int) else 0)
