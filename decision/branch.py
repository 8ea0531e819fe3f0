"""A learned branch test: is the unknown behind a candidate a side branch to finish now?

**Why** (``docs/decision-history.md``, sessions 24-25). The rule ``boundary-gain`` loses most of
its path length to *returns*: it passes a room whose door it has seen, follows a larger
view, and comes back for the room at the end. The privileged rule ``branch``
(:func:`maslam.decision.candidates.branch_choice`) knows the true world's unexplored
space: a candidate whose unexplored region is a separate component (a room behind a
seen door), of at least ``min_area_m2`` and not the largest one, goes first when it is
within ``radius_m`` of path. That is 6-9 % shorter than the rule. This module learns the
same test from the map alone.

**Input** of one candidate (:func:`map_crops`): a square crop of the occupancy grid
centred on the candidate's boundary point, ``CROP_SIDE_M`` (9.6 m) wide, sampled every
0.1 m and pooled 2 x 2 into ``(3, 48, 48)`` float32 channels *unknown*, *occupied*,
*free* (each the share of the four samples; off the grid counts as unknown), plus two
scalars: the path cost to the candidate over ``radius_m`` and its visible unknown area
over 50 m^2. Resolution-independent (nearest cell per sample), world-axis aligned.

**Network** (:class:`BranchNet`): three strided convolutions (16, 32, 32 channels), the
mean and the max of the last feature map, the two scalars, a 32-unit hidden layer and one
logit. About 17k parameters; on one core a forward pass over 10 candidates takes about
0.6 ms and cutting their crops about 7 ms.

**Labels** come from the privileged test on fast-mode episodes driven by the rule on
generated offices (:func:`collect_branch_data`), and the net is fitted by
:func:`train_branch_model` (binary cross-entropy, Adam, random 90-degree rotations and
flips). :class:`BranchModel` bundles the net with what it was trained for (radius,
minimum area, threshold) in one ``.pt`` file; :func:`load_branch_model` checks it.

**Use**: :meth:`BranchModel.marked` marks the candidates within ``radius_m`` whose
probability exceeds ``threshold``; :func:`maslam.decision.candidates.marked_choice` then
takes the first marked candidate in the rule's ranking, else the rule's choice. The
explorers ``boundary-gain`` and ``ma-slam`` and the env's ``branch-model`` demonstrator
take it through ``decision.branch_model``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn

from maslam.decision.candidates import Candidates, true_branches
from maslam.decision.errors import DecisionError
from maslam.slam.grid import OccupancyGrid

log = logging.getLogger(__name__)

CROP_CELLS = 48
"""Pooled crop side (cells of ``CROP_CELL_M``)."""
CROP_CELL_M = 0.2
"""Pooled crop cell (m); each is the mean of 2 x 2 samples 0.1 m apart."""
CROP_SIDE_M = CROP_CELLS * CROP_CELL_M
"""Crop side (m): 9.6 m, centred on the candidate's boundary point."""
VIEW_SCALE_M2 = 50.0
"""The visible-unknown scalar is ``view_m2 / VIEW_SCALE_M2``."""
FORMAT = "maslam-branch-1"
"""The ``format`` field of a branch model file."""


def map_crops(
    grid: OccupancyGrid, points: NDArray[np.float64], cell_m: float = CROP_CELL_M
) -> NDArray[np.float32]:
    """``(K, 3, 48, 48)`` float32 crops of ``grid`` centred on world ``points`` ``(K, 2)``
    (m): channels unknown / occupied / free, each the share of 2 x 2 samples
    ``cell_m / 2`` apart in a pooled cell of ``cell_m`` (default ``CROP_CELL_M``: 9.6 m
    wide); samples off the grid count as unknown. Row ``r`` runs along +y, column ``c``
    along +x (the grid's axes)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    k = len(pts)
    out = np.zeros((k, 3, CROP_CELLS, CROP_CELLS), dtype=np.float32)
    if k == 0:
        return out
    n = 2 * CROP_CELLS
    step = cell_m / 2.0
    # sample offsets (m) of the prototype: cells -48..47 at 0.1 m around the centre cell
    off = (np.arange(n) - CROP_CELLS) * step
    # snap each centre to its cell's centre, so that at 0.1 m the samples are the cells
    centre = grid.cell_to_world(grid.world_to_cell(pts))
    xs = centre[:, 0, None, None] + off[None, None, :]
    ys = centre[:, 1, None, None] + off[None, :, None]
    xy = np.stack(np.broadcast_arrays(xs, ys), axis=-1).reshape(-1, 2)
    ij = grid.world_to_cell(xy)
    inside = grid.in_bounds(ij)
    i = np.clip(ij[:, 0], 0, grid.width - 1)
    j = np.clip(ij[:, 1], 0, grid.height - 1)
    # one lookup, then the grid's own three states (OccupancyGrid's masks, per sample)
    v = grid.data[j, i]
    unknown = ~inside | (v < 0)
    occupied = inside & (v >= grid.occupied_threshold)
    free = inside & (v >= 0) & (v < grid.free_threshold)
    for c, m in enumerate((unknown, occupied, free)):
        s = m.reshape(k, CROP_CELLS, 2, CROP_CELLS, 2).astype(np.float32)
        out[:, c] = s.mean(axis=(2, 4))
    return out


def scalars(path_m: NDArray, view_m2: NDArray, radius_m: float) -> NDArray[np.float32]:
    """``(N, 2)`` float32, the net's second input: path cost (m) over ``radius_m`` and
    visible unknown (m^2) over ``VIEW_SCALE_M2``."""
    return np.stack([path_m / radius_m, view_m2 / VIEW_SCALE_M2], axis=1).astype(np.float32)


def candidate_scalars(cands: Candidates, idx: NDArray[np.int64], radius_m: float) -> NDArray:
    """:func:`scalars` of the candidates ``idx``."""
    return scalars(cands.path_m[idx], cands.view_m2[idx], radius_m)


class BranchNet(nn.Module):
    """Crop ``(B, 3, 48, 48)`` and scalars ``(B, 2)`` -> one logit per candidate ``(B,)``."""

    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Sequential(
            nn.Conv2d(3, 16, 5, 2, 2),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, 2, 1),
            nn.ReLU(),
            nn.Conv2d(32, 32, 3, 2, 1),
            nn.ReLU(),
        )
        self.head = nn.Sequential(nn.Linear(64 + 2, 32), nn.ReLU(), nn.Linear(32, 1))

    def forward(self, crops: torch.Tensor, scalars: torch.Tensor) -> torch.Tensor:
        h = self.conv(crops)
        h = torch.cat([h.mean((2, 3)), h.amax((2, 3)), scalars], dim=1)
        return self.head(h).squeeze(1)


class BranchModel:
    """A trained :class:`BranchNet` and what it was trained for.

    ``radius_m``: path cost (m) within which candidates are tested; ``min_area_m2``: the
    smallest branch of its labels; ``threshold``: the probability above which a
    candidate is marked. ``meta``: provenance (command, seed, label counts, accuracy).
    """

    def __init__(
        self,
        net: BranchNet,
        *,
        radius_m: float,
        min_area_m2: float,
        threshold: float = 0.5,
        meta: dict[str, Any] | None = None,
    ) -> None:
        if not radius_m > 0:
            raise DecisionError(f"branch model radius_m must be > 0 m, got {radius_m}")
        if not 0.0 < threshold < 1.0:
            raise DecisionError(f"branch threshold must be in (0, 1), got {threshold}")
        self.net = net.eval()
        self.radius_m = float(radius_m)
        self.min_area_m2 = float(min_area_m2)
        self.threshold = float(threshold)
        self.meta = dict(meta or {})
        self.path: Path | None = None

    def probabilities(self, grid: OccupancyGrid, cands: Candidates) -> NDArray[np.float64]:
        """``(K,)``: the predicted probability that each candidate leads into a side branch
        (NaN for candidates beyond ``radius_m`` of path, which are not tested)."""
        p = np.full(len(cands), np.nan)
        idx = np.flatnonzero(np.asarray(cands.path_m) <= self.radius_m)
        if len(idx) == 0:
            return p
        x = torch.from_numpy(map_crops(grid, cands.points[idx]))
        a = torch.from_numpy(candidate_scalars(cands, idx, self.radius_m))
        with torch.no_grad():
            p[idx] = torch.sigmoid(self.net(x, a)).double().numpy()
        return p

    def marked(self, grid: OccupancyGrid, cands: Candidates) -> NDArray[np.bool_]:
        """``(K,)`` bool: candidates within ``radius_m`` predicted to be a side branch."""
        p = self.probabilities(grid, cands)
        return np.nan_to_num(p, nan=0.0) > self.threshold

    def save(self, path: str | Path) -> Path:
        """Write the model (state dict and fields) to ``path`` (``.pt``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(
            {
                "format": FORMAT,
                "crop": [3, CROP_CELLS, CROP_CELLS],
                "crop_cell_m": CROP_CELL_M,
                "radius_m": self.radius_m,
                "min_area_m2": self.min_area_m2,
                "threshold": self.threshold,
                "meta": self.meta,
                "state_dict": self.net.state_dict(),
            },
            path,
        )
        return path


def load_branch_model(path: str | Path, threshold: float | None = None) -> BranchModel:
    """Read a model :meth:`BranchModel.save` wrote; ``threshold`` overrides its own.
    Raises :class:`DecisionError` naming the file when it is missing, unreadable, not a
    branch model, or for another crop shape."""
    p = Path(path)
    if not p.is_file():
        raise DecisionError(f"branch model {p} does not exist")
    try:
        blob = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises many types for a foreign file
        raise DecisionError(f"branch model {p} could not be read: {e}") from e
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise DecisionError(f"branch model {p} is not a {FORMAT} file")
    want = [3, CROP_CELLS, CROP_CELLS]
    if list(blob.get("crop", [])) != want or float(blob.get("crop_cell_m", 0)) != CROP_CELL_M:
        raise DecisionError(
            f"branch model {p} was trained on crops {blob.get('crop')} at "
            f"{blob.get('crop_cell_m')} m; expected {want} at {CROP_CELL_M} m"
        )
    net = BranchNet()
    try:
        net.load_state_dict(blob["state_dict"])
    except (KeyError, RuntimeError) as e:
        raise DecisionError(f"branch model {p} does not fit BranchNet: {e}") from e
    model = BranchModel(
        net,
        radius_m=float(blob["radius_m"]),
        min_area_m2=float(blob["min_area_m2"]),
        threshold=float(blob["threshold"] if threshold is None else threshold),
        meta=blob.get("meta") or {},
    )
    model.path = p
    return model


def collect_branch_data(
    env: Any,
    *,
    episodes: int,
    first_seed: int,
    radius_m: float,
    min_area_m2: float,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, NDArray]:
    """Labelled candidates from ``episodes`` episodes of ``env`` (an
    :class:`maslam.decision.env.ExploreEnv`, reset with seeds ``first_seed + e``),
    driven by its demonstrator (the rule: ``demonstrator: boundary-gain``) until the
    episode ends. At every decision each candidate within ``radius_m`` of path gives one
    sample: its crop (uint8, quarters: 0..4), its path cost (m) and view (m^2), and the
    privileged label of :func:`maslam.decision.candidates.true_branches`.

    Returns ``crops`` ``(N, 3, 48, 48)`` uint8, ``path_m`` / ``view_m2`` ``(N,)``
    float32, ``labels`` ``(N,)`` uint8 and ``episode`` ``(N,)`` int32."""
    crops: list[NDArray] = []
    path: list[NDArray] = []
    view: list[NDArray] = []
    labels: list[NDArray] = []
    ep: list[NDArray] = []
    for e in range(episodes):
        env.reset(seed=first_seed + e)
        while True:
            cands = env.candidates()
            near = np.flatnonzero(cands.path_m <= radius_m) if len(cands) else []
            if len(near):
                lab = true_branches(
                    cands, env.unexplored_mask(), env.world.grid, min_area_m2=min_area_m2
                )
                crops.append(np.round(map_crops(env.grid, cands.points[near]) * 4).astype(np.uint8))
                path.append(cands.path_m[near].astype(np.float32))
                view.append(cands.view_m2[near].astype(np.float32))
                labels.append(lab[near].astype(np.uint8))
                ep.append(np.full(len(near), e, dtype=np.int32))
            point = env.demonstrated_point()
            if point is None:
                break
            _, _, terminated, truncated, _ = env.step(env.action_for(point))
            if terminated or truncated:
                break
        if progress is not None:
            progress(e + 1, episodes)
    if not labels:
        raise DecisionError("collect_branch_data: no candidate within the radius in any episode")
    return {
        "crops": np.concatenate(crops),
        "path_m": np.concatenate(path),
        "view_m2": np.concatenate(view),
        "labels": np.concatenate(labels),
        "episode": np.concatenate(ep),
    }


def train_branch_model(
    data: dict[str, NDArray],
    *,
    radius_m: float,
    min_area_m2: float,
    epochs: int = 40,
    seed: int = 0,
    held_out: float = 0.1,
    batch_size: int = 128,
    learning_rate: float = 1e-3,
    threshold: float = 0.5,
    progress: Callable[[int, dict[str, float]], None] | None = None,
) -> tuple[BranchModel, dict[str, float]]:
    """Fit a :class:`BranchNet` on ``data`` (:func:`collect_branch_data`'s arrays).

    The last ``held_out`` share of the episodes is held out for the metrics (accuracy,
    and the accuracy of always answering "no", precision and recall at ``threshold``);
    ``held_out=0`` trains on everything and reports training metrics. Seeded. Returns the
    model and the final epoch's metrics."""
    if epochs < 1:
        raise DecisionError(f"epochs must be >= 1, got {epochs}")
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    ep = data["episode"]
    cut = np.quantile(ep, 1.0 - held_out) if held_out > 0 else np.inf
    tr = ep < cut if held_out > 0 else np.ones(len(ep), dtype=bool)
    va = ~tr if held_out > 0 and (~tr).any() else tr

    def tensors(m: NDArray[np.bool_]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = torch.from_numpy(data["crops"][m])  # uint8 quarters, scaled per batch
        a = scalars(data["path_m"][m], data["view_m2"][m], radius_m)
        return x, torch.from_numpy(a), torch.from_numpy(data["labels"][m])

    xt, at, yt = tensors(tr)
    xv, av, yv = tensors(va)
    net = BranchNet()
    opt = torch.optim.Adam(net.parameters(), lr=learning_rate)
    metrics: dict[str, float] = {}
    t0 = time.perf_counter()
    for epoch in range(epochs):
        net.train()
        perm = torch.randperm(len(yt), generator=gen)
        loss_sum, n_sum = 0.0, 0
        for s in range(0, len(perm), batch_size):
            b = perm[s : s + batch_size]
            x = xt[b].float() / 4.0
            k = int(torch.randint(4, (1,), generator=gen))
            x = torch.rot90(x, k, (2, 3))
            if float(torch.rand(1, generator=gen)) < 0.5:
                x = torch.flip(x, (3,))
            loss = nn.functional.binary_cross_entropy_with_logits(net(x, at[b]), yt[b].float())
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += loss.item() * len(b)
            n_sum += len(b)
        net.eval()
        with torch.no_grad():
            p = torch.cat(
                [
                    torch.sigmoid(net(xv[s : s + 1024].float() / 4.0, av[s : s + 1024]))
                    for s in range(0, len(yv), 1024)
                ]
            )
        pos, lab = p > threshold, yv > 0
        tp = float((pos & lab).sum())
        metrics = {
            "epoch": epoch + 1,
            "train_loss": loss_sum / max(1, n_sum),
            "accuracy": float((pos == lab).float().mean()),
            "accuracy_always_no": float(1.0 - lab.float().mean()),
            "precision": tp / max(1.0, float(pos.sum())),
            "recall": tp / max(1.0, float(lab.sum())),
            "samples_train": len(yt),
            "samples_eval": len(yv),
            "wall_s": time.perf_counter() - t0,
        }
        log.info("branch model epoch %d: %s", epoch + 1, metrics)
        if progress is not None:
            progress(epoch + 1, metrics)
    model = BranchModel(
        net, radius_m=radius_m, min_area_m2=min_area_m2, threshold=threshold, meta=dict(metrics)
    )
    return model, metrics
