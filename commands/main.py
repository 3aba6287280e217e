"""The ``sgd`` entry point: registers the subcommands and turns errors into one line."""

from __future__ import annotations

import os
import sys
from typing import Annotated

import typer

from . import augment, calibrate, covariance, drive, fetch, log, mesh, route, serve, validate
from .common import configure_logging

app = typer.Typer(
    name="sgd",
    help="Navigation for the Shared Guide Dog 4.0: maps from OSM, routes for blind users, the robot.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)

# Only subcommands that work are registered (``sgd --help`` lists exactly these).
app.command("fetch", no_args_is_help=False)(fetch.fetch)
app.command("validate")(validate.validate)
app.command("augment")(augment.augment)
app.command("mesh", no_args_is_help=True)(mesh.mesh)
app.command("route", no_args_is_help=True)(route.route)
app.command("serve")(serve.serve)
app.add_typer(log.app, name="log")
app.command("calibrate-odom", no_args_is_help=True)(calibrate.calibrate_odom)
app.command("fit-covariance", no_args_is_help=True)(covariance.fit_covariance)
app.command("drive", no_args_is_help=True)(drive.drive)


def _version(value: bool) -> None:
    if value:
        from sgd import __version__

        typer.echo(f"sgd {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    verbose: Annotated[
        int, typer.Option("--verbose", "-v", count=True, help="More messages on stderr (-vv: debug).")
    ] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Only errors on stderr; no progress bars.")] = False,
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit.")
    ] = False,
) -> None:
    """Navigation for the Shared Guide Dog 4.0: maps from OSM, routes for blind users, the robot.

    Data goes to stdout (or -o), messages to stderr. Errors are one line and a non-zero
    exit code; set SGD_DEBUG=1 to see the traceback.
    """
    configure_logging(-1 if quiet else verbose)


def main() -> None:
    """Run ``sgd``; an :class:`sgd.errors.SgdError` becomes ``sgd: error: …`` and its exit code."""
    from sgd.errors import SgdError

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
