"""maslam.structure: the paper's structured map (M_d, M_v, M_p) and boundary points.

Numpy in, numpy out; never imports torch, gtsam, pybullet or ompl.

* :class:`StructuredMap` ``.from_grid(grid, pose, params, state)`` -> the ``(3, F, G)``
  tensor, the boundary list ``L`` and the ROI maps, with the observation ``frame``;
* :class:`StructureState`: M_v accumulated over a run and the exclusion set Q;
* :func:`frontier_points` / :func:`direct_boundary_points`: the direct-extraction
  baseline (full-resolution frontier cells, same screening and MeanShift);
  :func:`direct_boundary_cells` its screened cells without the MeanShift.
"""

from maslam.structure.boundary import (
    BoundarySets,
    direct_boundary_cells,
    direct_boundary_points,
    direct_boundary_sets,
    frontier_mask,
    frontier_points,
    process_boundary_points,
    screened_points,
)
from maslam.structure.config import StructureConfig, StructureParams
from maslam.structure.errors import StructureError
from maslam.structure.frame import ObservationFrame
from maslam.structure.partition import RoiLattice
from maslam.structure.state import ExclusionSet, StructureState
from maslam.structure.structured_map import StructuredMap

__all__ = [
    "BoundarySets",
    "ExclusionSet",
    "ObservationFrame",
    "RoiLattice",
    "StructureConfig",
    "StructureError",
    "StructureParams",
    "StructureState",
    "StructuredMap",
    "direct_boundary_cells",
    "direct_boundary_points",
    "direct_boundary_sets",
    "frontier_mask",
    "frontier_points",
    "process_boundary_points",
    "screened_points",
]
