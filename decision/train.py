"""Training of the MA-SLAM policy: RecurrentPPO on ``maslam/Explore-v0`` (fast mode).

:func:`train` writes into ``out``:

* ``model.zip`` -- the final policy (``RecurrentPPO.save``), loadable by the ``ma-slam``
  explorer (:mod:`maslam.decision.masl`);
* ``model.json`` -- what produced it: timesteps, seed, wall time (s), observation shape,
  the decision config;
* ``progress.csv`` -- sb3's training log (one row per PPO update);
* ``monitor.csv`` -- one row per training episode (return ``r``, length ``l``, time ``t``);
* ``checkpoints/`` -- ``ckpt_<steps>_steps.zip`` every ``checkpoint_every`` decisions;
* ``eval/`` -- periodic evaluation on held-out generated offices (``evaluations.npz``,
  ``best_model.zip``) when ``eval_every > 0``;
* ``learning_curve.png`` -- episode return over decisions (rolling mean).

torch and stable-baselines3 are imported here; the CLI imports this module lazily.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from maslam.decision.config import DecisionConfig
from maslam.decision.env import ExploreEnv, training_world
from maslam.decision.errors import DecisionError
from maslam.structure.config import StructureParams

log = logging.getLogger(__name__)

MODEL_FILE = "model.zip"
META_FILE = "model.json"


@dataclass(frozen=True)
class TrainResult:
    """Where the outputs went and how long it took (s, wall clock)."""

    model_path: Path
    meta_path: Path
    out_dir: Path
    timesteps: int
    wall_s: float
    episodes: int


def held_out_worlds(cfg: DecisionConfig) -> list[Any]:
    """The generated offices used for periodic evaluation (never trained on)."""
    return [
        training_world(cfg.eval_seed_offset + i, cfg.generated_area_m2)
        for i in range(cfg.eval_worlds)
    ]


def plot_learning_curve(monitor_csv: Path, out_png: Path, window: int = 20) -> Path | None:
    """Episode return against cumulative decisions (rolling mean of ``window`` episodes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = monitor_csv.read_text().splitlines()[2:]  # a JSON line, then the header
    if not rows:
        log.warning("no finished episode in %s: no learning curve", monitor_csv)
        return None
    data = np.array([[float(v) for v in r.split(",")[:2]] for r in rows])
    ret, length = data[:, 0], data[:, 1]
    steps = np.cumsum(length)
    k = max(1, min(window, len(ret)))
    smooth = np.convolve(ret, np.ones(k) / k, mode="valid")
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(steps, ret, ".", alpha=0.3, label="episode return")
    ax.plot(steps[k - 1 :], smooth, "-", label=f"rolling mean ({k})")
    ax.set_xlabel("decisions (env steps)")
    ax.set_ylabel("return")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return out_png


def train(
    timesteps: int,
    out: str | Path,
    *,
    seed: int = 0,
    cfg: DecisionConfig | None = None,
    checkpoint_every: int = 10_000,
    eval_every: int = 0,
    eval_episodes: int = 4,
    progress_bar: bool = False,
    env: Any = None,
    max_wall_s: float | None = None,
    demos: int = 0,
    bc_epochs: int = 30,
    workers: int = 1,
    dagger_rounds: int = 0,
    init_weights: str | Path | None = None,
    action_noise: float | None = None,
    structure: StructureParams | None = None,
    demos_file: str | Path | None = None,
) -> TrainResult:
    """Train RecurrentPPO for ``timesteps`` decisions with ``seed``; write into ``out``.

    ``env``: an :class:`ExploreEnv` to train on (default: env1 + generated offices from
    ``cfg``). ``checkpoint_every`` / ``eval_every``: decisions between checkpoints /
    held-out evaluations (0: none). ``max_wall_s``: stop early (and save as usual) once
    training has run this many seconds of wall time; ``model.json`` then records fewer
    ``timesteps`` than ``requested_timesteps``. ``demos > 0``: first collect that many
    demonstrated episodes (``workers`` processes) and clone them for ``bc_epochs`` epochs
    (:mod:`maslam.decision.imitation`; ``bc.csv``, ``bc_model.zip``), then
    ``dagger_rounds`` rounds of DAgger (the cloned policy drives ``demos`` more episodes,
    the demonstrator labels them, cloning continues on all of it), then PPO for
    ``timesteps`` decisions (0: the cloned policy is the result). ``init_weights``: start
    from that policy file's parameters instead (same shapes). ``action_noise``: after a
    warm start or ``init_weights``, scale PPO's exploration noise to about this (pre-squash
    action units; :func:`maslam.decision.imitation.set_action_noise`). ``structure``: the
    structured-map parameters of every environment (training, demonstrations, held-out
    evaluation; default :class:`StructureParams`), recorded in ``model.json``.
    ``demos_file``: demonstrations saved before (:meth:`~maslam.decision.imitation.
    Demonstrations.save`, a run's ``demos.npz``) that the first round clones instead of
    collecting ``demos`` new episodes; DAgger rounds still collect ``demos`` each.
    """
    from stable_baselines3.common.callbacks import (
        BaseCallback,
        CheckpointCallback,
        EvalCallback,
    )
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from maslam.decision.policy import make_model

    cfg = cfg if cfg is not None else DecisionConfig()
    if demos_file is not None and demos == 0:
        raise DecisionError(
            f"train: --demos-file {demos_file} needs --demos > 0 (the episodes each DAgger "
            "round collects)"
        )
    if timesteps < 0 or demos < 0 or (timesteps == 0 and demos == 0):
        raise DecisionError(
            f"train: need timesteps > 0 or demos > 0 (got timesteps={timesteps}, demos={demos})"
        )
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    structure = structure if structure is not None else StructureParams()
    base = env if env is not None else ExploreEnv(cfg, structure=structure)
    train_env = Monitor(base, str(out_dir / "monitor.csv"), info_keywords=("coverage",))
    # Returns are O(100) (DeltaC in cells); the value loss would swamp the policy's
    # gradient in the shared map encoder, so PPO sees rewards divided by a running
    # std of the return (observations untouched: the saved policy needs no wrapper).
    vec_env = VecNormalize(
        DummyVecEnv([lambda: train_env]),
        norm_obs=False,
        norm_reward=cfg.normalize_reward,
        gamma=cfg.gamma,
    )
    model = make_model(vec_env, cfg, seed=seed)
    model.set_logger(configure(str(out_dir), ["csv"]))
    callbacks: list[Any] = []
    t0 = time.perf_counter()
    bc_meta: dict[str, Any] = {}
    if init_weights is not None:
        from maslam.decision.masl import load_policy

        init = load_policy(init_weights, tuple(base.observation_space["map"].shape))
        model.policy.load_state_dict(init.policy.state_dict())
        bc_meta["init_weights"] = str(init_weights)
    if demos > 0:
        bc_meta.update(
            _warm_start(
                model,
                cfg,
                out_dir,
                demos,
                bc_epochs,
                workers,
                seed,
                dagger_rounds,
                structure,
                demos_file=demos_file,
            )
        )
    if action_noise is not None and bc_meta:
        from maslam.decision.imitation import set_action_noise

        bc_meta["log_std"] = set_action_noise(
            model, ExploreEnv(cfg, structure=structure), action_noise
        )

    class _WallBudget(BaseCallback):
        def _on_step(self) -> bool:
            return max_wall_s is None or time.perf_counter() - t0 < max_wall_s

    if max_wall_s is not None:
        callbacks.append(_WallBudget())
    if checkpoint_every > 0:
        callbacks.append(
            CheckpointCallback(checkpoint_every, str(out_dir / "checkpoints"), name_prefix="ckpt")
        )
    if eval_every > 0 and cfg.eval_worlds > 0:
        eval_env = VecNormalize(
            DummyVecEnv(
                [lambda: Monitor(ExploreEnv(cfg, worlds=held_out_worlds(cfg), structure=structure))]
            ),
            norm_obs=False,
            norm_reward=False,
            training=False,
        )
        callbacks.append(
            EvalCallback(
                eval_env,
                n_eval_episodes=eval_episodes,
                eval_freq=eval_every,
                log_path=str(out_dir / "eval"),
                best_model_save_path=str(out_dir / "eval"),
                deterministic=True,
                verbose=0,
            )
        )
    if timesteps > 0:
        try:
            model.learn(
                total_timesteps=timesteps, callback=callbacks or None, progress_bar=progress_bar
            )
        except ValueError as e:
            if "invalid values" not in str(e):
                raise
            ckpts = sorted(
                (out_dir / "checkpoints").glob("ckpt_*_steps.zip"),
                key=lambda p: int(p.stem.split("_")[1]),
            )
            last = f"; last checkpoint: {ckpts[-1]}" if ckpts else ""
            raise DecisionError(
                f"PPO diverged (NaN in the policy) after {model.num_timesteps} decisions"
                f"{last}. A small exploration noise (--action-noise) with squashed actions "
                "can do this; train again with a larger one or without it"
            ) from e
    wall = time.perf_counter() - t0
    model_path = out_dir / MODEL_FILE
    model.save(str(model_path))
    episodes = len(train_env.get_episode_rewards())
    meta = {
        "timesteps": int(model.num_timesteps),
        "requested_timesteps": int(timesteps),
        "seed": int(seed),
        "wall_s": round(wall, 2),
        "max_wall_s": max_wall_s,
        "stopped_by_wall_budget": bool(max_wall_s is not None and model.num_timesteps < timesteps),
        "episodes": episodes,
        "observation_shape": list(base.observation_space["map"].shape),
        "imitation": bc_meta or None,
        "decision_config": cfg.model_dump(),
        "structure_config": structure.model_dump(),
    }
    meta_path = out_dir / META_FILE
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")
    train_env.close()
    try:
        plot_learning_curve(out_dir / "monitor.csv", out_dir / "learning_curve.png")
    except (OSError, ValueError) as e:  # a plot must not lose a finished training
        log.warning("learning curve not written: %s", e)
    log.info(
        "trained %d decisions (%d episodes) in %.1f s -> %s",
        model.num_timesteps,
        episodes,
        wall,
        model_path,
    )
    return TrainResult(model_path, meta_path, out_dir, int(model.num_timesteps), wall, episodes)


def _warm_start(
    model: Any,
    cfg: DecisionConfig,
    out_dir: Path,
    episodes: int,
    epochs: int,
    workers: int,
    seed: int,
    dagger_rounds: int = 0,
    structure: StructureParams | None = None,
    *,
    demos_file: str | Path | None = None,
) -> dict[str, Any]:
    """Demonstrations + behaviour cloning (+ DAgger rounds) into ``model``; writes
    ``bc.csv`` and ``bc_model.zip`` (``bc_round<r>.zip`` per round); returns what
    ``model.json`` records of it."""
    import csv

    from maslam.decision.imitation import (
        Demonstrations,
        behaviour_clone,
        collect_demonstrations,
    )

    t_collect = t_clone = 0.0
    rows: list[dict[str, Any]] = []
    data = Demonstrations([])
    for r in range(dagger_rounds + 1):
        t0 = time.perf_counter()
        policy = None
        if r > 0:
            policy = out_dir / f"bc_round{r - 1}.zip"
            model.save(str(policy))
        if r == 0 and demos_file is not None:
            new = Demonstrations.load(demos_file)
            log.info(
                "demonstrations: %d episodes, %d decisions from %s",
                len(new.episodes),
                new.steps,
                demos_file,
            )
        else:
            new = collect_demonstrations(
                cfg,
                episodes,
                seed=seed + 100_003 * r,
                workers=workers,
                policy=policy,
                structure=structure,
            )
        data = Demonstrations(data.episodes + new.episodes)
        t1 = time.perf_counter()
        hist = behaviour_clone(
            model,
            data,
            epochs=epochs,
            gamma=cfg.gamma,
            seed=seed + r,
            loss=cfg.bc_loss,
            snap_scale=cfg.bc_snap_scale_m / cfg.action_radius_m,
            flips=cfg.bc_flips,
            cost_temperature_m=cfg.bc_cost_temperature_m,
            threads=max(cfg.torch_threads, workers),
        )
        t_collect += t1 - t0
        t_clone += time.perf_counter() - t1
        rows += [{**h, "epoch": int(h["epoch"]), "round": r} for h in hist]
    model.save(str(out_dir / "bc_model.zip"))
    data.save(out_dir / "demos.npz")
    fields = ["round", "epoch", "action_mse", "value_mse"]
    fields += [k for k in (rows[0] if rows else {}) if k not in fields]
    with (out_dir / "bc.csv").open("w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=fields)
        wr.writeheader()
        wr.writerows(rows)
    return {
        "demonstrator": cfg.demonstrator,
        **({"demos_file": str(demos_file)} if demos_file is not None else {}),
        "bc_loss": cfg.bc_loss,
        "bc_flips": cfg.bc_flips,
        "bc_cost_temperature_m": cfg.bc_cost_temperature_m,
        "episodes": len(data.episodes),
        "decisions": data.steps,
        "epochs": epochs,
        "dagger_rounds": dagger_rounds,
        "workers": workers,
        "collect_s": round(t_collect, 1),
        "clone_s": round(t_clone, 1),
        "final_action_mse": round(rows[-1]["action_mse"], 5) if rows else None,
    }
