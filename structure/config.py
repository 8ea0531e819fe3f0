"""Parameters of the structured map (paper, section III-C and its table)."""

from __future__ import annotations

from pydantic import Field

from maslam.slam.config import StrictModel


class StructureConfig(StrictModel):
    roi_size: int = Field(4, ge=1, description="n: ROI edge in grid cells")
    alpha: float = Field(0.18, ge=0, le=1, description="occupied-ROI threshold, fraction of n^2")
    beta: float = Field(1.0, ge=0, description="free-to-unknown ratio for a free ROI")
    pose_radius: int = Field(3, ge=0, description="lambda: Chebyshev radius of M_p (ROI cells)")
    map_rows: int = Field(32, ge=1, description="F: observation rows")
    map_cols: int = Field(64, ge=1, description="G: observation columns")
    feasibility_radius_m: float = Field(1.0, gt=0, description="R: screening radius (m)")
    min_neighbours: int = Field(3, ge=1, description="k: minimum neighbours within R")
    exclusion_radius_m: float = Field(0.5, gt=0, description="match radius of the set Q (m)")
