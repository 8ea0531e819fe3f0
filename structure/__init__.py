"""maslam.structure: the paper's structured map (M_d, M_v, M_p) and boundary points.

Numpy in, numpy out; never imports torch, gtsam, pybullet or ompl.
"""

from maslam.structure.errors import StructureError

__all__ = ["StructureError"]
