"""Pose-graph back-end: the one module that imports GTSAM.

:class:`PoseGraph` holds ``Pose2`` variables keyed by integers and
``PriorFactorPose2`` / ``BetweenFactorPose2`` factors, optimised incrementally with
iSAM2. New factors and values are buffered and handed to iSAM2 in one ``update`` and
then cleared; loop-closure factors can carry a robust kernel (Cauchy or Huber).
Everything in and out is numpy: poses ``[x, y, yaw]`` (m, rad), information and
covariance matrices 3x3 in the ``[x, y, yaw]`` body-frame tangent (GTSAM's order).
"""

from __future__ import annotations

import logging
from pathlib import Path

import gtsam
import numpy as np
from numpy.typing import NDArray

from maslam.slam.errors import SlamError

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


def _p2(p: FloatArray) -> gtsam.Pose2:
    return gtsam.Pose2(float(p[0]), float(p[1]), float(p[2]))


def _arr(p: gtsam.Pose2) -> FloatArray:
    return np.array([p.x(), p.y(), p.theta()])


def _gaussian(information: FloatArray) -> gtsam.noiseModel.Base:
    info = 0.5 * (np.asarray(information, dtype=np.float64) + np.asarray(information).T)
    return gtsam.noiseModel.Gaussian.Information(info)


def _robust(kind: str, base: gtsam.noiseModel.Base, k: float) -> gtsam.noiseModel.Base:
    kind = kind.lower()
    if kind == "cauchy":
        est = gtsam.noiseModel.mEstimator.Cauchy.Create(k)
    elif kind == "huber":
        est = gtsam.noiseModel.mEstimator.Huber.Create(k)
    elif kind in ("none", ""):
        return base
    else:
        raise SlamError(f"unknown robust kernel {kind!r} (use cauchy, huber or none)")
    return gtsam.noiseModel.Robust.Create(est, base)


class PoseGraph:
    """An incremental SE(2) pose graph (iSAM2).

    ``add_pose(key, initial)``, ``add_prior``, ``add_between(..., robust=...)`` fill the
    buffers; ``optimize()`` pushes them into iSAM2 and clears them; ``estimates()``
    returns every pose as ``(N, 3)`` in key order; ``marginal_covariance(key)``.
    Estimates are kept as one numpy array (keys 0, 1, 2, ... need no reordering).
    ``full_every > 1`` reads back only the newest ``tail_keys`` estimates after an
    update that just extends the chain (every estimate every ``full_every`` updates
    and after any loop closure or prior); the default 1 reads all of them every time.
    With ``lazy_loops`` a loop closure does not force that full read either: the older
    estimates are then *stale* (``stale``) until the next full read, which
    ``estimates()`` does on demand (``estimates(stale_ok=True)`` returns them as they
    are, for callers that only need them roughly, like a loop-candidate search).
    """

    def __init__(
        self,
        *,
        relinearize_threshold: float = 0.01,
        relinearize_skip: int = 1,
        robust_kernel: str = "cauchy",
        robust_k: float = 1.0,
        tail_keys: int = 10,
        full_every: int = 1,
        lazy_loops: bool = False,
    ) -> None:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(relinearize_threshold)
        params.relinearizeSkip = relinearize_skip
        self._isam = gtsam.ISAM2(params)
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()
        self._all_factors = gtsam.NonlinearFactorGraph()  # for g2o export
        self._keys: list[int] = []
        self._estimate: gtsam.Values | None = gtsam.Values()
        self._initial: dict[int, FloatArray] = {}
        # Estimates as numpy, in self._keys order, for the first len(self._est) keys.
        self._est = np.zeros((0, 3))
        self._index: dict[int, int] = {}
        self._sequential = True  # keys are 0, 1, 2, ... (GTSAM's Values order)
        self._needs_full = True  # a factor other than a chain extension is buffered
        self._pending_chain = False  # the one chain-extension factor is buffered
        self._pending_loop = False  # a robust (loop-closure) factor is buffered
        self.lazy_loops = bool(lazy_loops)
        self.stale = False  # older estimates predate the last update
        self.tail_keys = max(1, int(tail_keys))
        self.full_every = max(1, int(full_every))
        self._since_full = 0
        self.full_estimates = 0
        self.partial_estimates = 0
        self._updates = 0  # iSAM2 updates so far (versions the output read-back)
        self._current: tuple[tuple[int, int], FloatArray] | None = None
        self.robust_kernel = robust_kernel
        self.robust_k = robust_k
        self.n_factors = 0

    # ------------------------------------------------------------------ building
    def has_pose(self, key: int) -> bool:
        return key in self._initial

    def add_pose(self, key: int, initial: FloatArray) -> None:
        """A new variable ``key`` with its initial estimate ``[x, y, yaw]``."""
        if key in self._initial:
            raise SlamError(f"pose {key} already in the graph")
        self._new_values.insert(key, _p2(initial))
        self._initial[key] = np.asarray(initial, dtype=np.float64).copy()
        if key != len(self._keys):
            self._sequential = False
        self._index[key] = len(self._keys)
        self._keys.append(key)

    def add_prior(self, key: int, pose: FloatArray, information: FloatArray) -> None:
        f = gtsam.PriorFactorPose2(key, _p2(pose), _gaussian(information))
        self._needs_full = True
        self._new_factors.add(f)
        self._all_factors.add(f)
        self.n_factors += 1

    def add_between(
        self,
        key1: int,
        key2: int,
        measured: FloatArray,
        information: FloatArray,
        *,
        robust: bool = False,
    ) -> None:
        """Measurement of ``T_key1_key2`` with its 3x3 information (body frame of key2)."""
        base = _gaussian(information)
        noise = _robust(self.robust_kernel, base, self.robust_k) if robust else base
        f = gtsam.BetweenFactorPose2(key1, key2, _p2(measured), noise)
        # A factor that ties two existing poses (a loop closure) moves old estimates; one
        # that only attaches a new pose to the last one leaves them where they are.
        n_old = len(self._est)
        if not robust and key1 == n_old - 1 and key2 == n_old and not self._pending_chain:
            self._pending_chain = True
        elif robust and self.lazy_loops and key1 < n_old and key2 <= n_old:
            self._pending_loop = True
        else:
            self._needs_full = True
        self._new_factors.add(f)
        self._all_factors.add(gtsam.BetweenFactorPose2(key1, key2, _p2(measured), base))
        self.n_factors += 1

    # ------------------------------------------------------------------ solving
    def optimize(self, extra_iterations: int = 0) -> None:
        """Hand the buffered factors/values to iSAM2 (then clear them) and re-estimate.

        When the buffered factors only extend the chain (one new pose tied to the last
        one), older poses barely move, so only the newest ``tail_keys`` estimates are
        read back, and every estimate once every ``full_every`` such updates; after any
        other factor (a loop closure, a prior) every estimate is read back at once.
        """
        try:
            self._isam.update(self._new_factors, self._new_values)
            for _ in range(extra_iterations):
                self._isam.update()
        except RuntimeError as e:  # gtsam raises IndeterminantLinearSystem etc.
            raise SlamError(f"pose-graph optimisation failed: {e}") from e
        self._updates += 1
        n_old = len(self._est)
        partial = (
            (self._pending_chain or self._pending_loop)
            and not self._needs_full
            and extra_iterations == 0
            and self._sequential
            and len(self._keys) == n_old + 1
            and self._since_full + 1 < self.full_every
        )
        if partial:
            self._estimate = None  # a full gtsam.Values is built on demand only
            lo = max(0, len(self._keys) - self.tail_keys)
            tail = [_arr(self._isam.calculateEstimatePose2(k)) for k in self._keys[lo:]]
            self._est = np.vstack([self._est[:lo], np.asarray(tail).reshape(-1, 3)])
            self._since_full += 1
            self.partial_estimates += 1
            self.stale = self.stale or self._pending_loop
        else:
            self._read_all()
        self._new_factors = gtsam.NonlinearFactorGraph()
        self._new_values = gtsam.Values()
        self._needs_full = False
        self._pending_chain = False
        self._pending_loop = False

    def _read_all(self) -> None:
        self._estimate = self._isam.calculateEstimate()
        if self._sequential:  # GTSAM's Values are ordered by key: 0, 1, 2, ...
            arr = np.asarray(gtsam.utilities.extractPose2(self._estimate)).reshape(-1, 3)
        else:
            arr = np.array([_arr(self._estimate.atPose2(k)) for k in self._keys])
        self._est = np.array(arr, dtype=np.float64).reshape(-1, 3)
        self._since_full = 0
        self.full_estimates += 1
        self.stale = False

    def estimate(self, key: int) -> FloatArray:
        i = self._index.get(key)
        if self.stale and i is not None and i < len(self._est) - self.tail_keys:
            self._read_all()
        if i is not None and i < len(self._est):
            return self._est[i].copy()
        return self._initial[key].copy()

    def estimates(self, *, stale_ok: bool = False) -> FloatArray:
        """All poses ``(N, 3)`` in insertion order (buffered ones at their initial value).

        Stale older estimates (see the class docstring) are read back first unless
        ``stale_ok``.
        """
        if not self._keys:
            return np.zeros((0, 3))
        if self.stale and not stale_ok:
            self._read_all()
        if len(self._est) == len(self._keys):
            return self._est.copy()
        rest = [self._initial[k] for k in self._keys[len(self._est) :]]
        return np.vstack([self._est, np.asarray(rest).reshape(-1, 3)])

    def current_estimates(self) -> FloatArray:
        """Every pose's current iSAM2 estimate ``(N, 3)`` in insertion order, for output.

        Unlike :meth:`estimates` this reads every pose fresh (also those that a partial
        read left as they were) and changes nothing: neither what :meth:`estimates`
        returns nor when it next reads everything. So asking for the estimate does not
        change the later course of a caller that uses :meth:`estimates` (a SLAM front
        end's loop search). Cached until the next :meth:`optimize` or :meth:`add_pose`
        (a pose not optimised yet is given at its initial value, as :meth:`estimates`
        does).
        """
        if not self._keys:
            return np.zeros((0, 3))
        version = (self._updates, len(self._keys))  # a buffered pose changes it too
        if self._current is None or self._current[0] != version:
            values = self._isam.calculateEstimate()
            if self._sequential and values.size() == len(self._keys):
                arr = np.asarray(gtsam.utilities.extractPose2(values)).reshape(-1, 3)
            else:
                arr = np.array(
                    [
                        _arr(values.atPose2(k)) if values.exists(k) else self._initial[k]
                        for k in self._keys
                    ]
                ).reshape(-1, 3)
            self._current = (version, np.array(arr, dtype=np.float64))
        return self._current[1].copy()

    def keys(self) -> list[int]:
        return list(self._keys)

    def marginal_covariance(self, key: int) -> FloatArray:
        """3x3 marginal covariance of pose ``key`` (body frame)."""
        try:
            return np.asarray(self._isam.marginalCovariance(key))
        except RuntimeError as e:
            raise SlamError(f"no marginal for pose {key}: {e}") from e

    # ------------------------------------------------------------------ g2o
    def write_g2o(self, path: str | Path) -> Path:
        """Write the graph (Gaussian copies of every factor) and current estimates as g2o."""
        path = Path(path)
        vals = gtsam.Values()
        for k, pose in zip(self._keys, self.current_estimates(), strict=True):
            vals.insert(k, _p2(pose))
        graph = gtsam.NonlinearFactorGraph()
        for i in range(self._all_factors.size()):
            f = self._all_factors.at(i)
            if isinstance(f, gtsam.BetweenFactorPose2):
                graph.add(f)
        gtsam.writeG2o(graph, vals, str(path))
        return path


def read_g2o(path: str | Path) -> tuple[list[tuple[int, int, FloatArray, FloatArray]], dict]:
    """Read a 2D g2o file: ``(edges [(i, j, T_ij, information)], {key: pose})``."""
    path = Path(path)
    if not path.is_file():
        raise SlamError(f"{path}: g2o file not found")
    try:
        graph, values = gtsam.readG2o(str(path), False)
    except RuntimeError as e:
        raise SlamError(f"{path}: cannot read g2o: {e}") from e
    edges = []
    for i in range(graph.size()):
        f = graph.at(i)
        if isinstance(f, gtsam.BetweenFactorPose2):
            k1, k2 = f.keys()
            info = np.asarray(f.noiseModel().R()).T @ np.asarray(f.noiseModel().R())
            edges.append((int(k1), int(k2), _arr(f.measured()), info))
    poses = {int(k): _arr(values.atPose2(k)) for k in values.keys()}
    return edges, poses


def optimize_g2o(
    path: str | Path, *, max_iterations: int = 100, solver: str = "auto"
) -> tuple[FloatArray, float, float]:
    """Batch Levenberg-Marquardt optimisation of a g2o graph (first pose fixed by a prior).

    ``solver``: ``cholesky``, ``qr``, or ``auto`` (Cholesky, then QR when Cholesky makes
    no progress: badly conditioned graphs such as Carlone's INTEL make it fail).
    Returns ``(poses (N, 3) in key order, initial_error, final_error)``.
    """
    path = Path(path)
    if not path.is_file():
        raise SlamError(f"{path}: g2o file not found")
    try:
        graph, values = gtsam.readG2o(str(path), False)
    except RuntimeError as e:
        raise SlamError(f"{path}: cannot read g2o: {e}") from e
    keys = sorted(int(k) for k in values.keys())
    if not keys:
        raise SlamError(f"{path}: no vertices")
    graph.add(
        gtsam.PriorFactorPose2(
            keys[0], values.atPose2(keys[0]), gtsam.noiseModel.Diagonal.Sigmas([1e-3] * 3)
        )
    )
    e0 = graph.error(values)
    kinds = {"cholesky": ["MULTIFRONTAL_CHOLESKY"], "qr": ["MULTIFRONTAL_QR"]}.get(
        solver, ["MULTIFRONTAL_CHOLESKY", "MULTIFRONTAL_QR"]
    )
    result, e1 = values, e0
    for kind in kinds:
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(max_iterations)
        params.setLinearSolverType(kind)
        try:
            result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        except RuntimeError as e:
            log.debug("%s: %s failed: %s", path, kind, e)
            continue
        e1 = graph.error(result)
        if e1 < 0.999 * e0:
            break
        log.info("%s: %s made no progress, trying the next solver", path.name, kind)
    return np.array([_arr(result.atPose2(k)) for k in keys]), float(e0), float(e1)
