"""Imitation warm start of the recurrent policy, before PPO.

PPO from a random policy learns slowly on two CPU cores (42k-94k decisions reached
neither the frontier explorer's speed nor a stable policy, see docs/decision-history.md). A
warm start gives PPO a competent policy to improve on:

1. :func:`collect_demonstrations`: episodes of ``maslam/Explore-v0`` driven by the
   demonstrator (:mod:`maslam.decision.teacher`: the feasible point of L nearest by
   path), recording the observations, the demonstrator's actions and the rewards;
   with ``policy=`` the cloned policy drives and the demonstrator only labels the
   states it reaches (DAgger rounds: a cloned policy drifts into states the
   demonstrator never visits).
2. :func:`behaviour_clone`: supervised training of the *same* recurrent policy that PPO
   trains -- the actor's deterministic action ``tanh(mean)`` regressed onto the
   demonstrated action (mean squared error), and the critic onto the demonstrations'
   discounted returns divided by their standard deviation (the scale PPO's
   ``VecNormalize`` reward scaling gives it), whole episodes through the LSTMs.

torch is imported here; :mod:`maslam.decision.train` calls both when ``demos > 0``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.decision.config import DecisionConfig
from maslam.decision.env import ExploreEnv
from maslam.decision.errors import DecisionError
from maslam.structure.config import StructureParams

log = logging.getLogger(__name__)

#: the keys of the environment's Dict observation (the candidate head adds one)
OBS_KEYS = ("map", "prev_action", "completeness")
CANDIDATES_OBS = "candidates"
#: targets of tanh regression are kept inside (-1, 1) so the pre-tanh mean stays finite
_ACTION_LIMIT = 0.98


@dataclass(frozen=True)
class Demonstrations:
    """Demonstrated episodes, each a dict of arrays over its steps.

    ``obs``: ``{"map": (T, 3, F, G), "prev_action": (T, 2), "completeness": (T, 1)}``
    float32 (with the candidate head also ``"candidates": (T, max_candidates, 5)``,
    its table); ``actions``: ``(T, 2)`` float32 in [-1, 1]; ``rewards``: ``(T,)`` float64
    (the environment's reward, unnormalised). Optional, for the snap loss:
    ``candidates`` ``(T, K, 2)`` float32, the feasible points of L at each step as
    unclipped actions (NaN-padded to the step with most points), and ``choice``
    ``(T,)`` int64, the index of the demonstrator's point among them. With the rollout
    demonstrator also ``costs`` ``(T, K)`` float32: the rollout cost (m) of each point
    it rolled out (NaN for the others), which a soft cloning target reads.
    """

    episodes: list[dict[str, Any]]

    @property
    def steps(self) -> int:
        return int(sum(len(e["actions"]) for e in self.episodes))

    def save(self, path: str | Path) -> Path:
        """Write all episodes to one ``.npz`` (maps as int8: M' holds only -1, 0, 1)."""
        p = Path(path)
        arrays: dict[str, NDArray[Any]] = {"n": np.array(len(self.episodes))}
        for i, e in enumerate(self.episodes):
            arrays[f"{i}/map"] = np.asarray(e["obs"]["map"]).astype(np.int8)
            for k in OBS_KEYS[1:]:
                arrays[f"{i}/{k}"] = np.asarray(e["obs"][k], dtype=np.float32)
            if CANDIDATES_OBS in e["obs"]:  # the candidate head's table
                arrays[f"{i}/obs_{CANDIDATES_OBS}"] = np.asarray(
                    e["obs"][CANDIDATES_OBS], dtype=np.float32
                )
            arrays[f"{i}/actions"] = np.asarray(e["actions"], dtype=np.float32)
            arrays[f"{i}/rewards"] = np.asarray(e["rewards"], dtype=np.float64)
            if "candidates" in e:
                arrays[f"{i}/candidates"] = np.asarray(e["candidates"], dtype=np.float32)
                arrays[f"{i}/choice"] = np.asarray(e["choice"], dtype=np.int64)
            if "costs" in e:
                arrays[f"{i}/costs"] = np.asarray(e["costs"], dtype=np.float32)
        np.savez_compressed(p, **arrays)
        return p

    @classmethod
    def load(cls, path: str | Path) -> Demonstrations:
        """Read episodes written by :meth:`save`."""
        p = Path(path)
        try:
            eps = []
            with np.load(p) as z:
                for i in range(int(z["n"])):
                    obs = {"map": z[f"{i}/map"].astype(np.float32)}
                    obs.update({k: z[f"{i}/{k}"] for k in OBS_KEYS[1:]})
                    if f"{i}/obs_{CANDIDATES_OBS}" in z:
                        obs[CANDIDATES_OBS] = z[f"{i}/obs_{CANDIDATES_OBS}"]
                    e = {"obs": obs, "actions": z[f"{i}/actions"], "rewards": z[f"{i}/rewards"]}
                    if f"{i}/candidates" in z:
                        e["candidates"] = z[f"{i}/candidates"]
                        e["choice"] = z[f"{i}/choice"]
                    if f"{i}/costs" in z:
                        e["costs"] = z[f"{i}/costs"]
                    eps.append(e)
        except (OSError, KeyError, ValueError) as e:
            raise DecisionError(f"{p}: not a demonstrations file ({e})") from e
        return cls(eps)

    def returns(self, gamma: float) -> list[NDArray[np.float64]]:
        """Discounted return from every step of every episode."""
        out = []
        for e in self.episodes:
            r = np.asarray(e["rewards"], dtype=np.float64)
            g = np.zeros_like(r)
            acc = 0.0
            for t in range(len(r) - 1, -1, -1):
                acc = r[t] + gamma * acc
                g[t] = acc
            out.append(g)
        return out


def _pad_steps(per_step: list[NDArray[np.float32]], tail: tuple[int, ...]) -> NDArray[np.float32]:
    """Stack per-step ``(K_t, *tail)`` arrays into ``(T, max K_t, *tail)``, NaN where a
    step has fewer rows (the candidates ``tail=(2,)``, the rollout costs ``tail=()``)."""
    k = max(1, max(len(c) for c in per_step))
    out = np.full((len(per_step), k, *tail), np.nan, dtype=np.float32)
    for t, c in enumerate(per_step):
        out[t, : len(c)] = c
    return out


def _rollout_costs(env: ExploreEnv, feasible: NDArray[np.float64]) -> NDArray[np.float32]:
    """The rollout demonstrator's costs (m) of its last choice, one per feasible point
    (NaN for the points it did not roll out, all NaN when it had no choice to make)."""
    out = np.full(len(feasible), np.nan, dtype=np.float32)
    if env.rollout_costs is None or env.rollout_points is None or not len(feasible):
        return out
    for p, c in zip(env.rollout_points, env.rollout_costs, strict=True):
        out[int(np.argmin(((feasible - p) ** 2).sum(axis=1)))] = c
    return out


def _collect(
    cfg: DecisionConfig,
    episodes: int,
    seed: int,
    policy_path: str | None = None,
    structure: StructureParams | None = None,
) -> list[dict[str, Any]]:
    env = ExploreEnv(cfg, structure=structure)
    model = None
    if policy_path is not None:
        import torch

        from maslam.decision.masl import load_policy

        torch.set_num_threads(cfg.torch_threads)
        model = load_policy(policy_path, env.observation_space["map"].shape)
    out: list[dict[str, Any]] = []
    obs, _ = env.reset(seed=seed)
    t0 = time.perf_counter()
    for ep in range(episodes):
        lstm_state = None
        steps: dict[str, list[Any]] = {
            k: [] for k in ("actions", "rewards", "candidates", "choice", "costs")
        }
        seen: dict[str, list[Any]] = {k: [] for k in obs}
        while True:
            point = env.demonstrated_point()
            if point is None:
                break
            a = env.action_for(point)
            feasible = env.feasible_points()
            for k in seen:
                seen[k].append(obs[k])
            steps["actions"].append(a)
            # the demonstrator's point is one of the feasible points (the same test)
            steps["candidates"].append(env.candidate_actions(feasible))
            steps["choice"].append(
                int(np.argmin(((feasible - point) ** 2).sum(axis=1))) if len(feasible) else -1
            )
            if cfg.demonstrator == "rollout":
                steps["costs"].append(_rollout_costs(env, feasible))
            act = a
            if model is not None:  # DAgger: the learner drives, the demonstrator labels
                act, lstm_state = model.predict(
                    obs,
                    state=lstm_state,
                    episode_start=np.array([len(steps["actions"]) == 1]),
                    deterministic=True,
                )
            obs, r, terminated, truncated, _info = env.step(act)
            steps["rewards"].append(r)
            if terminated or truncated:
                break
        if steps["actions"]:
            out.append(
                {
                    "obs": {k: np.stack(v).astype(np.float32) for k, v in seen.items()},
                    "actions": np.stack(steps["actions"]).astype(np.float32),
                    "rewards": np.asarray(steps["rewards"], dtype=np.float64),
                    "candidates": _pad_steps(steps["candidates"], (2,)),
                    "choice": np.asarray(steps["choice"], dtype=np.int64),
                    **(
                        {"costs": _pad_steps(steps["costs"], ())}
                        if cfg.demonstrator == "rollout"
                        else {}
                    ),
                }
            )
        # progress: a teacher's episode takes a minute (the rollouts), a rule's a second
        log.info(
            "demonstrations (seed %d): episode %d / %d, %d decisions, %.0f s so far",
            seed,
            ep + 1,
            episodes,
            len(steps["actions"]),
            time.perf_counter() - t0,
        )
        obs, _ = env.reset()
    return out


def collect_demonstrations(
    cfg: DecisionConfig | None,
    episodes: int,
    *,
    seed: int = 0,
    workers: int = 1,
    policy: str | Path | None = None,
    structure: StructureParams | None = None,
) -> Demonstrations:
    """``episodes`` demonstrated episodes of the training environment of ``cfg`` (its
    structured map built with ``structure``, default :class:`StructureParams`).

    ``policy``: a policy file that drives instead of the demonstrator, which only labels
    each visited state with its own action (DAgger: the states the learner reaches).

    Worker ``w`` of ``workers`` (processes) runs its share of the episodes in its own
    environment seeded ``seed + 7919 * w``, so the result depends only on ``seed`` and
    ``workers``.
    """
    cfg = cfg if cfg is not None else DecisionConfig()
    if episodes < 1:
        raise DecisionError(f"demonstrations: need at least 1 episode, got {episodes}")
    workers = max(1, min(workers, episodes))
    pol = None if policy is None else str(policy)
    share = [episodes // workers + (w < episodes % workers) for w in range(workers)]
    t0 = time.perf_counter()
    if workers == 1:
        eps = _collect(cfg, share[0], seed, pol, structure)
    else:
        with ProcessPoolExecutor(workers) as pool:
            futs = [
                pool.submit(_collect, cfg, n, seed + 7919 * w, pol, structure)
                for w, n in enumerate(share)
            ]
            eps = [e for f in futs for e in f.result()]
    demos = Demonstrations(eps)
    log.info(
        "demonstrations%s: %d episodes, %d decisions in %.1f s (%d workers)",
        "" if policy is None else f" (DAgger, {policy} driving)",
        len(eps),
        demos.steps,
        time.perf_counter() - t0,
        workers,
    )
    return demos


def _batch(
    eps: list[dict[str, Any]], returns: list[NDArray[np.float64]], th: Any
) -> tuple[dict[str, Any], Any, Any, Any, Any]:
    """Pad a list of episodes to the longest: obs (n * T, ...), actions, value targets,
    mask, episode starts -- sequence-major as sb3-contrib's ``_process_sequence`` wants."""
    n = len(eps)
    t_max = max(len(e["actions"]) for e in eps)

    obs = {}
    for k in eps[0]["obs"]:
        arr = np.zeros((n, t_max, *eps[0]["obs"][k].shape[1:]), dtype=np.float32)
        for i, e in enumerate(eps):
            arr[i, : len(e["actions"])] = e["obs"][k]
        obs[k] = th.as_tensor(arr.reshape(n * t_max, *arr.shape[2:]))
    act = np.zeros((n, t_max, 2), dtype=np.float32)
    ret = np.zeros((n, t_max), dtype=np.float32)
    mask = np.zeros((n, t_max), dtype=np.float32)
    for i, e in enumerate(eps):
        t = len(e["actions"])
        act[i, :t] = np.clip(e["actions"], -_ACTION_LIMIT, _ACTION_LIMIT)
        ret[i, :t] = returns[i]
        mask[i, :t] = 1.0
    starts = np.zeros((n, t_max), dtype=np.float32)
    starts[:, 0] = 1.0
    return (
        obs,
        th.as_tensor(act.reshape(-1, 2)),
        th.as_tensor(ret.reshape(-1)),
        th.as_tensor(mask.reshape(-1)),
        th.as_tensor(starts.reshape(-1)),
    )


def _batch_candidates(eps: list[dict[str, Any]], th: Any) -> tuple[Any, Any] | None:
    """Candidates ``(n * T, K, 2)`` (NaN-padded) and choices ``(n * T,)`` (-1 where a
    step has none) of a batch, laid out like :func:`_batch`; None when an episode of
    the batch was recorded without them."""
    if any("candidates" not in e for e in eps):
        return None
    n = len(eps)
    t_max = max(len(e["actions"]) for e in eps)
    k = max(e["candidates"].shape[1] for e in eps)
    cand = np.full((n, t_max, k, 2), np.nan, dtype=np.float32)
    choice = np.full((n, t_max), -1, dtype=np.int64)
    for i, e in enumerate(eps):
        t, ke = e["candidates"].shape[:2]
        cand[i, :t, :ke] = e["candidates"]
        choice[i, :t] = e["choice"]
    return th.as_tensor(cand.reshape(n * t_max, k, 2)), th.as_tensor(choice.reshape(-1))


def _batch_costs(eps: list[dict[str, Any]], k: int) -> NDArray[np.float32]:
    """The rollout costs ``(n * T, k)`` (m, NaN where a point was not rolled out, on
    padding and beyond the table's ``k`` rows; a whole step NaN where its cheapest point
    lies beyond them, as the hard choice is then not scored) of a batch laid out like
    :func:`_batch`."""
    t_max = max(len(e["actions"]) for e in eps)
    out = np.full((len(eps), t_max, k), np.nan, dtype=np.float32)
    for i, e in enumerate(eps):
        full = np.asarray(e["costs"], dtype=np.float32)
        c = full[:, :k].copy()
        has = np.isfinite(full).any(axis=1)
        best = np.argmin(np.where(np.isfinite(full), full, np.inf), axis=1)
        c[has & (best >= k)] = np.nan
        out[i, : len(c), : c.shape[1]] = c
    return out.reshape(len(eps) * t_max, k)


def soft_cost_targets(costs: NDArray[np.floating], temperature_m: float) -> NDArray[np.float32]:
    """Soft choices from rollout costs: each row ``p_k ~ exp(-(c_k - min c) / T)`` over
    its finite costs ``c`` (m; ``T = temperature_m``), 0 where NaN; all-zero rows where
    fewer than two points were rolled out (no choice to learn from the costs)."""
    c = np.asarray(costs, dtype=np.float64)
    ok = np.isfinite(c)
    lo = np.where(ok, c, np.inf).min(axis=1, keepdims=True)
    with np.errstate(invalid="ignore"):
        p = np.where(ok, np.exp(-(c - lo) / float(temperature_m)), 0.0)
    p[ok.sum(axis=1) < 2] = 0.0
    s = p.sum(axis=1, keepdims=True)
    return (p / np.where(s > 0, s, 1.0)).astype(np.float32)


def _batch_choice(eps: list[dict[str, Any]], th: Any) -> Any:
    """The demonstrator's choices ``(n * T,)`` of a batch laid out like :func:`_batch`
    (-1 on padding and where a step had no feasible point)."""
    t_max = max(len(e["actions"]) for e in eps)
    choice = np.full((len(eps), t_max), -1, dtype=np.int64)
    for i, e in enumerate(eps):
        choice[i, : len(e["choice"])] = e["choice"]
    return th.as_tensor(choice.reshape(-1))


def mirror_episode(e: dict[str, Any], flip_x: bool, flip_y: bool) -> dict[str, Any]:
    """Episode ``e`` mirrored along x (the observation's columns and the actions' first
    component) and / or y (rows, second component): the map window is centred on the
    robot (within half an ROI) and actions are offsets in the window's axes, so a
    mirrored episode is as valid a demonstration as the original. Returns new arrays
    (``e`` itself when neither flip)."""
    if not (flip_x or flip_y):
        return e
    sign = np.array([-1.0 if flip_x else 1.0, -1.0 if flip_y else 1.0], dtype=np.float32)
    axes = tuple(a for a, f in ((-1, flip_x), (-2, flip_y)) if f)
    out = dict(e)
    out["obs"] = {**e["obs"], "map": np.ascontiguousarray(np.flip(e["obs"]["map"], axis=axes))}
    if "geo" in e["obs"]:  # the geodesic channels of a mirrored map are mirrored
        out["obs"]["geo"] = np.ascontiguousarray(np.flip(e["obs"]["geo"], axis=axes))
    out["obs"]["prev_action"] = e["obs"]["prev_action"] * sign
    out["actions"] = e["actions"] * sign
    if "candidates" in e:
        out["candidates"] = e["candidates"] * sign
    return out


def snap_loss(action: Any, candidates: Any, choice: Any, *, scale: float) -> tuple[Any, Any]:
    """Cross-entropy of the AOU's snap (torch; per step).

    The AOU sends an action to the *nearest* feasible point of L, so what matters is in
    whose Voronoi cell the action lands, not how far it is from the demonstrated point.
    With ``d_k`` the distance of ``action`` ``(B, 2)`` to candidate ``k`` of
    ``candidates`` ``(B, K, 2)`` (NaN = no candidate) and ``scale`` in action units,
    ``p_k = softmax(-d_k^2 / scale^2)`` is a soft version of that snap; the loss is
    ``-log p_choice``. Regressing the mean (squared error) instead averages two
    distant good choices into a point between them that snaps to neither.

    Returns ``(loss (B,), hit (B,) bool)``: ``hit`` is the hard snap landing on the
    choice. Steps with ``choice < 0`` give 0 and no hit.
    """
    import torch as th

    valid = ~th.isnan(candidates[..., 0])
    c = th.nan_to_num(candidates)
    d2 = ((action[:, None, :] - c) ** 2).sum(dim=-1)
    logits = th.where(valid, -d2 / scale**2, th.full_like(d2, -1e9))
    ok = choice >= 0
    idx = th.clamp(choice, min=0)
    loss = th.nn.functional.cross_entropy(logits, idx, reduction="none") * ok
    hit = (logits.argmax(dim=1) == idx) & ok
    return loss, hit


def _geodesic(maps: NDArray[np.float32], th: Any, chunk: int = 256) -> NDArray[np.float16]:
    """:func:`maslam.decision.policy.geodesic_channels` of ``maps`` ``(T, 3, F, G)``."""
    from maslam.decision.policy import geodesic_channels

    out = []
    with th.no_grad():
        for b in range(0, len(maps), chunk):
            out.append(geodesic_channels(th.as_tensor(maps[b : b + chunk])).numpy())
    return np.concatenate(out).astype(np.float16)


def _action_cells(act: Any, rows: int, cols: int) -> Any:
    """Flat observation-cell index (row * cols + col) of map-frame actions ``(B, 2)``."""
    import torch as th

    col = th.clamp(th.floor((act[:, 0] + 1.0) * 0.5 * cols), 0, cols - 1).long()
    row = th.clamp(th.floor((act[:, 1] + 1.0) * 0.5 * rows), 0, rows - 1).long()
    return row * cols + col


def behaviour_clone(
    model: Any,
    demos: Demonstrations,
    *,
    epochs: int = 30,
    batch_episodes: int = 16,
    learning_rate: float = 1e-3,
    value_coef: float = 0.5,
    gamma: float = 0.99,
    seed: int = 0,
    loss: str = "mse",
    snap_scale: float = 0.1,
    snap_mse_weight: float = 0.1,
    flips: bool = False,
    cost_temperature_m: float = 0.0,
    threads: int | None = None,
    on_epoch: Callable[[int, float, float], None] | None = None,
) -> list[dict[str, float]]:
    """Fit ``model.policy`` (a RecurrentPPO policy) to ``demos``; returns per epoch the
    mean ``action_mse`` (squared error of the deterministic action, action units) and
    ``value_mse`` (of the normalised return).

    The MLP head is fitted by squared error of ``tanh(mean)`` (``loss="mse"``), or
    (``loss="snap"``) by :func:`snap_loss` over the recorded feasible points with
    ``snap_scale`` (action units) plus ``snap_mse_weight`` times the squared error; the
    snap loss also reports ``snap_hit`` (fraction of steps whose hard snap lands on the
    demonstrated point). ``flips``: each epoch mirrors every episode at random along x
    and / or y (:func:`mirror_episode`: four times the data from one symmetry of the
    task). The point head
    (:class:`~maslam.decision.policy.PointLstmPolicy`, map-frame actions) by the
    cross-entropy of its cell logits against the demonstrated action's cell (also
    reported, as ``cell_cross_entropy``). The candidate head
    (:class:`~maslam.decision.policy.CandidateLstmPolicy`) by the cross-entropy of its
    logits over the listed feasible points against the demonstrator's choice (reported as
    ``candidate_cross_entropy`` and ``candidate_hit``, the fraction of steps whose argmax
    is the choice). ``cost_temperature_m > 0`` (candidate head, demonstrations with
    ``costs``): the target is instead the soft choice :func:`soft_cost_targets` over the
    points the rollout demonstrator rolled out. ``threads``: torch threads while cloning
    (then restored); cloning runs big batches, unlike inference, so it gains from the
    cores collection used.
    """
    import torch as th
    from stable_baselines3.common.policies import BasePolicy

    from maslam.decision.policy import CandidateLstmPolicy, PointLstmPolicy

    if not demos.episodes:
        raise DecisionError("behaviour cloning: no demonstrated episodes")
    kind = loss  # the name "loss" is reused for the training loss below
    if kind not in ("mse", "snap"):
        raise DecisionError(f"behaviour cloning: unknown loss {loss!r}; valid: mse, snap")
    if kind == "snap" and any("candidates" not in e for e in demos.episodes):
        raise DecisionError(
            "behaviour cloning: the snap loss needs demonstrations recorded with their "
            "feasible points (collect them again with this version)"
        )
    if flips and isinstance(model.policy, PointLstmPolicy | CandidateLstmPolicy):
        raise DecisionError("behaviour cloning: mirrored episodes need the MLP action head")
    cand = isinstance(model.policy, CandidateLstmPolicy)
    if cand and any("choice" not in e or CANDIDATES_OBS not in e["obs"] for e in demos.episodes):
        raise DecisionError(
            "behaviour cloning: the candidate head needs demonstrations recorded with its "
            "observation (decision.action_head: candidate) and the demonstrator's choice"
        )
    if cost_temperature_m < 0:
        raise DecisionError(
            f"behaviour cloning: cost_temperature_m must be >= 0, got {cost_temperature_m}"
        )
    if cost_temperature_m > 0 and (not cand or any("costs" not in e for e in demos.episodes)):
        raise DecisionError(
            "behaviour cloning: a soft cost target needs the candidate head and "
            "demonstrations of the rollout demonstrator (decision.demonstrator: rollout), "
            "which record each rolled-out point's cost"
        )
    if kind == "snap" and not snap_scale > 0:
        raise DecisionError(f"behaviour cloning: snap_scale must be > 0, got {snap_scale}")
    threads_before = th.get_num_threads()
    if threads is not None:
        th.set_num_threads(max(1, int(threads)))
    try:
        return _clone(
            model,
            demos,
            th,
            BasePolicy,
            kind,
            cand,
            epochs,
            batch_episodes,
            learning_rate,
            value_coef,
            gamma,
            seed,
            snap_scale,
            snap_mse_weight,
            flips,
            cost_temperature_m,
            on_epoch,
        )
    finally:
        th.set_num_threads(threads_before)


def _clone(
    model: Any,
    demos: Demonstrations,
    th: Any,
    BasePolicy: Any,
    kind: str,
    cand: bool,
    epochs: int,
    batch_episodes: int,
    learning_rate: float,
    value_coef: float,
    gamma: float,
    seed: int,
    snap_scale: float,
    snap_mse_weight: float,
    flips: bool,
    cost_temperature_m: float,
    on_epoch: Callable[[int, float, float], None] | None,
) -> list[dict[str, float]]:
    """The epochs of :func:`behaviour_clone` (its checks done)."""
    from maslam.decision import policy as policy_module
    from maslam.decision.policy import PointLstmPolicy

    policy = model.policy
    policy.set_training_mode(True)
    rets = demos.returns(gamma)
    scale = float(np.std(np.concatenate(rets))) or 1.0
    rets = [r / scale for r in rets]
    opt = th.optim.Adam(policy.parameters(), lr=learning_rate)
    rng = np.random.default_rng(seed)
    hidden = policy.lstm_actor.hidden_size
    point = isinstance(policy, PointLstmPolicy)
    rows, cols = policy.map_shape if point else (0, 0)
    # only what the policy reads (demonstrations recorded for the candidate head also
    # clone into another head)
    wanted = set(policy.observation_space.spaces)
    episodes = [
        {**e, "obs": {k: v for k, v in e["obs"].items() if k in wanted}} for e in demos.episodes
    ]
    extractors = {id(fe): fe for fe in (policy.pi_features_extractor, policy.vf_features_extractor)}
    geo = point or cand or any(getattr(fe, "geodesic", False) for fe in extractors.values())
    if geo:
        # the parameter-free channels (point head, geodesic features), once per
        # demonstrated state (float16: 3 x F x G per state) instead of once per epoch
        episodes = [
            {**e, "obs": {**e["obs"], "geo": _geodesic(e["obs"]["map"], th)}} for e in episodes
        ]
    shared = policy.pi_features_extractor is policy.vf_features_extractor
    # batches of episodes of similar length (shuffled within a length band, the batch
    # order shuffled each epoch): little padding through the CNNs
    by_length = np.argsort([len(e["actions"]) for e in episodes], kind="stable")
    history: list[dict[str, float]] = []
    for epoch in range(epochs):
        band = 4 * batch_episodes
        order = np.concatenate(
            [rng.permutation(by_length[b : b + band]) for b in range(0, len(by_length), band)]
        )
        batches = [order[b : b + batch_episodes] for b in range(0, len(order), batch_episodes)]
        sums = np.zeros(3)
        ce_sum = 0.0
        hit_sum = 0.0
        w_sum = 0.0
        for bi in rng.permutation(len(batches)):
            idx = batches[bi]
            eps = [episodes[i] for i in idx]
            if flips:
                eps = [mirror_episode(e, *rng.integers(0, 2, size=2).astype(bool)) for e in eps]
            obs, act, ret, mask, starts = _batch(eps, [rets[i] for i in idx], th)
            snap = _batch_candidates(eps, th) if kind == "snap" and not cand else None
            n = len(idx)
            zeros = (th.zeros(1, n, hidden), th.zeros(1, n, hidden))
            if geo:
                g = obs.pop("geo")
                for fe in extractors.values():
                    fe.precomputed_geo = g
            feats = BasePolicy.extract_features(policy, obs, policy.pi_features_extractor)
            latent_pi, _ = policy._process_sequence(feats, zeros, starts, policy.lstm_actor)
            latent_pi = policy.mlp_extractor.forward_actor(latent_pi)
            if cand:
                # the candidate head: cross-entropy of its logits against the
                # demonstrator's choice among the listed points (a choice beyond the
                # table's max_candidates rows is not scored)
                logits = policy.candidate_logits(latent_pi)
                target = _batch_choice(eps, th)
                w = mask * ((target >= 0) & (target < logits.shape[1])).float()
                fe = policy.features_extractor
                if fe.prior is not None:
                    # a choice the rule's prior masks out (its filters read the table a
                    # little differently from the demonstrator: path for distance) would
                    # pour every gradient of its batch into undoing the mask
                    tp = fe.prior_logits.gather(1, target.clamp(0, logits.shape[1] - 1)[:, None])
                    w = w * (tp[:, 0] >= policy_module.PRIOR_MASKED_BELOW).float()
                ce = th.nn.functional.cross_entropy(
                    logits, target.clamp(0, logits.shape[1] - 1), reduction="none"
                )
                if cost_temperature_m > 0:
                    soft = th.as_tensor(
                        soft_cost_targets(_batch_costs(eps, logits.shape[1]), cost_temperature_m)
                    )
                    if fe.prior is not None:  # no mass on the points the prior masks out
                        soft = soft * (fe.prior_logits >= policy_module.PRIOR_MASKED_BELOW)
                    mass = soft.sum(dim=1, keepdim=True)
                    has = mass[:, 0] > 0
                    soft = soft / mass.clamp(min=1e-12)
                    logp = th.log_softmax(logits, dim=1)
                    soft_ce = -(soft * logp.clamp(min=-1e4)).sum(dim=1)
                    # a step the teacher rolled out: its soft choice; else its hard one
                    ce = th.where(has, soft_ce, ce)
                a_loss = (ce * w).sum() / w.sum().clamp(min=1.0)
                with th.no_grad():
                    _, xy = policy.choices(latent_pi)
                    pick = logits.argmax(dim=1)
                    hard = xy[th.arange(len(pick)), pick]
                    a_err = (((hard - act) ** 2).sum(dim=1) * mask).sum() / mask.sum()
                    hit_sum += float(((pick == target).float() * w).sum())
                    ce_sum += float((ce * w).sum())
                    w_sum += float(w.sum())
            elif point:
                # the point head: cross-entropy of the cell logits against the
                # demonstrated action's cell; the reported error is the argmax cell's
                logits = policy.cell_logits(latent_pi)
                ce = th.nn.functional.cross_entropy(
                    logits, _action_cells(act, rows, cols), reduction="none"
                )
                a_loss = (ce * mask).sum() / mask.sum()
                with th.no_grad():
                    hard = policy.cell_xy[logits.argmax(dim=1)]
                    a_err = (((hard - act) ** 2).sum(dim=1) * mask).sum() / mask.sum()
            else:
                mean = th.tanh(policy.action_net(latent_pi))
                a_loss = (((mean - act) ** 2).sum(dim=1) * mask).sum() / mask.sum()
                a_err = a_loss.detach()
                if snap is not None:
                    ce, hit = snap_loss(mean, snap[0], snap[1], scale=snap_scale)
                    a_loss = (ce * mask).sum() / mask.sum() + snap_mse_weight * a_loss
                    hit_sum += float((hit.float() * mask).sum())
            vfeats = (
                feats
                if shared
                else BasePolicy.extract_features(policy, obs, policy.vf_features_extractor)
            )
            latent_vf, _ = policy._process_sequence(vfeats, zeros, starts, policy.lstm_critic)
            value = policy.value_net(policy.mlp_extractor.forward_critic(latent_vf)).flatten()
            v_loss = (((value - ret) ** 2) * mask).sum() / mask.sum()
            if geo:
                for fe in extractors.values():
                    fe.precomputed_geo = None
            loss = a_loss + value_coef * v_loss
            opt.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
            opt.step()
            m = float(mask.sum())
            sums += (a_err.item() * m, v_loss.item() * m, m)
            if not cand:
                ce_sum += a_loss.item() * m
        rec = {
            "epoch": float(epoch),
            "action_mse": float(sums[0] / sums[2]),
            "value_mse": float(sums[1] / sums[2]),
            **({"cell_cross_entropy": ce_sum / sums[2]} if point else {}),
            **(
                {
                    "candidate_cross_entropy": ce_sum / max(w_sum, 1.0),
                    "candidate_hit": hit_sum / max(w_sum, 1.0),
                }
                if cand
                else {}
            ),
            **(
                {"snap_loss": ce_sum / sums[2], "snap_hit": hit_sum / sums[2]}
                if kind == "snap" and not cand
                else {}
            ),
        }
        history.append(rec)
        if on_epoch is not None:
            on_epoch(epoch, rec["action_mse"], rec["value_mse"])
        log.info(
            "behaviour cloning epoch %d: action mse %.4f, value mse %.4f%s",
            epoch,
            rec["action_mse"],
            rec["value_mse"],
            f", cell cross-entropy {rec['cell_cross_entropy']:.3f}" if point else "",
        )
        if kind == "snap" and not cand:
            log.info("  snap loss %.3f, snap hit %.3f", rec["snap_loss"], rec["snap_hit"])
        if cand:
            log.info(
                "  candidate cross-entropy %.3f, hit %.3f",
                rec["candidate_cross_entropy"],
                rec["candidate_hit"],
            )
    policy.set_training_mode(False)
    return history


def set_action_noise(model: Any, env: ExploreEnv, std: float, *, samples: int = 8) -> float:
    """Scale the gSDE exploration noise of ``model`` so that PPO's first rollouts perturb
    the (pre-squash) action by about ``std``; returns the ``log_std`` set.

    A fresh policy's ``log_std = 0`` gives a noise of about the norm of the actor's latent
    (several units before the tanh: nearly random actions), which would wash out a cloned
    policy in the first PPO updates. The latent norm is measured on ``samples`` reset
    observations of ``env`` (median). Policies without gSDE are left as they are (nan).
    """
    import math

    import torch as th
    from stable_baselines3.common.policies import BasePolicy

    policy = model.policy
    if not getattr(policy, "use_sde", False):
        return float("nan")
    norms = []
    with th.no_grad():
        for i in range(samples):
            obs, _ = env.reset(seed=10_007 + i)
            t_obs = {k: th.as_tensor(v[None]) for k, v in obs.items()}
            hidden = policy.lstm_actor.hidden_size
            zeros = (th.zeros(1, 1, hidden), th.zeros(1, 1, hidden))
            feats = BasePolicy.extract_features(policy, t_obs, policy.pi_features_extractor)
            latent, _ = policy._process_sequence(feats, zeros, th.ones(1), policy.lstm_actor)
            latent = policy.mlp_extractor.forward_actor(latent)
            norms.append(float(latent.norm()))
    norm = float(np.median(norms)) or 1.0
    log_std = math.log(std / norm)
    policy.log_std.data.fill_(log_std)
    log.info("exploration noise: latent norm %.2f -> log_std %.2f (std %.3g)", norm, log_std, std)
    return log_std


def on_policy_agreement(
    model: Any,
    cfg: DecisionConfig | None = None,
    *,
    env: ExploreEnv | None = None,
    episodes: int = 12,
    seed: int = 12345,
) -> dict[str, float]:
    """How closely ``model`` follows the demonstrator in the states *it* reaches.

    Runs ``episodes`` episodes of the training environment with the policy's
    deterministic actions; at each step compares the AOU's point with the
    demonstrator's choice in the same state. Returns ``steps``, ``agree`` (fraction of
    steps with the same point, within 0.1 m), ``within_2m`` and ``median_off_m`` (m),
    and ``action_mse`` (squared action error, summed over both components). ``env``: the
    environment to run (default: a new one from ``cfg``).
    """
    from maslam.decision.teacher import demonstration_action

    cfg = cfg if cfg is not None else DecisionConfig()
    env = env if env is not None else ExploreEnv(cfg)
    obs, _ = env.reset(seed=seed)
    off: list[float] = []
    err: list[float] = []
    for _ in range(episodes):
        state = None
        start = True
        while True:
            want = env.demonstrated_point()
            label = None
            if want is not None:
                label = demonstration_action(
                    want,
                    env.sm.frame,
                    env.robot.ground_truth_pose(),
                    action_frame=env.cfg.action_frame,
                    radius_m=env.cfg.action_radius_m,
                )
            a, state = model.predict(
                obs, state=state, episode_start=np.array([start]), deterministic=True
            )
            start = False
            obs, _r, terminated, truncated, info = env.step(a)
            if want is not None and label is not None and info["target"] is not None:
                off.append(float(np.linalg.norm(info["target"] - want)))
                err.append(float(((np.asarray(a, dtype=np.float64).reshape(2) - label) ** 2).sum()))
            if terminated or truncated:
                break
        obs, _ = env.reset()
    o = np.asarray(off)
    if len(o) == 0:
        return {
            "steps": 0.0,
            "agree": float("nan"),
            "within_2m": float("nan"),
            "median_off_m": float("nan"),
            "action_mse": float("nan"),
        }
    return {
        "steps": float(len(o)),
        "agree": float(np.mean(o < 0.1)),
        "within_2m": float(np.mean(o < 2.0)),
        "median_off_m": float(np.median(o)),
        "action_mse": float(np.mean(err)),
    }
