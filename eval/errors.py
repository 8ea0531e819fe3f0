from maslam.slam.errors import MaslamError


class EvalError(MaslamError):
    """Raised by metrics, benchmarks and the run-directory helpers."""
