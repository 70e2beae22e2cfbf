"""Draw a run's figures in a second process while the run computes (``dobc run``).

Drawing the five figures of a run costs more CPU than designing and flying it, and the first
figure of a process costs a second more than the next (matplotlib's import, fonts, the tick
machinery's caches). :class:`FigureProcess` starts a Python process that imports matplotlib
and draws a throw-away figure while the command designs, advises and flies; then
:meth:`FigureProcess.submit` sends it the figure jobs (:func:`~dobc_cli.plots.flight.figure_jobs`,
pickled) and the staging directory of the run, and the run writes its other files while the
figures are drawn -- on a machine with two or more cores in two processes (the warm process
forks once and each half draws about half of the jobs). :meth:`FigureProcess.wait` returns the
names written.

Nothing here decides what a figure shows: the jobs are the ones :func:`plot_all` draws, with
the same data, so the PNG files are the same bytes. All-or-nothing output holds: the figures
are written into the run's staging directory (atomically, as in-process), the run commits it
only after :meth:`wait`, and :meth:`close` (always called, also on an error or Ctrl-C) ends
the process before the staging directory is removed. Should the process fail to start, die, or
fail a figure, the run draws the missing figures itself (a real error in a figure then
shows its own traceback, as without this module).

Protocol (private): the parent writes on the child's stdin the length (8 bytes, little-endian)
of one pickle ``(directory, jobs)``, then the pickle (EOF before it: nothing to draw, the
child exits); the child answers one pickle, the list of the names written, on its stdout.
"""

from __future__ import annotations

import os
import pickle
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

#: How long :meth:`FigureProcess.wait` waits for the figures before drawing them itself [s].
WAIT_S = 600.0


#: The child's first lines: the dobc_cli of the parent (``argv[1]``, the directory holding it)
#: is imported, also when the parent found it through a path of its own (a script's
#: ``sys.path``, the working directory); an installed one is not put before the standard library.
_BOOT = """import os, sys, importlib.util
root = sys.argv[1]
spec = importlib.util.find_spec("dobc_cli")
if spec is None or os.path.realpath(os.path.dirname(os.path.dirname(spec.origin))) != root:
    sys.path.insert(0, root)
from dobc_cli.plots.worker import main
main(sys.argv[2:])
"""


class FigureProcess:
    """A warm figure-drawing process (module docstring): ``with FigureProcess() as f:
    f.start()``, or call :meth:`close` in a ``finally``. Not started, it draws in this
    process."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._jobs: list = []
        self._dir: Path | None = None
        #: The figures :meth:`wait` drew in this process (none when the process drew all).
        self.drawn_here: list[str] = []

    @property
    def pid(self) -> int | None:
        """The process id of the figure process, None when none runs."""
        return self._proc.pid if self._proc is not None else None

    def start(self, preload: Sequence[str] = ()) -> FigureProcess:
        """Start the process (it imports matplotlib and warms up); a failure to start is not
        an error: the figures are then drawn in this process. ``preload``: modules the jobs'
        data will need (a multi-seed run's tables: ``dobc_cli.montecarlo``), imported during
        the warm-up."""
        root = str(Path(__file__).resolve().parents[2])  # the dobc_cli this process runs
        env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}
        try:
            # -P: the working directory is not put on sys.path (a local matplotlib.py).
            flags = ["-P"] if sys.version_info >= (3, 11) else []
            self._proc = subprocess.Popen(
                [sys.executable, *flags, "-c", _BOOT, root, *preload], env=env,
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                # Its own process group: close() ends the half it forks too, and the
                # terminal's Ctrl-C goes to this process only (which then closes it).
                start_new_session=os.name == "posix")
        except OSError:
            self._proc = None
        return self

    def submit(self, directory: Path, jobs: Sequence) -> None:
        """Send ``jobs`` (FigureJob) to draw into ``directory``; returns at once."""
        self._jobs, self._dir = list(jobs), Path(directory)
        if self._proc is None:
            return
        try:
            data = pickle.dumps((str(directory), self._jobs), protocol=pickle.HIGHEST_PROTOCOL)
            self._proc.stdin.write(len(data).to_bytes(8, "little") + data)
            self._proc.stdin.close()
            self._proc.stdin = None  # closed: communicate() must not flush it
        except (OSError, pickle.PicklingError, AttributeError, TypeError):
            self._kill()

    def wait(self) -> list[str]:
        """The names of the figures written (in job order), once every one is: those the
        process did not write are drawn here."""
        done, names = set(), [j.name for j in self._jobs]
        if self._proc is not None:
            try:
                out, _ = self._proc.communicate(timeout=WAIT_S)
                written = pickle.loads(out)
                done = {n for n in written if n in names and (self._dir / n).is_file()}
            except Exception:  # noqa: BLE001 - a dead or hung process: draw here instead
                self._kill()
        for job in self._jobs:
            if job.name not in done:
                job.draw(self._dir)
                self.drawn_here.append(job.name)
        return names

    def close(self) -> None:
        """End the process (and the half it forked) if it still runs; idempotent."""
        self._kill()

    def _kill(self) -> None:
        if self._proc is None:
            return
        if self._proc.returncode is not None:  # reaped: it ended after its forked half
            pass
        elif os.name == "posix":  # not reaped: its process group is still its own
            import signal

            try:
                os.killpg(self._proc.pid, signal.SIGKILL)  # the group: with the forked half
            except OSError:  # already gone
                pass
        elif self._proc.poll() is None:
            self._proc.kill()
        try:
            self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # pragma: no cover - an unkillable process
            pass
        for f in (self._proc.stdin, self._proc.stdout):
            try:
                if f is not None:
                    f.close()
            except OSError:  # pragma: no cover - a broken pipe
                pass
        self._proc = None

    def __enter__(self) -> FigureProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _warm_up() -> None:
    """Draw and encode a throw-away figure with what the run's figures use (stacked shared
    axes, a 3-D axes, legend, title, text box): fonts and caches load now, not on the clock."""
    import io

    from .factory import new_figure

    fig = new_figure((3, 3))
    axes = fig.subplots(2, 1, sharex=True)
    for ax in axes:
        ax.plot([0.0, 1.0], [0.0, 1.0], ls="--", label="reference")
        ax.set_ylabel("x [m]")
        ax.grid(alpha=0.3)
        ax.text(0.5, 0.8, "≡ 0 (|max| = 1e-14)", transform=ax.transAxes, fontsize=8,
                bbox={"fc": "white", "ec": "#bbbbbb"})
    for size in (7, 9):  # the sizes of annotations, tick labels of the 3-D axes, panel titles
        axes[1].annotate("±0.784 N m", (0.5, 0.5), fontsize=size)
    axes[1].set_xlabel("t [s]")
    ax3 = new_figure((2, 2)).add_subplot(1, 1, 1, projection="3d")
    ax3.plot([0, 1], [0, 1], [0, 1])
    fig.legend(fontsize=8)
    fig.suptitle("warm-up", fontsize=10)
    fig.savefig(io.BytesIO(), format="png", dpi=20)
    ax3.figure.savefig(io.BytesIO(), format="png", dpi=20)
    import numpy as np
    from PIL import Image

    Image.fromarray(np.zeros((2, 2, 3), dtype=np.uint8)).save(io.BytesIO(), format="png")


def _share(jobs: list, parts: int) -> list[list]:
    """``jobs`` in ``parts`` groups of about equal weight (largest first, to the lightest)."""
    groups: list[list] = [[] for _ in range(parts)]
    load = [0.0] * parts
    for job in sorted(jobs, key=lambda j: -j.weight):
        k = load.index(min(load))
        groups[k].append(job)
        load[k] += job.weight
    return groups


def _draw(jobs: list, directory: Path) -> list[str]:
    """Draw ``jobs`` into ``directory`` up to the first that fails; the names written (the
    parent draws the others itself, where a failure raises as it would in one process)."""
    written = []
    for job in jobs:
        try:
            job.draw(directory)
        except Exception:  # noqa: BLE001 - the parent draws it again
            break
        written.append(job.name)
    return written


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def main(preload: Sequence[str] = ()) -> None:
    """The child's side of the protocol (module docstring); ``preload``: modules to import
    after the warm-up."""
    import signal

    # Ctrl-C reaches the whole process group: the parent ends this process (close()).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        _warm_up()
        import importlib

        for module in preload:
            importlib.import_module(module)
    except Exception:  # noqa: BLE001 - the jobs still draw, only slower (or fail: redrawn)
        pass
    # Length first: a process forked from the parent (a pool) may hold the pipe open, so the
    # end of the message is not the end of the pipe.
    head = sys.stdin.buffer.read(8)
    if len(head) < 8:
        return
    size = int.from_bytes(head, "little")
    data = sys.stdin.buffer.read(size)
    if len(data) < size:
        return
    directory, jobs = pickle.loads(data)
    directory = Path(directory)
    if len(jobs) > 1 and hasattr(os, "fork") and _cores() > 1:
        mine, theirs = _share(jobs, 2)
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # the second half
            os.close(r)
            try:
                res = _draw(theirs, directory)
                with os.fdopen(w, "wb") as f:
                    f.write(pickle.dumps(res))
            finally:
                os._exit(0)
        os.close(w)
        written = _draw(mine, directory)
        with os.fdopen(r, "rb") as f:
            back = f.read()
        os.waitpid(pid, 0)
        if back:
            written += pickle.loads(back)
    else:
        written = _draw(jobs, directory)
    sys.stdout.buffer.write(pickle.dumps(written))
    sys.stdout.buffer.flush()
