"""Compiled inner loops of the 2D scan matcher (numba, cached on disk).

The ICP in :mod:`maslam.slam.registration` spends its time in per-iteration numpy
overhead on a few hundred points, not in arithmetic: these kernels do one
iteration's normal equations, and the target map's normals, in one pass each.
They see plain float64 / int64 / bool arrays; frames and units are the caller's
(see :func:`maslam.slam.registration.icp_2d`).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def transform(src: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Points ``(M, 2)`` of a frame at ``pose = [x, y, yaw]`` -> parent-frame points."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    out = np.empty_like(src)
    for i in range(src.shape[0]):
        x, y = src[i, 0], src[i, 1]
        out[i, 0] = c * x - s * y + pose[0]
        out[i, 1] = s * x + c * y + pose[1]
    return out


@njit(cache=True, nogil=True)
def icp_step(
    p: np.ndarray,
    dist: np.ndarray,
    idx: np.ndarray,
    pose: np.ndarray,
    tpts: np.ndarray,
    tnorm: np.ndarray,
    tlin: np.ndarray,
    huber_k: float,
):
    """Huber-weighted Gauss-Newton normal equations of one ICP iteration.

    ``p``: source points in the target frame (m); ``dist`` / ``idx``: their nearest
    target point (``inf`` beyond the gate); a target point flagged ``tlin`` gives a
    point-to-line residual along its normal, any other a point-to-point residual
    pair. Increments rotate about the sensor position ``pose[:2]``.
    Returns ``(H (3, 3), g (3,), n_matched, sigma2)``, ``sigma2`` the weighted mean
    squared residual (m^2, floored at 1e-6).
    """
    h = np.zeros((3, 3))
    g = np.zeros(3)
    wsum = 0.0
    wr2 = 0.0
    n = 0
    j = np.zeros(3)
    for i in range(p.shape[0]):
        if not np.isfinite(dist[i]):
            continue
        n += 1
        k = idx[i]
        dx = p[i, 0] - tpts[k, 0]
        dy = p[i, 1] - tpts[k, 1]
        rx = p[i, 0] - pose[0]
        ry = p[i, 1] - pose[1]
        rows = 1 if tlin[k] else 2
        for row in range(rows):
            if tlin[k]:
                nx, ny = tnorm[k, 0], tnorm[k, 1]
                r = dx * nx + dy * ny
                j[0], j[1], j[2] = nx, ny, -nx * ry + ny * rx
            elif row == 0:
                r = dx
                j[0], j[1], j[2] = 1.0, 0.0, -ry
            else:
                r = dy
                j[0], j[1], j[2] = 0.0, 1.0, rx
            ar = abs(r)
            w = 1.0 if ar <= huber_k else huber_k / max(ar, 1e-12)
            for a in range(3):
                g[a] += w * j[a] * r
                for b in range(3):
                    h[a, b] += w * j[a] * j[b]
            wsum += w
            wr2 += w * r * r
    sigma2 = max(wr2 / max(wsum, 1.0), 1e-6)
    return h, g, n, sigma2


@njit(cache=True, nogil=True)
def line_normals(pts: np.ndarray, nn: np.ndarray, linear_ratio: float):
    """Unit normals (PCA of each point's ``nn`` neighbours) and a line-likeness flag.

    The normal is the smallest-spread eigenvector of the neighbours' 2x2 scatter; a
    point is line-like when that spread is below ``linear_ratio`` times the other.
    """
    m, kk = nn.shape
    normals = np.zeros((m, 2))
    linear = np.zeros(m, dtype=np.bool_)
    for i in range(m):
        mx = 0.0
        my = 0.0
        for a in range(kk):
            mx += pts[nn[i, a], 0]
            my += pts[nn[i, a], 1]
        mx /= kk
        my /= kk
        sxx = 0.0
        syy = 0.0
        sxy = 0.0
        for a in range(kk):
            cx = pts[nn[i, a], 0] - mx
            cy = pts[nn[i, a], 1] - my
            sxx += cx * cx
            syy += cy * cy
            sxy += cx * cy
        tr = sxx + syy
        det = sxx * syy - sxy * sxy
        disc = np.sqrt(max(tr * tr / 4.0 - det, 0.0))
        lmin = tr / 2.0 - disc
        lmax = tr / 2.0 + disc
        nx = sxy
        ny = lmin - sxx
        if np.hypot(nx, ny) < 1e-12:  # axis-aligned: the axis of the smaller spread
            nx, ny = (1.0, 0.0) if sxx < syy else (0.0, 1.0)
        nrm = np.hypot(nx, ny)
        normals[i, 0] = nx / nrm
        normals[i, 1] = ny / nrm
        linear[i] = lmin < linear_ratio * max(lmax, 1e-12)
    return normals, linear


@njit(cache=True, nogil=True)
def integrate_scan(
    log_odds: np.ndarray,
    seen: np.ndarray,
    r0: int,
    c0: int,
    hh: int,
    ww: int,
    imin: int,
    jmin: int,
    ox: float,
    oy: float,
    cos_a: np.ndarray,
    sin_a: np.ndarray,
    ranges_cells: np.ndarray,
    hit: np.ndarray,
    l_free: float,
    l_occ: float,
    sign: int,
) -> None:
    """Ray-cast one scan into a log-odds window, one update per cell.

    ``ox, oy``: the sensor position in cells (world frame / resolution); world cell
    ``(i, j)`` is window cell ``(i - imin, j - jmin)``, and the window is
    ``log_odds[r0:r0+hh, c0:c0+ww]`` (``seen`` counts observations alike). Each beam
    is sampled every half cell up to a cell short of its end (``ranges_cells``, in
    cells); a beam with ``hit`` marks its end cell occupied. A cell hit by any beam of
    the scan is not also marked free. ``sign=-1`` takes the scan out again.
    """
    mark = np.zeros((hh, ww), dtype=np.int8)
    for b in range(ranges_cells.shape[0]):
        rc = ranges_cells[b]
        n = int(np.floor((rc - 1.0) * 2.0))
        for k in range(n):
            step = k * 0.5
            i = int(np.floor(ox + step * cos_a[b])) - imin
            j = int(np.floor(oy + step * sin_a[b])) - jmin
            if 0 <= i < ww and 0 <= j < hh and mark[j, i] == 0:
                mark[j, i] = 1
        if hit[b]:
            i = int(np.floor(ox + rc * cos_a[b])) - imin
            j = int(np.floor(oy + rc * sin_a[b])) - jmin
            if 0 <= i < ww and 0 <= j < hh:
                mark[j, i] = 2
    for j in range(hh):
        for i in range(ww):
            m = mark[j, i]
            if m == 1:
                log_odds[r0 + j, c0 + i] += sign * l_free
                seen[r0 + j, c0 + i] += sign
            elif m == 2:
                log_odds[r0 + j, c0 + i] += sign * l_occ
                seen[r0 + j, c0 + i] += sign


@njit(cache=True, nogil=True, inline="always")
def _box_d2(qx: float, qy: float, x0: float, y0: float, cell: float, i: int, j: int) -> float:
    """Squared distance (m^2) from a point to grid cell ``(i, j)``'s square."""
    bx = max(x0 + i * cell - qx, 0.0, qx - (x0 + (i + 1) * cell))
    by = max(y0 + j * cell - qy, 0.0, qy - (y0 + (j + 1) * cell))
    return bx * bx + by * by


@njit(cache=True, nogil=True)
def grid_build(pts: np.ndarray, cell: float):
    """A bucket grid over 2D points: ``(x0, y0, nx, ny, start, order)``.

    Cell ``(i, j)`` (``i`` along x) spans ``[x0 + i*cell, x0 + (i+1)*cell)``; the
    points in cell ``c = i + j*nx`` are ``order[start[c]:start[c+1]]``.
    """
    n = pts.shape[0]
    x0 = pts[:, 0].min()
    y0 = pts[:, 1].min()
    nx = int((pts[:, 0].max() - x0) / cell) + 1
    ny = int((pts[:, 1].max() - y0) / cell) + 1
    cid = np.empty(n, dtype=np.int64)
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    for k in range(n):
        i = min(int((pts[k, 0] - x0) / cell), nx - 1)
        j = min(int((pts[k, 1] - y0) / cell), ny - 1)
        cid[k] = i + j * nx
        counts[cid[k] + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for k in range(n):
        order[fill[cid[k]]] = k
        fill[cid[k]] += 1
    return x0, y0, nx, ny, start, order


@njit(cache=True, nogil=True)
def grid_nearest(
    q: np.ndarray,
    pts: np.ndarray,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    start: np.ndarray,
    order: np.ndarray,
    gate: float,
):
    """Exact nearest neighbour of each query point within ``gate`` (m).

    Returns ``(dist, idx)`` like ``cKDTree.query(k=1, distance_upper_bound=gate)``:
    ``inf`` and ``len(pts)`` where no point lies closer than ``gate``. Cells are
    visited in rings around the query's cell and skipped when their box is already
    farther than the best match.
    """
    m = q.shape[0]
    n = pts.shape[0]
    dist = np.full(m, np.inf)
    idx = np.full(m, n, dtype=np.int64)
    rings = int(np.ceil(gate / cell)) + 1
    for a in range(m):
        qx, qy = q[a, 0], q[a, 1]
        fi = (qx - x0) / cell
        fj = (qy - y0) / cell
        ci = int(np.floor(fi))
        cj = int(np.floor(fj))
        best = gate * gate
        bi = -1
        for r in range(rings + 1):
            if r >= 1 and ((r - 1) * cell) ** 2 >= best:
                break
            for j in range(cj - r, cj + r + 1):
                if j < 0 or j >= ny:
                    continue
                edge_row = j == cj - r or j == cj + r
                step = 1 if edge_row else 2 * r
                i = ci - r
                while i <= ci + r:
                    if 0 <= i < nx:
                        if _box_d2(qx, qy, x0, y0, cell, i, j) < best:
                            c = i + j * nx
                            for t in range(start[c], start[c + 1]):
                                k = order[t]
                                dx = pts[k, 0] - qx
                                dy = pts[k, 1] - qy
                                d2 = dx * dx + dy * dy
                                if d2 < best:
                                    best = d2
                                    bi = k
                    if step == 0:
                        break
                    i += step
        if bi >= 0:
            dist[a] = np.sqrt(best)
            idx[a] = bi
    return dist, idx


@njit(cache=True, nogil=True)
def grid_knn(
    pts: np.ndarray,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    start: np.ndarray,
    order: np.ndarray,
    k: int,
) -> np.ndarray:
    """Indices ``(M, k)`` of each point's ``k`` nearest points (itself included), nearest first.

    Exact (ties aside) like ``cKDTree.query(pts, k)``; needs ``len(pts) >= k``.
    """
    m = pts.shape[0]
    out = np.empty((m, k), dtype=np.int64)
    bd = np.empty(k)
    bi = np.empty(k, dtype=np.int64)
    for a in range(m):
        qx, qy = pts[a, 0], pts[a, 1]
        ci = min(int((qx - x0) / cell), nx - 1)
        cj = min(int((qy - y0) / cell), ny - 1)
        bd[:] = np.inf
        bi[:] = -1
        r = 0
        while True:
            if r >= 1 and ((r - 1) * cell) ** 2 >= bd[k - 1]:
                break
            if ci - r < 0 and cj - r < 0 and ci + r >= nx and cj + r >= ny:
                break
            for j in range(max(cj - r, 0), min(cj + r, ny - 1) + 1):
                edge_row = j == cj - r or j == cj + r
                for i in range(max(ci - r, 0), min(ci + r, nx - 1) + 1):
                    if not edge_row and i != ci - r and i != ci + r:
                        continue
                    if _box_d2(qx, qy, x0, y0, cell, i, j) >= bd[k - 1]:
                        continue
                    c = i + j * nx
                    for t in range(start[c], start[c + 1]):
                        p = order[t]
                        dx = pts[p, 0] - qx
                        dy = pts[p, 1] - qy
                        d2 = dx * dx + dy * dy
                        if d2 < bd[k - 1]:
                            s = k - 1
                            while s > 0 and bd[s - 1] > d2:
                                bd[s] = bd[s - 1]
                                bi[s] = bi[s - 1]
                                s -= 1
                            bd[s] = d2
                            bi[s] = p
            r += 1
        out[a, :] = bi
    return out


@njit(cache=True, nogil=True, inline="always")
def _wrap(a: float) -> float:
    """Angle (rad) wrapped to ``[-pi, pi)``, as :func:`maslam.slam.pose2.wrap_angle`."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True, nogil=True)
def _solve3(a: np.ndarray, b: np.ndarray):
    """``(x, ok)`` with ``a @ x = b`` for a 3x3 ``a`` (Gaussian elimination, partial pivoting)."""
    m = a.copy()
    x = b.copy()
    for c in range(3):
        p = c
        for r in range(c + 1, 3):
            if abs(m[r, c]) > abs(m[p, c]):
                p = r
        if m[p, c] == 0.0 or not np.isfinite(m[p, c]):
            return x, False
        if p != c:
            for k in range(3):
                m[c, k], m[p, k] = m[p, k], m[c, k]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, 3):
            f = m[r, c] / m[c, c]
            for k in range(c, 3):
                m[r, k] -= f * m[c, k]
            x[r] -= f * x[c]
    for c in range(2, -1, -1):
        s = x[c]
        for k in range(c + 1, 3):
            s -= m[c, k] * x[k]
        x[c] = s / m[c, c]
    ok = np.isfinite(x[0]) and np.isfinite(x[1]) and np.isfinite(x[2])
    return x, ok


@njit(cache=True, nogil=True)
def cap_info(info: np.ndarray, sig: np.ndarray, min_ratio: float) -> np.ndarray:
    """Compiled :func:`maslam.slam.registration.cap_information` (same maths)."""
    m = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            m[a, b] = 0.5 * (info[a, b] + info[b, a]) * sig[a] * sig[b]
    out = np.zeros((3, 3))
    finite = np.isfinite(m).all()
    if finite:
        w, v = np.linalg.eigh(m)
    if not finite or w[2] <= 0:
        for a in range(3):
            out[a, a] = min_ratio / sig[a] ** 2
        return out
    for k in range(3):
        wk = min(max(w[k] / w[2], min_ratio), 1.0)
        for a in range(3):
            for b in range(3):
                out[a, b] += v[a, k] * wk * v[b, k]
    for a in range(3):
        for b in range(3):
            out[a, b] /= sig[a] * sig[b]
    return out


@njit(cache=True, nogil=True)
def icp_loop(
    src: np.ndarray,
    tpts: np.ndarray,
    tnorm: np.ndarray,
    tlin: np.ndarray,
    x0: float,
    y0: float,
    cell: float,
    nx: int,
    ny: int,
    start: np.ndarray,
    order: np.ndarray,
    init: np.ndarray,
    lam_prior: np.ndarray,
    use_cap: bool,
    cap_sig: np.ndarray,
    max_iterations: int,
    max_gate: float,
    min_gate: float,
    gate_decay: float,
    tolerance: float,
    huber_k: float,
):
    """The iterations of :func:`maslam.slam.registration.icp_2d` in one compiled call.

    Each iteration: nearest target point of every source point within the gate,
    Huber normal equations (:func:`icp_step`), a Gauss-Newton step with the prior
    ``lam_prior`` (aligned frame) pulling towards ``init`` (with ``use_cap``, the scan
    term's information is capped by :func:`cap_info` first); the gate shrinks by
    ``gate_decay`` per iteration and halves after a converged step.
    Returns ``(pose, H, sigma2, iterations, converged)``.
    """
    pose = init.copy()
    h = np.eye(3) * 1e-9
    sigma2 = 0.01**2
    gate = max_gate
    converged = False
    it = 0
    any_prior = False
    for a in range(3):
        for b in range(3):
            if lam_prior[a, b] != 0.0:
                any_prior = True
    capped = use_cap and any_prior
    lhs = np.empty((3, 3))
    rhs = np.empty(3)
    dp = np.empty(3)
    for it in range(1, max_iterations + 1):  # noqa: B007 (returned)
        p = transform(src, pose)
        d, idx = grid_nearest(p, tpts, x0, y0, cell, nx, ny, start, order, gate)
        h_it, g, n_ok, s2 = icp_step(p, d, idx, pose, tpts, tnorm, tlin, huber_k)
        if n_ok < 5:
            break
        h, sigma2 = h_it, s2
        dp[0] = pose[0] - init[0]
        dp[1] = pose[1] - init[1]
        dp[2] = _wrap(pose[2] - init[2])
        if not capped:
            for a in range(3):
                rhs[a] = g[a] / sigma2
                for b in range(3):
                    lhs[a, b] = h[a, b] / sigma2 + lam_prior[a, b] + (1e-9 if a == b else 0.0)
                    rhs[a] += lam_prior[a, b] * dp[b]
            sol, ok = _solve3(lhs, rhs)
            delta = -sol
        else:
            for a in range(3):
                for b in range(3):
                    lhs[a, b] = h[a, b] + (1e-9 if a == b else 0.0)
            own, ok = _solve3(lhs, g)
            if not ok:
                break
            own = -own
            cap = cap_info(h / sigma2, cap_sig, 1e-4)
            for a in range(3):
                rhs[a] = 0.0
                for b in range(3):
                    lhs[a, b] = cap[a, b] + lam_prior[a, b] + (1e-9 if a == b else 0.0)
                    rhs[a] += cap[a, b] * own[b] - lam_prior[a, b] * dp[b]
            delta, ok = _solve3(lhs, rhs)
        if not ok:
            break
        pose = np.array([pose[0] + delta[0], pose[1] + delta[1], _wrap(pose[2] + delta[2])])
        if np.hypot(delta[0], delta[1]) < tolerance and abs(delta[2]) < tolerance:
            if gate <= min_gate + 1e-9:
                converged = True
                break
            gate = max(min_gate, gate * 0.5)
        else:
            gate = max(min_gate, gate * gate_decay)
    return pose, h, sigma2, it, converged


@njit(cache=True, nogil=True)
def stamp_near(
    mask: np.ndarray, pts: np.ndarray, lo_x: float, lo_y: float, cell: float, radius: float
) -> None:
    """Set ``mask[i, j]`` (``i`` along x, ``j`` along y) for every cell whose centre lies
    within ``radius`` of a point."""
    r = int(np.ceil(radius / cell))
    r2 = radius * radius
    for k in range(pts.shape[0]):
        ci = int(np.floor((pts[k, 0] - lo_x) / cell))
        cj = int(np.floor((pts[k, 1] - lo_y) / cell))
        for i in range(max(0, ci - r), min(mask.shape[0], ci + r + 1)):
            dx = lo_x + (i + 0.5) * cell - pts[k, 0]
            for j in range(max(0, cj - r), min(mask.shape[1], cj + r + 1)):
                dy = lo_y + (j + 0.5) * cell - pts[k, 1]
                if dx * dx + dy * dy <= r2:
                    mask[i, j] = True


@njit(cache=True, nogil=True)
def march_beams(
    passes: np.ndarray,
    last: np.ndarray,
    origins: np.ndarray,
    owner: np.ndarray,
    ends: np.ndarray,
    lo_x: float,
    lo_y: float,
    cell: float,
    start: float,
    margin: float,
) -> None:
    """Walk each beam ``origins[owner[k]] -> ends[k]`` every half cell, from ``start``
    to ``margin`` short of its end point (m), and add one to ``passes[i, j]`` (``i``
    along x, ``j`` along y) in every cell walked, once per scan ``owner[k]``: ``last``
    (preset to -1) holds the last scan counted per cell, so beams come grouped by scan.
    """
    step = 0.5 * cell
    for k in range(ends.shape[0]):
        ox, oy = origins[owner[k], 0], origins[owner[k], 1]
        dx, dy = ends[k, 0] - ox, ends[k, 1] - oy
        length = np.sqrt(dx * dx + dy * dy)
        if length <= start + margin:
            continue
        ux, uy = dx / length, dy / length
        n = int(np.floor((length - margin - start) / step)) + 1
        for s in range(n):
            d = start + s * step
            i = int(np.floor((ox + d * ux - lo_x) / cell))
            j = int(np.floor((oy + d * uy - lo_y) / cell))
            if 0 <= i < passes.shape[0] and 0 <= j < passes.shape[1] and last[i, j] != owner[k]:
                last[i, j] = owner[k]
                passes[i, j] += 1
