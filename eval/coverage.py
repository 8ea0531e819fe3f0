"""Exploration metrics as the paper defines them.

Coverage is the fraction of the world's *explorable area* (free cells reachable from
the start for the robot's footprint, from the ground truth) that the SLAM map marks
as known. The SLAM map lives in the SLAM frame (the frame of the first pose); the
ground truth in the world frame; ``map_to_world`` is the pose of the SLAM frame in the
world (the start pose when SLAM starts at the origin), used only for scoring.

:func:`aligned_coverage` scores a map in a second frame: the one in which the SLAM
trajectory best fits the ground truth (the ATE's alignment). A map that is right in shape
but turned as a whole about the start (a heading error no scan could have corrected,
e.g. a first turn where no wall is in range) loses coverage in the start frame and not in
that one, so the two together tell such a run from one that left the world unseen.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from maslam.eval.errors import EvalError
from maslam.eval.trajectory_metrics import align_se2, match_times
from maslam.slam import pose2
from maslam.slam.grid import OccupancyGrid


class CoverageScorer:
    """Scores a SLAM grid against the ground-truth explorable cells, vectorised.

    ``truth`` is the ground-truth grid and ``explorable_mask`` its explorable cells.
    """

    def __init__(
        self,
        truth: OccupancyGrid,
        explorable_mask: NDArray[np.bool_],
        map_to_world: NDArray[np.float64],
    ) -> None:
        if explorable_mask.shape != truth.data.shape:
            raise EvalError("explorable mask and ground-truth grid differ in shape")
        jj, ii = np.nonzero(explorable_mask)
        if len(ii) == 0:
            raise EvalError("the world has no explorable cells")
        world_xy = truth.cell_to_world(np.column_stack([ii, jj]))
        # Cell centres of the explorable area expressed in the SLAM frame, computed once.
        self._xy_slam = pose2.transform_points(pose2.inverse(map_to_world), world_xy)
        self.n_cells = len(ii)
        self.area_m2 = self.n_cells * truth.cell_area_m2
        self._lookup_key: tuple | None = None
        self._lookup: tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.bool_]] | None = None

    def _cells(self, g: OccupancyGrid):
        """Grid rows and columns of the explorable cells inside the grid, and which
        explorable cells those are (a mask), cached for as long as the SLAM grid keeps
        its geometry (it grows rarely)."""
        key = (g.resolution, g.data.shape, tuple(np.asarray(g.origin, dtype=float).tolist()))
        if key != self._lookup_key:
            ij = g.world_to_cell(self._xy_slam)
            inside = g.in_bounds(ij)
            self._lookup = (ij[inside, 1], ij[inside, 0], inside)
            self._lookup_key = key
        return self._lookup

    def known_mask(self, slam_grid: OccupancyGrid) -> NDArray[np.bool_]:
        """Per explorable cell (in row-major order of the truth's grid, the order of
        :func:`maslam.decision.oracle.explorable_cells`): known on ``slam_grid``."""
        rows, cols, inside = self._cells(slam_grid)
        out = np.zeros(self.n_cells, dtype=bool)
        out[inside] = slam_grid.data[rows, cols] >= 0
        return out

    def coverage(self, slam_grid: OccupancyGrid) -> float:
        """Fraction in [0, 1] of explorable cells that ``slam_grid`` marks as known."""
        rows, cols, _ = self._cells(slam_grid)
        return float(np.count_nonzero(slam_grid.data[rows, cols] >= 0)) / self.n_cells


def aligned_coverage(
    truth: OccupancyGrid,
    explorable_mask: NDArray[np.bool_],
    slam_grid: OccupancyGrid,
    est_times_ns: NDArray[np.int64],
    est_world: NDArray[np.float64],
    ref_times_ns: NDArray[np.int64],
    ref_poses: NDArray[np.float64],
    map_to_world: NDArray[np.float64],
    *,
    tol_ns: int = 1_000_000,
) -> tuple[float, NDArray[np.float64]]:
    """Coverage of ``slam_grid`` (SLAM frame) scored where its trajectory fits best.

    ``est_world`` (N, 3) is the SLAM trajectory put in the world through
    ``map_to_world`` (the start frame coverage is normally scored in), ``ref_poses`` the
    ground truth (world frame); times are integer nanoseconds, matched within
    ``tol_ns``. The SE(2) least-squares fit of the estimate's positions onto the truth's
    (:func:`maslam.eval.trajectory_metrics.align_se2`, as the ATE aligns) moves the SLAM
    frame to ``align o map_to_world``, and the map is scored there. Returns the coverage
    in [0, 1] and ``align`` ``[x, y, yaw]`` (m, rad): how far the fit moved the map."""
    order = np.argsort(ref_times_ns, kind="stable")
    rt = np.asarray(ref_times_ns, dtype=np.int64)[order]
    rp = np.asarray(ref_poses, dtype=np.float64).reshape(-1, 3)[order]
    idx = match_times(np.asarray(est_times_ns, dtype=np.int64), rt, tol_ns)
    ok = idx >= 0
    if ok.sum() < 2:
        raise EvalError(f"only {int(ok.sum())} estimated poses match a ground-truth time")
    e = np.asarray(est_world, dtype=np.float64).reshape(-1, 3)[ok]
    align = align_se2(e[:, :2], rp[idx[ok], :2])
    frame = pose2.compose(align, np.asarray(map_to_world, dtype=np.float64))
    return CoverageScorer(truth, explorable_mask, frame).coverage(slam_grid), align


@dataclass
class CoverageLog:
    """Coverage sampled over robot time (s) and path length (m), in increasing time."""

    times_s: list[float] = field(default_factory=list)
    lengths_m: list[float] = field(default_factory=list)
    coverage: list[float] = field(default_factory=list)

    def add(self, t_s: float, length_m: float, cov: float) -> None:
        if self.times_s and t_s < self.times_s[-1]:
            raise EvalError("coverage samples must come in increasing time")
        self.times_s.append(float(t_s))
        self.lengths_m.append(float(length_m))
        self.coverage.append(float(cov))

    def first_reaching(self, fraction: float) -> tuple[float | None, float | None]:
        """(time, length) of the first sample with coverage >= fraction, or (None, None)."""
        c = np.asarray(self.coverage)
        hit = np.nonzero(c >= fraction)[0]
        if len(hit) == 0:
            return None, None
        k = int(hit[0])
        return self.times_s[k], self.lengths_m[k]

    def as_arrays(self) -> dict[str, NDArray[np.float64]]:
        return {
            "time_s": np.asarray(self.times_s),
            "length_m": np.asarray(self.lengths_m),
            "coverage": np.asarray(self.coverage),
        }
