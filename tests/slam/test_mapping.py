import numpy as np

from maslam.slam.mapping import KeyframeMapper


def _room_scan(raycast, segments, pose, n=360):
    ang = -np.pi + np.arange(n) * 2 * np.pi / n
    return raycast(segments, pose, ang, 8.0), ang


def test_walls_occupied_interior_free(office, raycast_fn):
    m = KeyframeMapper(0.1, max_range_m=8.0)
    for k, pose in enumerate([np.array([0.5, 0.0, 0.0]), np.array([7.5, 4.0, 2.0])]):
        r, a = _room_scan(raycast_fn, office, pose)
        m.add_keyframe(k, pose, r, a, np.isfinite(r), ~np.isfinite(r))
    g = m.grid()
    # a point on the outer wall y = -2 is occupied, a point in the open is free
    xs = np.arange(1.05, 7.0, 0.1)
    ij = g.world_to_cell(np.column_stack([xs, np.full_like(xs, -2.0)]))
    band = np.array([g.data[j - 1 : j + 2, i].max() for i, j in ij])
    assert (band >= g.occupied_threshold).mean() > 0.8
    i, j = g.world_to_cell([[1.5, 0.0]])[0]
    assert 0 <= g.data[j, i] < g.free_threshold
    # outside the room nothing was observed
    i, j = g.world_to_cell([[4.0, -2.6]])[0]
    assert g.data[j, i] == -1


def test_moved_keyframes_trigger_one_rebuild(office, raycast_fn):
    m = KeyframeMapper(0.1)
    pose = np.array([0.5, 0.0, 0.0])
    r, a = _room_scan(raycast_fn, office, pose)
    m.add_keyframe(0, pose, r, a, np.isfinite(r))
    g1 = m.grid()
    assert m.rebuilds == 0
    assert not m.update_poses({0: pose + np.array([0.001, 0.0, 0.0])})  # below threshold
    assert m.update_poses({0: pose + np.array([1.0, 0.0, 0.0])})
    g2 = m.grid()
    m.grid()
    assert m.rebuilds == 1
    # the wall moved with the keyframe by 1 m = 10 cells
    occ1 = np.argwhere(g1.occupied_mask())[:, 1] * 0.1 + g1.origin[0]
    occ2 = np.argwhere(g2.occupied_mask())[:, 1] * 0.1 + g2.origin[0]
    assert abs((occ2.max() - occ1.max()) - 1.0) < 0.15


def test_partial_update_equals_full_rebuild(office, raycast_fn):
    poses = [np.array([0.5 + 0.7 * k, 0.0, 0.1 * k]) for k in range(8)]
    m = KeyframeMapper(0.1)
    for k, p in enumerate(poses):
        r, a = _room_scan(raycast_fn, office, p)
        m.add_keyframe(k, p, r, a, np.isfinite(r), ~np.isfinite(r))
    m.grid()
    moved = np.array(poses)
    moved[2] += [0.3, -0.2, 0.05]
    moved[5] += [-0.25, 0.1, -0.04]
    assert m.update_poses(moved)
    partial = m.grid()
    assert m.partial_updates == 1 and m.rebuilds == 0
    m.rebuild()
    full = m.grid()
    assert partial.data.shape == full.data.shape
    assert np.array_equal(partial.origin, full.origin)
    assert np.abs(partial.data.astype(int) - full.data.astype(int)).max() <= 1
    # the moved keyframes really changed the map
    m2 = KeyframeMapper(0.1)
    for k, p in enumerate(poses):
        r, a = _room_scan(raycast_fn, office, p)
        m2.add_keyframe(k, p, r, a, np.isfinite(r), ~np.isfinite(r))
    assert (m2.grid().data != full.data).sum() > 20
