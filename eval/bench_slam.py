"""``maslam eval relations|ate`` (trajectory metrics) and ``maslam bench slam``.

The benchmark drives the simulator, so it lives in ``maslam.eval`` (the only layer
that may import every other one). Heavy imports stay inside the commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

eval_app = typer.Typer(help="Trajectory accuracy metrics.", no_args_is_help=True)


@eval_app.command("relations")
def eval_relations(
    traj: Annotated[Path, typer.Argument(metavar="TRAJ", help="estimated trajectory (TUM)")],
    relations: Annotated[Path, typer.Argument(metavar="RELATIONS", help="t1 t2 dx dy dz r p y")],
    tol_ms: Annotated[float, typer.Option(help="time matching tolerance (ms)")] = 1.0,
) -> None:
    """Kümmerle et al. relation errors: n, trans_mean_m, trans_std_m, rot_mean_deg, rot_std_deg."""
    import json

    from maslam.eval.trajectory_metrics import (
        load_trajectory,
        read_relations,
        relation_errors,
        relation_summary,
    )

    t, p = load_trajectory(traj)
    trans, rot = relation_errors(t, p, read_relations(relations), tol_ns=int(tol_ms * 1e6))
    typer.echo(json.dumps(relation_summary(trans, rot)))


@eval_app.command("ate")
def eval_ate(
    est: Annotated[Path, typer.Argument(metavar="EST", help="estimated trajectory (TUM/JSON)")],
    ref: Annotated[Path, typer.Argument(metavar="REF", help="reference trajectory (TUM/JSON)")],
    tol_ms: Annotated[float, typer.Option(help="time matching tolerance (ms)")] = 1.0,
) -> None:
    """ATE after SE(2) alignment on matched timestamps: n, rmse_m, mean_m, max_m."""
    import json

    from maslam.eval.trajectory_metrics import ate, load_trajectory

    te, pe = load_trajectory(est)
    tr, pr = load_trajectory(ref)
    typer.echo(json.dumps(ate(te, pe, tr, pr, tol_ns=int(tol_ms * 1e6))))


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add ``maslam eval ...`` and ``maslam bench slam`` to the app."""
    app.add_typer(eval_app, name="eval")
