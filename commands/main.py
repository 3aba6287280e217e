"""The ``sgd`` entry point: registers the subcommands and turns errors into one line.

The subcommands are loaded lazily (:class:`LazyGroup`): ``sgd --help`` lists them from the
table below without importing a command module, and ``sgd route`` imports the route command
(and what it needs of ``sgd``) only. Importing every command module and the library behind it
costs about 1 s of start-up (``python -X importtime``; ``sgd --help`` took 0.26 s with typer's
rich help, see tests/benchmarks/bench_cli_startup.py), which every command would pay.
"""

from __future__ import annotations

import importlib
import os
import sys
from dataclasses import dataclass
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from sgd.errors import SgdError

from .coercion import install_plain_coercion
from .common import configure_logging

# typer converts each option value through pydantic, ≈ 150 ms of CPU at the start of every
# command that takes one (sgd route: 0.65 s in all); plain values skip it (sgd_cli.coercion).
install_plain_coercion()

#: Every command's context: ``-h`` as well as ``--help``; help as wide as the terminal up to 120 columns.
CONTEXT_SETTINGS: dict[str, Any] = {"help_option_names": ["-h", "--help"], "max_content_width": 120}


@dataclass(frozen=True, slots=True)
class LazyCommand:
    """A subcommand: where its function (or typer app) is (a module of this package), and its one-line
    help for ``sgd --help``."""

    module: str
    attribute: str
    short_help: str
    no_args_is_help: bool = False
    #: One OpenBLAS thread (``OPENBLAS_NUM_THREADS=1`` unless set): a command whose numpy work is
    #: no matrix big enough for BLAS threads should not start (and spin) one per core.
    one_blas_thread: bool = False


# Only subcommands that work are registered (``sgd --help`` lists exactly these, in this order).
# The short help is the first line of the command's docstring (a test keeps the two equal).
COMMANDS: dict[str, LazyCommand] = {
    "fetch": LazyCommand(
        ".fetch", "fetch", "Get an operating area out of OpenStreetMap (Overpass API or a local extract)."
    ),
    "validate": LazyCommand(
        ".validate",
        "validate",
        "Check an area's OSM data before it is used: ISO 19157 quality report and mapping errors.",
    ),
    "augment": LazyCommand(
        ".augment", "augment", "Enrich a map with what navigation needs (SPEC §5, thesis table 7.2)."
    ),
    "mesh": LazyCommand(
        ".mesh",
        "mesh",
        "Build the navigation graph from an augmented OSM map (SPEC §6, thesis §7.4–7.5).",
        no_args_is_help=True,
    ),
    "route": LazyCommand(
        ".route",
        "route",
        "Plan a route that suits the user: surfaces, kinds of way, slopes, kerbs, steps; keeps right.",
        no_args_is_help=True,
        # numpy's OpenBLAS thread costs ≈ 85 ms CPU and 150 ms wall of a 0.5 s route on the embedded
        # park (2 cores, loaded; tests/benchmarks/bench_cli_startup.py); the route's one least-squares
        # fit is a 512 × 10 matrix
        one_blas_thread=True,
    ),
    "serve": LazyCommand(
        ".serve", "serve", "Serve routes and shared obstacles to robots: one JSON object per line over TCP."
    ),
    "calibrate-odom": LazyCommand(
        ".calibrate",
        "calibrate_odom",
        "Fit the wheel factors (m / factor = rev/s) and optionally the track width to recorded drives.",
        no_args_is_help=True,
    ),
    "fit-covariance": LazyCommand(
        ".covariance",
        "fit_covariance",
        "Measure the sensor covariances for the EKF from logs (thesis §8.2.2).",
        no_args_is_help=True,
    ),
    "drive": LazyCommand(
        ".drive",
        "drive",
        "Drive the robot to DEST: localise (GPS, IMU, odometry), follow the route, keep the user safe.",
        no_args_is_help=True,
    ),
    "log": LazyCommand(
        ".log", "app", "Robot logs (MCAP): record devices or the simulator; info, export, plot, import, replay."
    ),
}

VERBOSE_HELP = "More messages on stderr (-vv: debug)."
QUIET_HELP = "Only errors on stderr; no progress bars."


def _set_quiet(ctx: typer.Context, value: bool) -> None:
    # After the subcommand, -q/-v mean what they mean before it; absent, they leave it as it is.
    if value and not ctx.resilient_parsing:
        configure_logging(-1)


def _set_verbose(ctx: typer.Context, value: int) -> None:
    if value and not ctx.resilient_parsing:
        configure_logging(value)


def _verbosity(
    verbose: Annotated[
        int,
        typer.Option(
            "--verbose",
            "-v",
            count=True,
            help=VERBOSE_HELP,
            callback=_set_verbose,
            expose_value=False,
            show_default=False,
        ),
    ] = 0,
    quiet: Annotated[
        bool, typer.Option("--quiet", "-q", help=QUIET_HELP, callback=_set_quiet, expose_value=False)
    ] = False,
) -> None:
    """Only a holder of the two options (typer makes their click parameters)."""


def _verbosity_options() -> list[Any]:
    holder = typer.Typer(add_completion=False, rich_markup_mode=None)
    holder.command()(_verbosity)
    return list(typer.main.get_command(holder).params)


def _add_verbosity_options(command: Any) -> None:
    """``-q/--quiet`` and ``-v/--verbose`` on ``command`` (and every command of a group)."""
    taken = {opt for p in command.params for opt in p.opts}
    if not taken & {"-q", "--quiet", "-v", "--verbose"}:
        help_at = next((i for i, p in enumerate(command.params) if "--help" in p.opts), len(command.params))
        command.params[help_at:help_at] = _verbosity_options()
    if isinstance(command, TyperGroup):
        for sub in command.commands.values():
            _add_verbosity_options(sub)


def load_command(name: str) -> Any:
    """The click command of subcommand ``name`` (importing its module), or None."""
    entry = COMMANDS.get(name)
    if entry is None:
        return None
    if entry.one_blas_thread:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # read when numpy is first imported
    target = getattr(importlib.import_module(entry.module, __package__), entry.attribute)
    if isinstance(target, typer.Typer):
        command = typer.main.get_command(target)
    else:
        single = typer.Typer(add_completion=False, rich_markup_mode=None, context_settings=CONTEXT_SETTINGS)
        single.command(name, no_args_is_help=entry.no_args_is_help)(target)
        command = typer.main.get_command(single)
    command.name = name
    _add_verbosity_options(command)
    return command


class LazyGroup(TyperGroup):
    """A group that imports a subcommand's module only when that subcommand runs."""

    def list_commands(self, ctx: Any) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: Any, cmd_name: str) -> Any:
        return load_command(cmd_name)

    def format_commands(self, ctx: Any, formatter: Any) -> None:
        with formatter.section("Commands"):
            formatter.write_dl([(name, entry.short_help) for name, entry in COMMANDS.items()])


app = typer.Typer(
    name="sgd",
    cls=LazyGroup,
    help="Navigation for the Shared Guide Dog 4.0: maps from OSM, routes for blind users, the robot.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # plain help (click's): no rich import at start-up, flags without a <bool> metavar, wrapped at words
    rich_markup_mode=None,
    context_settings=CONTEXT_SETTINGS,
)


def _version(value: bool) -> None:
    if value:
        from sgd import __version__

        typer.echo(f"sgd {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    verbose: Annotated[int, typer.Option("--verbose", "-v", count=True, help=VERBOSE_HELP, show_default=False)] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help=QUIET_HELP)] = False,
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """Navigation for the Shared Guide Dog 4.0: maps from OSM, routes for blind users, the robot.

    Data goes to stdout (or -o), messages to stderr. Errors are one line and a non-zero
    exit code; set SGD_DEBUG=1 to see the traceback. -q and -v may also follow the
    subcommand (sgd route -q …).
    """
    configure_logging(-1 if quiet else verbose)


def main() -> None:
    """Run ``sgd``; an :class:`sgd.errors.SgdError` becomes ``sgd: error: …`` and its exit code."""
    configure_logging(0)
    try:
        app(prog_name="sgd")
    except SgdError as exc:
        if os.environ.get("SGD_DEBUG"):
            raise
        sys.stderr.write(f"sgd: error: {exc}\n")
        sys.exit(exc.exit_code)
    except BrokenPipeError:
        # The reader of our stdout went away (`sgd … | head`): not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        sys.exit(1)
    except KeyboardInterrupt:
        sys.stderr.write("sgd: interrupted\n")
        sys.exit(130)


if __name__ == "__main__":
    main()
