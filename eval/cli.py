"""The ``maslam`` command line.

Modules register their commands through a ``register(app)`` function in their own
``cli`` module; heavy imports (torch, pybullet, gtsam, ...) happen inside commands, so
``maslam --help`` stays fast. Known errors (:class:`MaslamError`) become one line on
stderr and exit code 2; Ctrl-C exits with 130.
"""

from __future__ import annotations

import importlib
import logging
import sys
from pathlib import Path
from typing import Annotated

import typer

from maslam.slam.errors import MaslamError

app = typer.Typer(
    name="maslam",
    help="Map-Aware Active SLAM: autonomous 2D-lidar exploration with SLAM in the loop.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
config_app = typer.Typer(help="Inspect the configuration.", no_args_is_help=True)
app.add_typer(config_app, name="config")
bench_app = typer.Typer(
    help="Benchmarks: each prints one JSON object of side-by-side measurements last.",
    no_args_is_help=True,
)
app.add_typer(bench_app, name="bench")

# Modules that contribute commands, in layer order. Each has ``register(app, bench_app)``;
# the module itself must stay cheap to import (heavy imports inside the commands).
COMMAND_MODULES = (
    "maslam.eval.slam_commands",
    "maslam.sim.cli",
    "maslam.structure.cli",
    "maslam.planning.cli",
    "maslam.decision.cli",
    "maslam.eval.commands",
)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ma-slam")
    except PackageNotFoundError:  # running from a source tree without install
        return "0+unknown"


def setup_logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.DEBUG if verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
        force=True,
    )


def _version_cb(value: bool) -> None:
    if value:
        typer.echo(f"maslam {_version()}")
        raise typer.Exit()


@app.callback()
def root(
    verbose: Annotated[bool, typer.Option("--verbose", "-v", help="debug logging")] = False,
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version_cb, is_eager=True, help="print the version"),
    ] = False,
) -> None:
    setup_logging(verbose)


@config_app.command("dump")
def config_dump(
    config: Annotated[Path | None, typer.Option("--config", "-c", help="YAML file")] = None,
) -> None:
    """Print the resolved configuration (defaults + file + MASLAM__* environment) as YAML."""
    from maslam.eval.config import load_config

    typer.echo(load_config(config).to_yaml(), nl=False)


@app.command("demo")
def demo(
    out: Annotated[Path, typer.Option(help="output folder")] = Path("runs/demo"),
    maps_only: Annotated[
        bool, typer.Option("--maps-only", help="only render a map (seconds, no exploration)")
    ] = False,
) -> None:
    """Run the main job on a built-in default and print where its outputs are.

    The main job is an exploration of the built-in world env4 in fast mode with SLAM in the
    loop (about half a minute); ``--maps-only`` renders the Willow Garage map instead.
    """
    from maslam.eval.demo import run_demo

    result = run_demo(out, explore=not maps_only)
    typer.echo(f"demo outputs: {result.resolve()}")
    if not maps_only:
        typer.echo(f"  map:     {(result / 'map.png').resolve()}")
        typer.echo(f"  metrics: {(result / 'metrics.json').resolve()}")


for _name in COMMAND_MODULES:
    importlib.import_module(_name).register(app, bench_app)


def main(argv: list[str] | None = None) -> int:
    """Console entry point."""
    try:
        app(args=argv, prog_name="maslam", standalone_mode=True)
    except SystemExit as e:
        code = e.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except MaslamError as e:
        typer.echo(f"maslam: error: {e}", err=True)
        return 2
    except KeyboardInterrupt:
        typer.echo("maslam: interrupted", err=True)
        return 130
    return 0


def _entry() -> None:  # pragma: no cover - thin wrapper for ``python -m``
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    _entry()
