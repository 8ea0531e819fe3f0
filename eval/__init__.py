"""maslam.eval: metrics, benchmarks, plots, the root config and the ``maslam`` command line."""

from maslam.eval.errors import EvalError

__all__ = ["EvalError"]
