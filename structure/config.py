"""Parameters of the structured map (paper, section III-C and its table).

The first nine fields are the paper's table (plus the Q match radius); the rest fix
implementation choices the paper leaves open. Every field can be overridden by the
``structure:`` section of the YAML config or by ``MASLAM__STRUCTURE__<FIELD>``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from maslam.slam.config import StrictModel


class StructureConfig(StrictModel):
    roi_size: int = Field(4, ge=1, description="n: ROI edge in grid cells")
    alpha: float = Field(0.18, ge=0, le=1, description="occupied-ROI threshold, fraction of n^2")
    beta: float = Field(1.0, ge=0, description="free-to-unknown ratio for a free ROI")
    pose_radius: int = Field(
        3,
        ge=0,
        description="lambda: Chebyshev radius of M_p (ROI cells in roi_mp, observation cells "
        "in the tensor channel)",
    )
    map_rows: int = Field(32, ge=1, description="F: observation rows")
    map_cols: int = Field(64, ge=1, description="G: observation columns")
    feasibility_radius_m: float = Field(1.0, gt=0, description="R: screening radius (m)")
    min_neighbours: int = Field(
        3, ge=1, description="k: minimum boundary points within R, the point itself included"
    )
    exclusion_radius_m: float = Field(0.5, gt=0, description="match radius of the set Q (m)")
    # ---- implementation choices (not in the paper's table)
    resolution_m: float | None = Field(
        0.1,
        gt=0,
        description="r: expected grid resolution (m); a grid at another resolution is an "
        "error; null accepts any resolution",
    )
    boundary_anchor: Literal["centre", "corner"] = Field(
        "centre",
        description="boundary ROI to world point: ROI centre (default) or the paper's corner "
        "formula x = x_origin + n i r",
    )
    frontier_connectivity: Literal[4, 8] = Field(
        8,
        description="direct baseline: a free cell is a frontier cell if one of its 4 or 8 "
        "neighbours is unknown",
    )
    direct_min_unknown_m2: float = Field(
        0.25,
        ge=0,
        description="direct extraction: unknown cells in enclosed pockets smaller than "
        "this (m^2; the unseen inside of a wall or of furniture) make no frontier cells, as "
        "for the frontier explorer's min_unknown_m2; 0 counts every unknown neighbour "
        "(before session 55: the ma-slam explorer's fallback then never ran empty)",
    )
    bandwidth_quantile: float = Field(
        0.1,
        gt=0,
        le=1,
        description="MeanShift bandwidth estimate: neighbour quantile (0.1, finer than "
        "scikit-learn's 0.3: the explorers on L were tuned and the policy trained with it)",
    )
    bandwidth_samples: int | None = Field(
        500,
        ge=1,
        description="MeanShift bandwidth estimate: random subsample size (O(n^2) otherwise); "
        "null uses every point",
    )
    bandwidth_seed: int = Field(0, description="seed of that subsample (sklearn's default 0)")
    min_bandwidth_m: float = Field(
        1.0,
        gt=0,
        description="floor of the estimated bandwidth (m); guards the 0 estimate of tiny sets",
    )
    bin_seeding: bool = Field(True, description="MeanShift seeds on a bandwidth-sized grid")
    meanshift_max_iter: int = Field(300, ge=1, description="MeanShift iterations per seed")
    meanshift_backend: Literal["numpy", "sklearn"] = Field(
        "numpy",
        description="numpy: vectorised re-implementation of sklearn's flat-kernel MeanShift "
        "(same result, all seeds at once); sklearn: sklearn.cluster.MeanShift itself",
    )


#: The parameter object the library functions take (the config model itself).
StructureParams = StructureConfig
