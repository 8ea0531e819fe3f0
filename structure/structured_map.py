"""The structured map M' = cat{M_d, M_v, M_p} and the boundary list L (paper III-C).

>>> sm = StructuredMap.from_grid(grid, pose)           # doctest: +SKIP
>>> sm.tensor.shape, sm.boundary_points.shape          # (3, 32, 64), (K, 2)
>>> goal = sm.frame.obs_to_world(action)               # action in [-1, 1]^2 -> world xy

Cost: a constant number of vectorised passes over the grid (one uint8 code image and two
reshape-sums), then work proportional to the number of boundary ROIs.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from maslam.slam.grid import OccupancyGrid
from maslam.structure.boundary import BoundarySets, process_boundary_points
from maslam.structure.config import StructureParams
from maslam.structure.errors import StructureError
from maslam.structure.frame import ObservationFrame, make_frame, pool
from maslam.structure.partition import (
    RoiLattice,
    boundary_mask,
    chebyshev_mask,
    classify,
    make_lattice,
    roi_counts,
)
from maslam.structure.state import StructureState

log = logging.getLogger(__name__)


def _check_pose(pose: ArrayLike) -> NDArray[np.float64]:
    try:
        p = np.asarray(pose, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as e:
        raise StructureError(f"pose must be numbers [x, y, yaw], got {pose!r}") from e
    if p.shape != (3,):
        raise StructureError(f"pose must be [x, y, yaw] (3,), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise StructureError(f"pose must be finite, got {p.tolist()}")
    return p


@dataclass(frozen=True, eq=False)
class StructuredMap:
    """One decision's view of the map.

    ``tensor``: float32 ``(3, F, G)`` = M_d (-1/0/1), M_v (0/1), M_p (0/1) in the
    observation frame. ``roi_md`` int8, ``roi_mv`` / ``roi_mp`` / ``roi_boundary`` bool:
    ROI-resolution maps ``[row, col]``. ``counts``: int32 ``(3, rows, cols)`` =
    C_o, C_f, C_u. ``robot_roi``: ``(p, q)`` ROI of the robot. ``boundary``: the sets L',
    L_b, L_c, L (world metres).
    """

    tensor: NDArray[np.float32]
    roi_md: NDArray[np.int8]
    roi_mv: NDArray[np.bool_]
    roi_mp: NDArray[np.bool_]
    roi_boundary: NDArray[np.bool_]
    counts: NDArray[np.int32]
    lattice: RoiLattice
    frame: ObservationFrame
    boundary: BoundarySets
    pose: NDArray[np.float64]
    robot_roi: tuple[int, int]

    # ---------------------------------------------------------------- the sets
    @property
    def boundary_points(self) -> NDArray[np.float64]:
        """L: representative feasible boundary points ``(K, 2)``, world metres."""
        return self.boundary.points

    @property
    def candidates(self) -> NDArray[np.float64]:
        """L': every boundary ROI as a world point."""
        return self.boundary.candidates

    @property
    def feasible(self) -> NDArray[np.float64]:
        """L_b: screened and not excluded."""
        return self.boundary.feasible

    @property
    def centroids(self) -> NDArray[np.float64]:
        """L_c: MeanShift centroids."""
        return self.boundary.centroids

    @property
    def md(self) -> NDArray[np.float32]:
        return self.tensor[0]

    @property
    def mv(self) -> NDArray[np.float32]:
        return self.tensor[1]

    @property
    def mp(self) -> NDArray[np.float32]:
        return self.tensor[2]

    # ---------------------------------------------------------------- builder
    @classmethod
    def from_grid(
        cls,
        grid: OccupancyGrid,
        pose: ArrayLike,
        params: StructureParams | None = None,
        state: StructureState | None = None,
        *,
        window: tuple[float, float, float, float] | None = None,
        centre_scale: int | None = None,
    ) -> StructuredMap:
        """Build M' and L from a SLAM grid and the robot pose ``[x, y, yaw]`` (m, rad, world).

        ``state`` (optional) accumulates M_v over the run and holds Q; without it M_v is
        this grid's observed ROIs and Q is empty. ``window`` (or ``state.window``) fixes
        the observation's world box; ``centre_scale`` (instead) centres it on the robot at
        that many ROIs per observation cell, the same every decision (a robot-centred
        observation: the robot always sits at its middle cell). Raises
        :class:`StructureError` for a NaN/ill-shaped pose, a pose outside the grid, or a
        grid resolution other than ``params.resolution_m``.
        """
        p = params if params is not None else (state.params if state else StructureParams())
        if not isinstance(grid, OccupancyGrid):
            raise StructureError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        pose_arr = _check_pose(pose)
        if p.resolution_m is not None and not math.isclose(
            grid.resolution, p.resolution_m, rel_tol=1e-6
        ):
            raise StructureError(
                f"grid resolution {grid.resolution} m differs from structure.resolution_m "
                f"{p.resolution_m} m (set resolution_m to the grid's, or null)"
            )
        cell = grid.world_to_cell(pose_arr[:2])
        if not bool(grid.in_bounds(cell)[0]):
            x0, y0 = grid.cell_to_world([[0, 0]])[0] - grid.resolution / 2
            raise StructureError(
                f"pose ({pose_arr[0]:.3f}, {pose_arr[1]:.3f}) m lies outside the grid "
                f"({grid.width}x{grid.height} cells from ({x0:.3f}, {y0:.3f}) m)"
            )
        n = p.roi_size
        offset = state.lattice_offset(grid.origin, grid.resolution, n) if state else (0, 0)
        lattice = make_lattice(grid, n, offset)
        c_o, c_f, c_u = roi_counts(grid, lattice)
        md = classify(c_o, c_f, c_u, n, p.alpha, p.beta)
        bmask = boundary_mask(c_o, c_f, c_u)
        seen = md != -1
        mv = state.accumulate(lattice.index0, seen) if state else seen
        pi, pj = lattice.pad_lo
        robot_roi = (int((cell[0, 0] + pi) // n), int((cell[0, 1] + pj) // n))
        mp = chebyshev_mask(lattice.shape, robot_roi, p.pose_radius)

        qs, ps = np.nonzero(bmask)
        cand = lattice.roi_to_world(np.column_stack([ps, qs]), p.boundary_anchor)
        sets = process_boundary_points(cand, p, state)

        if centre_scale is None:
            win = window if window is not None else (state.window if state else None)
            frame = make_frame(lattice, p.map_rows, p.map_cols, win)
        else:  # make_frame refuses an explicit window with it
            frame = make_frame(
                lattice,
                p.map_rows,
                p.map_cols,
                window,
                centre=pose_arr[:2],
                centre_scale=centre_scale,
            )
        tensor = np.empty((3, p.map_rows, p.map_cols), dtype=np.float32)
        tensor[0] = pool(md, frame, -1)
        tensor[1] = pool(mv.view(np.uint8), frame, 0)
        g_r, f_r = frame.world_to_cell(pose_arr[:2])
        tensor[2] = chebyshev_mask((p.map_rows, p.map_cols), (int(g_r), int(f_r)), p.pose_radius)
        log.debug(
            "structured map: %dx%d ROIs, %d boundary ROIs, |L_b|=%d, |L|=%d, scale %d",
            lattice.shape[0],
            lattice.shape[1],
            len(cand),
            len(sets.feasible),
            len(sets.points),
            frame.scale,
        )
        return cls(
            tensor=tensor,
            roi_md=md,
            roi_mv=mv,
            roi_mp=mp,
            roi_boundary=bmask,
            counts=np.stack([c_o, c_f, c_u]),
            lattice=lattice,
            frame=frame,
            boundary=sets,
            pose=pose_arr,
            robot_roi=robot_roi,
        )
