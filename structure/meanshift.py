"""MeanShift facade: scikit-learn's flat-kernel MeanShift, vectorised.

``sklearn.cluster.MeanShift`` runs one Python loop per seed with one tree query per
iteration (about 5-10 ms for a handful of points on this machine, hundreds of ms for
thousands), which is far over the structured map's budget. This module re-implements
the *same* algorithm with numpy, all seeds advancing together:

* seeds: ``bin_seeding`` rounds points to a grid of ``bandwidth``-sized bins and keeps
  every bin with at least ``min_bin_freq`` points (sklearn ``get_bin_seeds``, including
  its "binning failed, use the points" fallback);
* each seed moves to the mean of the points within ``bandwidth`` (distance ``<=``) until
  it moves by at most ``1e-3 * bandwidth`` or after ``max_iter`` iterations;
* converged means are sorted by (number of points within, coordinates), descending, and a
  mean within ``bandwidth`` of a stronger one is dropped.

:func:`estimate_bandwidth` matches ``sklearn.cluster.estimate_bandwidth`` (same random
subsample for the same seed): the mean over the (sub)sample of the distance to the
``int(quantile * n)``-th nearest neighbour, the point itself counted.

The tests compare both functions with scikit-learn's. ``backend="sklearn"`` calls
scikit-learn itself. Points are ``(N, 2)`` float64 metres in any frame.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from maslam.structure.errors import StructureError

_CHUNK = 1 << 21  # elements of one distance block


def estimate_bandwidth(
    points: NDArray[np.float64],
    *,
    quantile: float = 0.3,
    n_samples: int | None = 500,
    seed: int = 0,
    backend: str = "numpy",
) -> float:
    """Mean distance (m) to the ``int(quantile * n)``-th neighbour over a random subsample."""
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2 or len(x) == 0:
        raise StructureError(f"estimate_bandwidth needs a non-empty (N, D) array, got {x.shape}")
    if backend == "sklearn":
        from sklearn.cluster import estimate_bandwidth as sk_estimate

        return float(sk_estimate(x, quantile=quantile, n_samples=n_samples, random_state=seed))
    if n_samples is not None:
        x = x[np.random.RandomState(seed).permutation(len(x))[:n_samples]]
    k = max(1, int(len(x) * quantile))
    total = 0.0
    sq = np.einsum("ij,ij->i", x, x)
    rows = max(1, _CHUNK // len(x))
    for a in range(0, len(x), rows):
        b = x[a : a + rows]
        d2 = sq[a : a + rows, None] + sq[None, :] - 2.0 * (b @ x.T)
        kth = np.partition(d2, k - 1, axis=1)[:, k - 1]
        total += float(np.sqrt(np.maximum(kth, 0.0)).sum())
    return total / len(x)


def bin_seeds(
    points: NDArray[np.float64], bin_size: float, min_bin_freq: int = 1
) -> NDArray[np.float64]:
    """Centres of the ``bin_size`` grid bins holding >= ``min_bin_freq`` points.

    As scikit-learn: when every point has its own bin, the points themselves are returned.
    """
    x = np.asarray(points, dtype=np.float64)
    binned = np.round(x / bin_size)
    uniq, counts = np.unique(binned, axis=0, return_counts=True)
    seeds = uniq[counts >= min_bin_freq]
    if len(seeds) == len(x):
        return x.copy()
    return seeds * bin_size


def mean_shift(
    points: NDArray[np.float64],
    bandwidth: float,
    *,
    bin_seeding: bool = True,
    min_bin_freq: int = 1,
    max_iter: int = 300,
    backend: str = "numpy",
) -> NDArray[np.float64]:
    """Cluster centres ``(C, D)`` of flat-kernel MeanShift, strongest first.

    Returns an empty ``(0, D)`` array when no seed has a point within ``bandwidth``.
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2 or len(x) == 0:
        raise StructureError(f"mean_shift needs a non-empty (N, D) array, got {x.shape}")
    if not (np.isfinite(bandwidth) and bandwidth > 0):
        raise StructureError(f"mean_shift bandwidth must be > 0, got {bandwidth}")
    if backend == "sklearn":
        return _sklearn_mean_shift(x, bandwidth, bin_seeding, min_bin_freq, max_iter)
    seeds = bin_seeds(x, bandwidth, min_bin_freq) if bin_seeding else x.copy()
    means, counts = _shift_all(x, seeds, float(bandwidth), max_iter)
    keep = counts > 0
    return _dedupe(means[keep], counts[keep], float(bandwidth))


def _shift_all(
    x: NDArray[np.float64], seeds: NDArray[np.float64], bw: float, max_iter: int
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Advance every seed as sklearn's ``_mean_shift_single_seed`` does, all at once."""
    means = np.array(seeds, dtype=np.float64)
    counts = np.zeros(len(means), dtype=np.int64)
    active = np.arange(len(means))
    stop2 = (1e-3 * bw) ** 2
    bw2 = bw * bw
    sq = np.einsum("ij,ij->i", x, x)
    rows = max(1, _CHUNK // len(x))
    for it in range(max_iter + 1):
        if len(active) == 0:
            break
        done = np.zeros(len(active), dtype=bool)
        for a in range(0, len(active), rows):
            idx = active[a : a + rows]
            m = means[idx]
            d2 = np.einsum("ij,ij->i", m, m)[:, None] + sq[None, :] - 2.0 * (m @ x.T)
            within = d2 <= bw2
            cnt = within.sum(axis=1)
            empty = cnt == 0
            new = (within.astype(np.float64) @ x) / np.maximum(cnt, 1)[:, None]
            new[empty] = m[empty]
            moved2 = np.einsum("ij,ij->i", new - m, new - m)
            means[idx] = new
            counts[idx] = np.where(empty, 0, cnt)
            done[a : a + rows] = empty | (moved2 <= stop2) | (it == max_iter)
        active = active[~done]
    return means, counts


def _dedupe(
    means: NDArray[np.float64], counts: NDArray[np.int64], bw: float
) -> NDArray[np.float64]:
    """sklearn's post-processing: strongest first, drop centres within ``bw`` of a kept one."""
    if len(means) == 0:
        return np.zeros((0, means.shape[1] if means.ndim == 2 else 2))
    # identical means collapse to one entry (sklearn keys a dict by the tuple)
    uniq, first = np.unique(means, axis=0, return_index=True)
    c = counts[first]
    # sort by (count, coordinates) descending, as sorted(..., reverse=True) on tuples
    keys = [uniq[:, d] for d in range(uniq.shape[1] - 1, -1, -1)]
    order = np.lexsort((*keys, c))[::-1]
    centres = uniq[order]
    d2 = ((centres[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
    near = d2 <= bw * bw
    unique = np.ones(len(centres), dtype=bool)
    for i in range(len(centres)):
        if unique[i]:
            unique[near[i]] = False
            unique[i] = True
    return centres[unique]


def _sklearn_mean_shift(
    x: NDArray[np.float64], bw: float, bin_seeding: bool, min_bin_freq: int, max_iter: int
) -> NDArray[np.float64]:
    import warnings

    from sklearn.cluster import MeanShift

    ms = MeanShift(
        bandwidth=np.float64(bw),
        bin_seeding=bin_seeding,
        min_bin_freq=min_bin_freq,
        max_iter=max_iter,
        cluster_all=True,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "binning data failed" is expected
        try:
            ms.fit(x)
        except ValueError:  # no point within bandwidth of any seed
            return np.zeros((0, x.shape[1]))
    return np.asarray(ms.cluster_centers_, dtype=np.float64)
