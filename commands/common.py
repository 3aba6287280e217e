"""What every subcommand shares: option bundles, the output emitter, progress, errors.

A flag means the same on every command:

- ``-o/--output PATH`` — where the data goes (default ``-`` = stdout), written atomically;
- ``--format`` — the format of that data (each command lists the formats it can write);
- ``--plot PATH`` — a PNG or SVG picture of the result, where a command has one;
- ``-q/--quiet`` and ``-v/--verbose`` (on ``sgd`` itself) — how much goes to stderr.

Data goes to stdout (or ``-o``), messages and progress to stderr.
"""

from __future__ import annotations

import io
import logging
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

__all__ = [
    "AddressesOption",
    "FullHelpGroup",
    "InputArgument",
    "MapOption",
    "OutputOption",
    "PlotOption",
    "ProfilesOption",
    "configure_logging",
    "emit_bytes",
    "emit_json",
    "emit_report",
    "emit_text",
    "message",
    "progress_count",
    "progress_reporter",
    "progress_unit",
    "stderr_console",
    "stop_on_signals",
]

OutputOption = Annotated[
    str,
    typer.Option("--output", "-o", help="Write the data here ('-' = stdout); written atomically.", metavar="PATH"),
]
InputArgument = Annotated[
    str,
    typer.Argument(help="Input file ('-' = stdin).", metavar="IN", show_default=False),
]
# The map, its addresses and extra profiles mean the same on route, serve and drive.
MapOption = Annotated[
    Path | None,
    typer.Option(
        "--map",
        help="A .npz graph, a .nav file or an augmented .osm (default: the embedded Lohmühlenpark).",
        metavar="MAP",
    ),
]
AddressesOption = Annotated[
    Path | None,
    typer.Option("--addresses", help="Address list (.adr or .json) to use instead of the map's.", metavar="FILE"),
]
ProfilesOption = Annotated[
    list[Path] | None,
    typer.Option(
        "--profiles",
        help="More profiles: a YAML file, a directory of them, or the thesis's users XML (repeatable).",
        metavar="FILE|DIR",
    ),
]
PlotOption = Annotated[
    Path | None,
    typer.Option("--plot", help="Also draw the result as a picture (.png or .svg).", metavar="OUT.png|OUT.svg"),
]


def first_paragraph(text: str | None) -> str:
    """The first paragraph of a help text as one line."""
    return " ".join((text or "").strip().split("\n\n")[0].split())


class FullHelpGroup(TyperGroup):
    """A group whose command list shows each command's first help paragraph wrapped at words
    (click cuts it at 45 characters with "...")."""

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        rows = []
        for name in self.list_commands(ctx):
            command = self.get_command(ctx, name)
            if command is not None and not command.hidden:
                rows.append((name, first_paragraph(command.short_help or command.help)))
        if rows:
            with formatter.section("Commands"):
                formatter.write_dl(rows)


def _quiet() -> bool:
    # --quiet raises the "sgd" logger to ERROR; that logger is the one switch for stderr chatter.
    return not logging.getLogger("sgd").isEnabledFor(logging.WARNING)


def stderr_console() -> Any:
    """A rich console on stderr (imported lazily: rich costs start-up time)."""
    from rich.console import Console

    return Console(stderr=True, highlight=False, soft_wrap=True)


def message(text: str) -> None:
    """One line for the user on stderr (suppressed by ``--quiet``)."""
    if not _quiet():
        sys.stderr.write(text.rstrip("\n") + "\n")
        sys.stderr.flush()


def _write(data: bytes, output: str | os.PathLike[str] | None) -> None:
    # sgd.fileio (gzip, bz2, tempfile, the input limits) and json here, not at the top: `sgd --help`
    # writes no data, and they were 7-20 ms of its ≈ 0.15 s CPU (python -X importtime, loaded machine)
    from sgd.fileio import atomic_output

    with atomic_output(output) as out:
        out.write(data)


def emit_bytes(data: bytes, output: str | os.PathLike[str] | None) -> None:
    """Write raw bytes to ``output`` (``-`` = stdout) atomically."""
    _write(data, output)


def emit_json(obj: Any, output: str | os.PathLike[str] | None) -> None:
    """Write a JSON document (UTF-8, indented, newline-terminated)."""
    import json  # not at the top: see _write

    text = json.dumps(obj, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
    _write(text.encode("utf-8"), output)


def emit_text(renderable: Any, output: str | os.PathLike[str] | None, *, width: int = 100) -> None:
    """Write text or a rich renderable (tables …) as plain text; colour only on a terminal."""
    if isinstance(renderable, str):
        text = renderable if renderable.endswith("\n") or not renderable else renderable + "\n"
        _write(text.encode("utf-8"), output)
        return
    from rich.console import Console

    to_terminal = (output is None or str(output) == "-") and sys.stdout.isatty()
    if to_terminal:
        Console(highlight=False).print(renderable)
        return
    buffer = io.StringIO()
    Console(file=buffer, width=width, color_system=None, highlight=False, force_terminal=False).print(renderable)
    _write(buffer.getvalue().encode("utf-8"), output)


ProgressCallback = Callable[[float, float | None, str], None]

#: What the library's progress callbacks count, by the start of their description: a file read or
#: a download counts bytes (sgd.osm.io, sgd.osm.fetch), a recording seconds and a simulation
#: simulated seconds (sgd.robotlog.record), meshing its stages (sgd.map.mesh).
PROGRESS_UNITS: tuple[tuple[str, str], ...] = (
    ("reading", "bytes"),
    ("downloading", "bytes"),
    ("recording", "s"),
    ("simulating", "simulated s"),
    ("meshing", "stages"),
)


def progress_unit(description: str) -> str:
    """What a progress bar with this description counts (``elements`` when not known)."""
    return next((unit for prefix, unit in PROGRESS_UNITS if description.startswith(prefix)), "elements")


def _size(n: float) -> str:
    for unit in ("bytes", "kB", "MB", "GB"):
        if n < 1000 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} GB"  # pragma: no cover - the loop returns


def progress_count(done: float, total: float | None, unit: str) -> str:
    """The count beside a progress bar: ``1.2/3.4 MB``, ``12/60 s``, ``2/4 stages``, ``1200 elements``."""
    if unit == "bytes":
        return f"{_size(done)}/{_size(total)}" if total else _size(done)
    done_text = f"{done:.0f}"
    return f"{done_text}/{total:.0f} {unit}" if total else f"{done_text} {unit}"


@contextmanager
def progress_reporter(*, enabled: bool = True) -> Iterator[ProgressCallback | None]:
    """A progress callback drawing rich progress bars on stderr, or None.

    Bars appear only on an interactive stderr and not with ``--quiet``, so logs and
    pipelines stay clean. Each distinct description gets its own bar, counting what its
    library callback counts (:func:`progress_unit`): bytes, seconds, stages or elements.
    """
    if not enabled or _quiet() or not sys.stderr.isatty():
        yield None
        return
    # rich only here (a progress bar on a terminal): it costs start-up time otherwise.
    from rich.progress import BarColumn, Progress, ProgressColumn, TextColumn, TimeElapsedColumn
    from rich.text import Text

    class CountColumn(ProgressColumn):
        def render(self, task: Any) -> Text:
            return Text(progress_count(task.completed, task.total, task.fields["unit"]), style="progress.download")

    tasks: dict[str, Any] = {}
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        CountColumn(),
        TimeElapsedColumn(),
        console=stderr_console(),
        transient=True,
    ) as bar:

        def update(done: float, total: float | None, description: str) -> None:
            task = tasks.get(description)
            if task is None:
                task = tasks[description] = bar.add_task(description, total=total, unit=progress_unit(description))
            if done == done:  # NaN means "alive, position unknown"
                bar.update(task, completed=done, total=total)

        yield update


class CliLogHandler(logging.Handler):
    """Library log records → ``sgd: warning: …`` lines on stderr."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            level = record.levelname.lower()
            sys.stderr.write(f"sgd: {level}: {record.getMessage()}\n")
        except Exception:
            self.handleError(record)


def configure_logging(verbosity: int) -> None:
    """Route the library's logging to stderr at the chosen verbosity."""
    level = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(verbosity, logging.DEBUG)
    root = logging.getLogger("sgd")
    root.handlers[:] = [CliLogHandler()]
    root.setLevel(level)
    root.propagate = False


def stop_on_signals() -> threading.Event:
    """An event set by SIGINT/SIGTERM: long commands (a recording, a replay, a drive) end cleanly on it
    — the wheels stop, the log is closed and indexed — instead of dying mid-write."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, handler)
    return stop


def emit_report(result: Any, format: str, render: Callable[[Any], str], *, command: str) -> None:
    """A calibration-style result on stdout (``--format json`` or the rendered text), its warnings on stderr."""
    if format == "json":
        emit_json(result.to_dict(), "-")
    else:
        emit_text(render(result), "-")
    for text in result.warnings:
        message(f"{command}: warning: {text}")
