"""``maslam`` commands of maslam.eval: ``explore`` and the benchmarks that span modules.

Benchmarks that need several layers (for example the SLAM benchmark, which drives the
simulator) live in ``maslam.eval`` because only the top layer may import them all.
Each ``bench_<module>`` file registers its own commands.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from maslam.eval import (
    bench_compare,
    bench_explore,
    bench_planning,
    bench_slam,
    bench_structure,
)
from maslam.eval.errors import EvalError


def explore(
    world: Annotated[str, typer.Option(help="built-in world name or a world/floor-plan file")] = (
        "env2"
    ),
    method: Annotated[str, typer.Option(help="explorer (see the registry)")] = "frontier",
    seed: Annotated[int, typer.Option(help="seed of the run")] = 0,
    out: Annotated[Path | None, typer.Option(help="output folder")] = None,
    mode: Annotated[str, typer.Option(help="physics or fast")] = "physics",
    max_time: Annotated[float | None, typer.Option(help="robot-time limit (s)")] = None,
    stop_at: Annotated[
        float | None,
        typer.Option(
            help="end the run once this completeness is reached, in (0, 1], e.g. 0.93 "
            "(eval.stop_at_completeness)",
        ),
    ] = None,
    resolution: Annotated[
        float | None, typer.Option(help="m/px for image or .npy floor plans")
    ] = None,
    gif: Annotated[bool, typer.Option("--gif", help="also write an animation")] = False,
    robot_radius: Annotated[
        float | None,
        typer.Option(
            min=0.05,
            help="footprint radius (m) of the robot and of its plans "
            "(sim.robot_radius_m and planning.robot_radius_m)",
        ),
    ] = None,
    record: Annotated[
        str | None,
        typer.Option(
            help="also write SLAM's inputs (scans, wheel odometry) as a bag in the run folder: "
            "ros1, ros2-mcap or ros2-sqlite3 (eval.record); replay it with maslam replay",
        ),
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="YAML config")] = None,
) -> None:
    """Explore a world with SLAM in the loop; write metrics, maps, trajectories, plots."""
    from maslam.eval.config import load_config
    from maslam.eval.run_explore import run_explore_command

    cfg = load_config(config)
    if robot_radius is not None:
        cfg = cfg.model_copy(
            update={
                "sim": cfg.sim.model_copy(update={"robot_radius_m": robot_radius}),
                "planning": cfg.planning.model_copy(update={"robot_radius_m": robot_radius}),
            }
        )
    if stop_at is not None:
        if not 0.0 < stop_at <= 1.0:
            raise EvalError(f"--stop-at must lie in (0, 1], got {stop_at}")
        cfg = cfg.model_copy(
            update={"eval": cfg.eval.model_copy(update={"stop_at_completeness": stop_at})}
        )
    if record is not None:
        from maslam.slam.writers import BAG_FORMATS

        if record not in BAG_FORMATS:
            raise EvalError(f"--record must be one of {', '.join(BAG_FORMATS)}, got {record!r}")
        cfg = cfg.model_copy(update={"eval": cfg.eval.model_copy(update={"record": record})})
    out = out or Path("runs") / f"explore-{Path(world).stem}-{method}-{seed}"
    metrics = run_explore_command(
        cfg,
        world=world,
        method=method,
        seed=seed,
        out=out,
        mode=mode,
        max_time_s=max_time,
        resolution=resolution,
        gif=gif,
    )
    t93 = metrics["time_to_93_s"]
    typer.echo(
        f"{metrics['world']} / {metrics['method']} / seed {seed}: "
        f"{100 * metrics['stop_completeness']:.1f} % at {metrics['stop_time_s']:.0f} s "
        f"({metrics['stop_reason']}), 93 % at {'never' if t93 is None else f'{t93:.0f} s'}; "
        f"outputs: {out.resolve()}"
    )
    if metrics["partial"]:
        raise typer.Exit(130)


def train(
    timesteps: Annotated[
        int,
        typer.Option(
            min=0, help="PPO decisions (env steps) to train; ~20/s on one core (0: imitation only)"
        ),
    ] = 100_000,
    seed: Annotated[int, typer.Option(help="seed of the policy and the environment")] = 0,
    out: Annotated[Path, typer.Option(help="output folder")] = Path("runs/train"),
    checkpoint_every: Annotated[
        int, typer.Option(min=0, help="decisions between checkpoints (0: none)")
    ] = 10_000,
    eval_every: Annotated[
        int, typer.Option(min=0, help="decisions between held-out evaluations (0: none)")
    ] = 10_000,
    eval_episodes: Annotated[int, typer.Option(min=1, help="episodes per evaluation")] = 4,
    max_wall_min: Annotated[
        float | None, typer.Option(min=0.1, help="stop (and save) after this many minutes")
    ] = None,
    progress: Annotated[bool, typer.Option(help="show a progress bar")] = True,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="YAML config")] = None,
    demos: Annotated[
        int,
        typer.Option(min=0, help="demonstrated episodes to clone before PPO (0: PPO from scratch)"),
    ] = 0,
    bc_epochs: Annotated[int, typer.Option(min=1, help="behaviour-cloning epochs")] = 30,
    workers: Annotated[
        int, typer.Option(min=1, help="processes collecting the demonstrations")
    ] = 1,
    dagger_rounds: Annotated[
        int, typer.Option(min=0, help="DAgger rounds after the first cloning")
    ] = 0,
    init_weights: Annotated[
        Path | None, typer.Option(help="start PPO from this policy file (e.g. a cloned one)")
    ] = None,
    demos_file: Annotated[
        Path | None,
        typer.Option(
            help="demonstrations recorded before (a run's demos.npz) to clone first, instead "
            "of collecting --demos episodes for the first round (DAgger rounds still collect)"
        ),
    ] = None,
    action_noise: Annotated[
        float | None,
        typer.Option(
            min=0.0,
            help="rescale PPO's exploration noise after a warm start (pre-tanh units; "
            "default: keep the policy's own)",
        ),
    ] = None,
) -> None:
    """Train the MA-SLAM policy (RecurrentPPO, fast mode) on env1 + generated offices.

    The ``decision:`` section of the config (file, then ``MASLAM__DECISION__*``
    variables) sets the environment, network and PPO parameters, the ``structure:``
    section the structured map (and so the boundary points L) of every training
    environment; the resolved config is written to ``OUT/config.yaml``.
    """
    from maslam.decision.train import train as run_training
    from maslam.eval.config import load_config
    from maslam.eval.rundir import prepare_run_dir

    cfg = load_config(config)
    prepare_run_dir(out, cfg)
    res = run_training(
        timesteps,
        out,
        seed=seed,
        cfg=cfg.decision,
        checkpoint_every=checkpoint_every,
        eval_every=eval_every,
        eval_episodes=eval_episodes,
        progress_bar=progress,
        max_wall_s=None if max_wall_min is None else 60.0 * max_wall_min,
        demos=demos,
        bc_epochs=bc_epochs,
        workers=workers,
        dagger_rounds=dagger_rounds,
        init_weights=init_weights,
        demos_file=demos_file,
        action_noise=action_noise,
        structure=cfg.structure,
    )
    typer.echo(
        f"trained {res.timesteps} decisions ({res.episodes} episodes) in {res.wall_s:.1f} s: "
        f"{res.model_path}"
    )


def bench_paired(
    policies: Annotated[
        str,
        typer.Option(
            help="comma-separated weights files (model.zip) or 'demonstrator' (the env's "
            "decision.demonstrator); the first is the baseline"
        ),
    ],
    episodes: Annotated[int, typer.Option(min=1, help="held-out starts")] = 200,
    first_seed: Annotated[int, typer.Option(help="seed of the first start")] = 1000,
    out: Annotated[
        Path | None, typer.Option(help="write the result (per-start values too) to this JSON")
    ] = None,
    config: Annotated[Path | None, typer.Option("--config", "-c", help="YAML config")] = None,
    agreement: Annotated[
        bool,
        typer.Option(
            help="also report how often each policy chose the demonstrator's point in the "
            "states it reached (one demonstrator decision more per step)"
        ),
    ] = False,
) -> None:
    """Policies on the same held-out starts (fast mode, deterministic): driven path and
    robot time per start, and each policy's paired difference to the first (mean ±
    s.e.). The episode is the config's decision section (set
    decision.episode_done_completeness: 0.93 for the benchmark's 93 %). Prints a markdown
    table, then one JSON object (without the per-start values) as the last line."""
    import json

    from maslam.decision.paired import paired_held_out, paired_table
    from maslam.eval.config import load_config

    cfg = load_config(config)
    names = [p for p in policies.split(",") if p]

    def progress(name: str, i: int) -> None:
        if i % 20 == 0 or i == episodes:
            typer.echo(f"{name}: {i}/{episodes}", err=True)

    res = paired_held_out(
        names,
        cfg=cfg.decision,
        structure=cfg.structure,
        episodes=episodes,
        first_seed=first_seed,
        progress=progress,
        agreement=agreement,
    )
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(res, indent=1) + "\n")
    typer.echo(paired_table(res))
    brief = {
        **res,
        "policies": [{k: v for k, v in p.items() if k != "per_episode"} for p in res["policies"]],
    }
    typer.echo(json.dumps(brief))


def train_branch(
    episodes: Annotated[
        int, typer.Option(min=1, help="fast-mode episodes of the rule that give the labels")
    ] = 1000,
    first_seed: Annotated[int, typer.Option(help="seed of the first episode")] = 50_000,
    worlds: Annotated[
        int, typer.Option(min=1, help="generated offices the episodes draw from")
    ] = 5000,
    radius_m: Annotated[
        float, typer.Option(min=0.1, help="candidates within this path cost (m) are labelled")
    ] = 10.0,
    min_area_m2: Annotated[
        float, typer.Option(min=0.0, help="the smallest side branch (m^2) of the labels")
    ] = 8.0,
    epochs: Annotated[int, typer.Option(min=1, help="training epochs")] = 40,
    seed: Annotated[int, typer.Option(help="seed of the network and its batches")] = 0,
    data: Annotated[
        Path | None,
        typer.Option(help="labels collected before (a run's data.npz) instead of collecting"),
    ] = None,
    out: Annotated[Path, typer.Option(help="output folder")] = Path("runs/train-branch"),
    config: Annotated[Path | None, typer.Option("--config", "-c", help="YAML config")] = None,
) -> None:
    """Train the learned branch test (decision.branch_model; docs/decision-history.md, session
    25): the rule boundary-gain drives fast-mode episodes on generated offices, every
    candidate within --radius-m of path is labelled by the privileged test (its unexplored
    region of the true world is a side branch of at least --min-area-m2, not the largest),
    and a small CNN learns that label from a 9.6 m crop of the map. Writes OUT/branch.pt,
    OUT/data.npz (the labels), OUT/metrics.json and OUT/config.yaml."""
    import json
    import time

    import numpy as np

    from maslam.decision.branch import collect_branch_data, train_branch_model
    from maslam.decision.env import ExploreEnv
    from maslam.eval.config import load_config
    from maslam.eval.rundir import prepare_run_dir

    if data is not None and not data.is_file():
        raise EvalError(f"labels file {data} does not exist")
    cfg = load_config(config)
    dec = cfg.decision.model_copy(
        update={"demonstrator": "boundary-gain", "warmup_decisions": 0, "generated_worlds": worlds}
    )
    cfg = cfg.model_copy(update={"decision": dec})
    prepare_run_dir(out, cfg)
    t0 = time.perf_counter()
    if data is None:
        env = ExploreEnv(dec, structure=cfg.structure)

        def progress(i: int, n: int) -> None:
            if i % 10 == 0 or i == n:
                typer.echo(f"labels: episode {i}/{n} ({time.perf_counter() - t0:.0f} s)", err=True)

        arrays = collect_branch_data(
            env,
            episodes=episodes,
            first_seed=first_seed,
            radius_m=radius_m,
            min_area_m2=min_area_m2,
            progress=progress,
        )
        np.savez_compressed(out / "data.npz", **arrays)
    else:
        with np.load(data) as z:
            arrays = {k: z[k] for k in z.files}
    collect_s = time.perf_counter() - t0

    def on_epoch(epoch: int, m: dict[str, float]) -> None:
        typer.echo(
            f"epoch {epoch}/{epochs}: loss {m['train_loss']:.3f}, held-out accuracy "
            f"{m['accuracy']:.3f} (always no {m['accuracy_always_no']:.3f}), precision "
            f"{m['precision']:.3f}, recall {m['recall']:.3f}",
            err=True,
        )

    model, metrics = train_branch_model(
        arrays,
        radius_m=radius_m,
        min_area_m2=min_area_m2,
        epochs=epochs,
        seed=seed,
        progress=on_epoch,
    )
    model.meta.update(
        episodes=episodes if data is None else None,
        first_seed=first_seed,
        worlds=worlds,
        labels=len(arrays["labels"]),
        positive_share=float(np.mean(arrays["labels"])),
        collect_s=collect_s,
        seed=seed,
    )
    path = model.save(out / "branch.pt")
    (out / "metrics.json").write_text(json.dumps(model.meta, indent=1) + "\n")
    typer.echo(
        f"branch model: {path} ({len(arrays['labels'])} labels, {metrics['accuracy']:.3f} held out)"
    )


def register(app: typer.Typer, bench_app: typer.Typer) -> None:
    """Add this module's commands to the ``maslam`` app (and its ``bench`` group)."""
    app.command("explore")(explore)
    app.command("train")(train)
    app.command("train-branch")(train_branch)
    bench_app.command("paired")(bench_paired)
    for mod in (bench_slam, bench_structure, bench_planning, bench_explore, bench_compare):
        mod.register(app, bench_app)
