"""The ``dobc`` command line's shared parts: the app, options, error translation, advice.

Exit codes: 0 ok; 2 invalid input (scenario file, override, path, design); 3 a simulation
diverged (results are still written and say so). Heavy modules (scipy, control, numba,
matplotlib, h5py) are imported inside the commands, so ``dobc --help`` starts fast.

Every command runs OpenBLAS (numpy's and scipy's LAPACK) on one thread unless
``OPENBLAS_NUM_THREADS`` says otherwise: dobc's matrices are at most a few dozen rows, and on a
busy 2-core machine OpenBLAS's threads waiting for each other made each ``scipy.linalg.expm``
of the advisor take 15 ms instead of 0.05 ms (a second of a warm ``dobc run``).
"""

from __future__ import annotations

import gc
from contextvars import ContextVar, Token
from pathlib import Path
from typing import Annotated

import typer

from .. import __version__
from ..errors import DesignError, DobcError, one_line

EXIT_OK, EXIT_INVALID, EXIT_DIVERGED = 0, 2, 3

app = typer.Typer(
    name="dobc",
    help="Disturbance-observer-based state-feedback control (DOBC) of quadrotors: "
    "design, simulate, sweep and check scenarios.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain (click) help: rendering it with rich costs ~0.1 s of imports on every --help.
    rich_markup_mode=None,
)

SetOpt = Annotated[
    list[str] | None,
    typer.Option("--set", "-s", metavar="KEY=VALUE",
                 help="Override a scenario value before validation, e.g. plant.mass_scale=0.7 "
                 "(repeatable; the value is read as YAML)."),
]


#: Whether this process is the command line's own (set by :func:`own_process`, from
#: :func:`dobc_cli.cli.main`): only then may a command switch the cyclic collector off and
#: freeze objects (a test or a notebook that calls a command in its own process keeps its
#: collector as it was). A context variable, not a module flag: set where the command line
#: starts and seen only inside that call.
_OWN_PROCESS: ContextVar[bool] = ContextVar("dobc_own_process", default=False)


def own_process() -> Token:
    """The process runs one command and exits (:func:`dobc_cli.cli.main`); returns the token
    that resets it."""
    return _OWN_PROCESS.set(True)


def start_up() -> None:
    """A long command's start-up begins: in the command line's own process
    (:func:`own_process`), no cyclic collection until :func:`start_up_done`.

    The imports, the scenario's validation and the advice make objects that live as long as
    the command (modules, the schema's validators, numba's registries), and the collector
    would walk them again and again as they pile up: some 330 collections, 0.15-0.25 s of
    the parent's time in a 1000-seed ``dobc run`` of ~3 s (measured with ``gc.callbacks``).
    """
    if _OWN_PROCESS.get():
        gc.disable()


def start_up_done() -> None:
    """Start-up is over: what it made is frozen (later collections skip it; it lives until the
    command exits anyway) and the collector runs again for the command's own work. (Cyclic
    garbage start-up dropped is frozen with it, so kept until exit: the pattern
    ``gc.freeze``'s documentation gives, at the cost of a little memory.)"""
    if _OWN_PROCESS.get() and not gc.isenabled():
        gc.freeze()
        gc.enable()


EXIT_INTERRUPTED = 130
#: What an interrupted command leaves behind, said in its one line; a command that writes sets
#: it (:func:`on_interrupt`) as soon as it knows its target. Reset for each command
#: (:func:`interruptible`).
_KEPT: ContextVar[str] = ContextVar("dobc_kept", default="nothing was written")


def on_interrupt(kept: str) -> None:
    """Set what Ctrl-C leaves, e.g. ``"nothing was written; results/conic is unchanged"``."""
    _KEPT.set(kept)


def interruptible(command):
    """Wrap a command: Ctrl-C is one line saying what was kept and exit 130 (not click's
    blank line); an EOFError from inside dobc is a bug (a traceback), not an abort."""
    import functools

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        import warnings

        kept = _KEPT.set("nothing was written")
        try:
            with warnings.catch_warnings():
                # numpy's overflow/invalid-value warnings on a flight that diverges as it
                # should, or a solver's before a DesignError: the outcome is reported already.
                warnings.simplefilter("ignore", RuntimeWarning)
                return command(*args, **kwargs)
        except KeyboardInterrupt:
            typer.echo(f"interrupted: {_KEPT.get()}", err=True)
            raise typer.Exit(EXIT_INTERRUPTED) from None
        except EOFError as e:  # click would report it as an abort (exit 130, a blank line)
            raise RuntimeError(f"unexpected end of input inside dobc: {e}") from e
        finally:
            _KEPT.reset(kept)

    return wrapper


def _fail(err: Exception, code: int = EXIT_INVALID) -> typer.Exit:
    typer.echo(f"error: {one_line(str(err))}", err=True)
    return typer.Exit(code)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"dobc {__version__}")
        raise typer.Exit()


@app.callback()
def _main(
    version: Annotated[bool, typer.Option("--version", callback=_version, is_eager=True,
                                          help="Print the version and exit.")] = False,
) -> None:
    """dobc: an experiment runner for DOBC of quadrotors."""
    import os

    # Before numpy is imported (the commands import it): see the module docstring.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


class _Errors:
    """The one place the project's errors become one ``error:`` line and exit code 2.

    ``with _Errors(config) as err:`` around a command's library calls; ``err.load`` reads the
    scenario and keeps where each key came from, so a :class:`DesignError` names
    ``file:line: key`` without reading the file again. An ``OSError`` (a full disk) becomes
    ``writing`` plus its reason when the block writes files; anything else is a bug and keeps
    its traceback.
    """

    def __init__(self, config: Path | None = None, *, writing: str | None = None) -> None:
        self.config = config
        self.writing = writing
        self.source = None

    def load(self, overrides: list[str] | None):
        """Load ``config`` with ``--set`` overrides (a validated Scenario)."""
        from ..scenario import load_with_source

        sc, self.source = load_with_source(self.config, overrides or ())
        return sc

    def __enter__(self) -> _Errors:
        return self

    def __exit__(self, kind, err, tb) -> bool:
        if err is None or isinstance(err, typer.Exit):
            return False
        if isinstance(err, DesignError):
            where = (self.source.locate(err.path) if self.source is not None
                     else str(self.config or ""))
            key = f" {err.path}:" if err.path else ""
            raise _fail(f"{where}:{key} {err}") from None
        if isinstance(err, DobcError):
            raise _fail(err) from None
        if isinstance(err, OSError) and self.writing is not None:
            raise _fail(f"{self.writing} ({err.strerror or err})") from None
        return False


StrictOpt = Annotated[bool, typer.Option(
    "--strict", help="Treat the advisor's warnings as errors: exit 2 before flying (for CI).")]


def _advice_lines(config: Path | str, findings) -> list[str]:
    return [f"{f.severity}: {config}: {f.code}: {f.message}" for f in findings]


def _advise(config: Path, sc, design, *, strict: bool = False, echo: bool = True):
    """The advisor's findings, printed on stderr; with ``strict`` a warning exits 2."""
    from ..advise import WARNING, advise

    findings = advise(sc, design)
    if echo:
        for line in _advice_lines(config, findings):
            typer.echo(line, err=True)
    n_warn = sum(f.severity == WARNING for f in findings)
    if strict and n_warn:
        raise _fail(f"{config}: --strict: {n_warn} advisor warning(s), nothing run")
    return findings


