"""Paired held-out evaluation of policies in fast mode (``maslam bench paired``).

Every policy runs the same held-out starts (:func:`maslam.decision.train.held_out_worlds`,
``env.reset(seed=first_seed + i)``), deterministically, with the LSTM state carried
through each episode. Fast mode repeats exactly, so the per-start difference between two
policies holds no planner or machine noise, only what their choices do to the rest of
the run; its mean and standard error say whether one is shorter than the other. This
resolves differences of a few metres per run with a few hundred starts, which a physics
batch of 5 seeds per world cannot (docs/decision-history.md, session 16).

A policy is a weights file (``model.zip`` of ``maslam train``) or the word
``demonstrator``: the env's own demonstrator (``decision.demonstrator``, e.g. the rule
boundary-gain or the rollout teacher), stepped with its point.

The episode is the config's (``decision:`` section): with ``episode_done_completeness:
0.93`` it ends at the benchmark's 93 %. Measured per episode: the driven path
(``ExploreEnv.path_length_m``, m), the robot time (``ExploreEnv.time_s``, s), the
decisions, and the completeness at the end.

A start where a policy stops short of ``episode_done_completeness`` (L ran empty) has a
shorter path for it, not a better one. So with a done completeness set, each paired
entry also gives the difference over the starts that *both* policies finished
(``both_done``, ``path_diff_done_m``, ...), the number to read when the two finish
different starts.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from maslam.decision.config import DecisionConfig
from maslam.decision.env import ExploreEnv
from maslam.decision.errors import DecisionError
from maslam.decision.train import held_out_worlds
from maslam.structure.config import StructureParams

log = logging.getLogger(__name__)

DEMONSTRATOR = "demonstrator"
"""The policy name that runs the env's demonstrator instead of a weights file."""


def _episodes(
    policy: str,
    env: ExploreEnv,
    seeds: Sequence[int],
    progress: Callable[[str, int], None] | None,
    agreement: bool = False,
) -> np.ndarray:
    """(n, 5) float64: path (m), robot time (s), decisions, completeness at the end, and
    (with ``agreement``, else NaN) the share of the policy's decisions that chose the
    demonstrator's point in the state the policy reached (1 for the demonstrator)."""
    model = None
    if policy != DEMONSTRATOR:
        import torch

        from maslam.decision.masl import load_policy

        torch.set_num_threads(env.cfg.torch_threads)
        model = load_policy(policy, env.observation_space["map"].shape)
    rows = []
    for i, seed in enumerate(seeds):
        obs, _ = env.reset(seed=int(seed))
        state, start, n, same = None, np.array([True]), 0, 0
        while True:
            if model is None:
                point = env.demonstrated_point()
                if point is None:
                    break
                action = env.action_for(point)
                same += 1
            else:
                action, state = model.predict(
                    obs, state=state, episode_start=start, deterministic=True
                )
                start = np.array([False])
                if agreement:
                    demo = env.demonstrated_point()
                    if demo is not None and np.allclose(
                        np.asarray(action).reshape(-1), env.action_for(demo), atol=1e-6
                    ):
                        same += 1
            obs, _r, terminated, truncated, _info = env.step(action)
            n += 1
            if terminated or truncated:
                break
        agree = same / n if (n and (agreement or model is None)) else float("nan")
        rows.append((env.path_length_m, env.time_s, n, env.completeness, agree))
        if progress is not None:
            progress(policy, i + 1)
    return np.asarray(rows, dtype=np.float64)


def _or_none(x: float) -> float | None:
    """``None`` for NaN (a value not measured), so that the result stays plain JSON."""
    return None if math.isnan(x) else x


def _mean_se(x: np.ndarray) -> tuple[float, float]:
    se = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")
    return float(np.mean(x)), se


def paired_entry(
    name: str,
    base: str,
    r: np.ndarray,
    r0: np.ndarray,
    done_at: float | None,
) -> dict[str, Any]:
    """One policy's per-start rows ``r`` against the baseline's ``r0`` (both ``(n, 4)``:
    path m, time s, decisions, completeness): the mean paired differences (policy minus
    baseline) with their standard errors and the shorter / same / longer counts; with
    ``done_at`` (the episode's done completeness) also the same over the starts both
    reached it (``both_done``, ``path_diff_done_m``, ``path_ratio_done``, ...; NaN when
    there is none)."""
    dp = r[:, 0] - r0[:, 0]
    dt = r[:, 1] - r0[:, 1]
    mp, sp = _mean_se(dp)
    mt, st = _mean_se(dt)
    entry: dict[str, Any] = {
        "policy": name,
        "baseline": base,
        "path_diff_m": mp,
        "path_diff_se_m": sp,
        "time_diff_s": mt,
        "time_diff_se_s": st,
        "shorter": int((dp < -1e-9).sum()),
        "same": int((np.abs(dp) <= 1e-9).sum()),
        "longer": int((dp > 1e-9).sum()),
    }
    if done_at is not None:
        both = (r[:, 3] >= done_at - 1e-9) & (r0[:, 3] >= done_at - 1e-9)
        mpd, spd = _mean_se(dp[both]) if both.any() else (float("nan"), float("nan"))
        mtd, std = _mean_se(dt[both]) if both.any() else (float("nan"), float("nan"))
        entry.update(
            {
                "done": int((r[:, 3] >= done_at - 1e-9).sum()),
                "baseline_done": int((r0[:, 3] >= done_at - 1e-9).sum()),
                "both_done": int(both.sum()),
                "path_diff_done_m": mpd,
                "path_diff_done_se_m": spd,
                "time_diff_done_s": mtd,
                "time_diff_done_se_s": std,
                "path_ratio_done": float(r[both, 0].sum() / r0[both, 0].sum())
                if both.any()
                else float("nan"),
            }
        )
    return entry


def paired_held_out(
    policies: Sequence[str | Path],
    *,
    cfg: DecisionConfig,
    structure: StructureParams | None = None,
    episodes: int = 200,
    first_seed: int = 1000,
    progress: Callable[[str, int], None] | None = None,
    agreement: bool = False,
) -> dict[str, Any]:
    """Run every policy on the same ``episodes`` held-out starts; compare to the first.

    ``agreement``: also ask the demonstrator at each of a policy's decisions and report
    the share of decisions in which the policy chose its point (``"agreement"``, the
    mean over starts; NaN without it), which costs one demonstrator decision per step.

    Returns ``{"episodes", "first_seed", "policies": [{"policy", "path_m", "time_s",
    "decisions", "completeness", "per_episode": {"path_m": [...], ...}}],
    "paired": [{"policy", "baseline", "path_diff_m", "path_diff_se_m", "time_diff_s",
    "time_diff_se_s", "shorter", "same", "longer", ...}]}`` (means over the starts; the
    differences are policy minus baseline, per start; with ``cfg.episode_done_completeness``
    also over the starts both finished: :func:`paired_entry`). Raises :class:`DecisionError`
    for no policy, fewer than 1 episode, or a weights file that does not load.
    """
    if not policies:
        raise DecisionError("paired evaluation: no policy given")
    if episodes < 1:
        raise DecisionError(f"paired evaluation: episodes must be >= 1, got {episodes}")
    env = ExploreEnv(cfg, worlds=held_out_worlds(cfg), structure=structure)
    seeds = [first_seed + i for i in range(episodes)]
    names = [str(p) for p in policies]
    # by position, not by name: the same file may be listed twice (a repeatability check)
    runs = [_episodes(name, env, seeds, progress, agreement) for name in names]
    out: dict[str, Any] = {"episodes": episodes, "first_seed": first_seed, "policies": []}
    for name, r in zip(names, runs, strict=True):
        log.info(
            "%s: path %.1f m, time %.0f s, %.1f decisions over %d starts",
            name,
            r[:, 0].mean(),
            r[:, 1].mean(),
            r[:, 2].mean(),
            episodes,
        )
        out["policies"].append(
            {
                "policy": name,
                "path_m": float(r[:, 0].mean()),
                "time_s": float(r[:, 1].mean()),
                "decisions": float(r[:, 2].mean()),
                "completeness": float(r[:, 3].mean()),
                "agreement": _or_none(float(r[:, 4].mean())),
                "per_episode": {
                    "path_m": r[:, 0].tolist(),
                    "time_s": r[:, 1].tolist(),
                    "decisions": r[:, 2].astype(int).tolist(),
                    "completeness": r[:, 3].tolist(),
                    "agreement": [_or_none(a) for a in r[:, 4].tolist()],
                },
            }
        )
    base = names[0]
    out["paired"] = []
    for name, r in zip(names[1:], runs[1:], strict=True):
        out["paired"].append(paired_entry(name, base, r, runs[0], cfg.episode_done_completeness))
    return out


def paired_table(res: dict[str, Any]) -> str:
    """A markdown table of :func:`paired_held_out`'s result."""
    lines = [
        f"{res['episodes']} held-out starts from seed {res['first_seed']}, fast mode",
        "",
        "| policy | path (m) | time (s) | decisions | agreement with the demonstrator "
        "| path - first (m, ± s.e.) | shorter / same / longer |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, p in enumerate(res["policies"]):
        d = res["paired"][i - 1] if i else None
        diff = f"{d['path_diff_m']:+.1f} ± {d['path_diff_se_m']:.1f}" if d else "(baseline)"
        counts = f"{d['shorter']} / {d['same']} / {d['longer']}" if d else ""
        agree = p.get("agreement")
        agree_s = f"{agree:.3f}" if agree is not None else ""
        lines.append(
            f"| {p['policy']} | {p['path_m']:.1f} | {p['time_s']:.0f} | {p['decisions']:.1f} "
            f"| {agree_s} | {diff} | {counts} |"
        )
    for d in res["paired"]:
        if "both_done" not in d:
            continue
        lines.append("")
        lines.append(
            f"{d['policy']} against {d['baseline']}: done {d['done']} / {res['episodes']} "
            f"against {d['baseline_done']}; on the {d['both_done']} both finished, path "
            f"{d['path_diff_done_m']:+.1f} ± {d['path_diff_done_se_m']:.1f} m "
            f"({d['path_ratio_done']:.3f}x), time {d['time_diff_done_s']:+.0f} ± "
            f"{d['time_diff_done_se_s']:.0f} s"
        )
    return "\n".join(lines)
