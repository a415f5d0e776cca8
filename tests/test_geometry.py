import numpy as np
import pytest

from hri_env.geometry import (
    CapsuleSet,
    capsule_distances,
    concatenate_capsules,
    point_capsule_distances,
    point_segment_distance,
    ray_capsule_clearance,
    ray_capsule_hit,
    ray_segment_clearance,
    segment_segment_distance,
    segment_segment_params,
)


def capsules(starts, ends, radii) -> CapsuleSet:
    starts = np.asarray(starts, dtype=float).reshape(-1, 3)
    return CapsuleSet(
        tuple(f"c{i}" for i in range(len(starts))),
        starts,
        np.asarray(ends, dtype=float).reshape(-1, 3),
        np.asarray(radii, dtype=float).reshape(-1),
    )


def random_capsules(rng, n, sphere_fraction=0.2) -> CapsuleSet:
    start = rng.uniform(-1.0, 1.0, (n, 3))
    end = start + rng.normal(0.0, 0.4, (n, 3))
    spheres = rng.random(n) < sphere_fraction
    end[spheres] = start[spheres]
    return capsules(start, end, rng.uniform(0.02, 0.2, n))


def sample_segment(p0, p1, n=801):
    s = np.linspace(0.0, 1.0, n)[:, None]
    return p0 + s * (p1 - p0)


def brute_segment_distance(p0, p1, q0, q1, n=2001):
    """Smallest distance from sampled points of p0-p1 to the segment q0-q1."""
    return point_segment_distance(sample_segment(p0, p1, n), q0, q1)[0].min()


# --- segment-segment: hand cases -------------------------------------------------------


def test_skew_perpendicular_segments():
    d, cp, cq = segment_segment_distance(
        np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.5, -1, 1]), np.array([0.5, 1, 1])
    )
    assert d == pytest.approx(1.0)
    np.testing.assert_allclose(cp, [0.5, 0, 0], atol=1e-15)
    np.testing.assert_allclose(cq, [0.5, 0, 1], atol=1e-15)


def test_closest_points_clamped_to_end_points():
    # Lines cross at x = 2, beyond the end of the first segment (x <= 1).
    d, cp, cq = segment_segment_distance(
        np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([2.0, -1, 0]), np.array([2.0, 1, 0])
    )
    assert d == pytest.approx(1.0)
    np.testing.assert_allclose(cp, [1, 0, 0])
    np.testing.assert_allclose(cq, [2, 0, 0])


@pytest.mark.parametrize(
    ("q0", "q1", "expected"),
    [
        ([0.2, 0.3, 0], [0.8, 0.3, 0], 0.3),  # parallel, overlapping
        ([0.8, 0.3, 0], [0.2, 0.3, 0], 0.3),  # anti-parallel, overlapping
        ([1.5, 0, 0], [2.5, 0, 0], 0.5),  # collinear, gap of 0.5
        ([-2.0, 0.4, 0], [-0.3, 0.4, 0], 0.5),  # parallel, offset 0.3 along, 0.4 across
    ],
)
def test_parallel_segments(q0, q1, expected):
    p0, p1 = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    d, cp, cq = segment_segment_distance(p0, p1, np.array(q0), np.array(q1))
    assert d == pytest.approx(expected, abs=1e-12)
    assert np.linalg.norm(cq - cp) == pytest.approx(expected, abs=1e-12)


def test_degenerate_segments_are_points():
    point = np.array([0.5, 2.0, 0.0])
    seg0, seg1 = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    d, cp, cq = segment_segment_distance(point, point, seg0, seg1)
    assert d == pytest.approx(2.0)
    np.testing.assert_allclose(cp, point)
    np.testing.assert_allclose(cq, [0.5, 0, 0])
    d, _, _ = segment_segment_distance(seg0, seg1, point, point)
    assert d == pytest.approx(2.0)
    d, _, _ = segment_segment_distance(point, point, seg1, seg1)
    assert d == pytest.approx(np.hypot(0.5, 2.0))
    s, t = segment_segment_params(point, point, seg1, seg1)
    assert (s, t) == (0.0, 0.0)


def test_identical_segments_have_zero_distance():
    p0, p1 = np.array([0.1, 0.2, 0.3]), np.array([0.4, -0.2, 0.9])
    d, cp, cq = segment_segment_distance(p0, p1, p0, p1)
    assert d == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(cp, cq, atol=1e-12)


# --- segment-segment: batched against brute force --------------------------------------


def test_batched_distances_match_brute_force():
    rng = np.random.default_rng(1)
    a = random_capsules(rng, 6)
    b = random_capsules(rng, 7)
    d, cp, cq = segment_segment_distance(
        a.start_m[:, None], a.end_m[:, None], b.start_m[None], b.end_m[None]
    )
    assert d.shape == (6, 7) and cp.shape == cq.shape == (6, 7, 3)
    for i in range(6):
        for j in range(7):
            brute = brute_segment_distance(a.start_m[i], a.end_m[i], b.start_m[j], b.end_m[j])
            # Sampling can only overestimate; steps are below 2 mm on these segments.
            assert d[i, j] <= brute + 1e-12
            assert brute - d[i, j] < 2e-3
            # The closest points lie on their segments and are d apart.
            assert np.linalg.norm(cq[i, j] - cp[i, j]) == pytest.approx(d[i, j])
            assert point_segment_distance(cp[i, j], a.start_m[i], a.end_m[i])[0] < 1e-12
            assert point_segment_distance(cq[i, j], b.start_m[j], b.end_m[j])[0] < 1e-12


def test_nearly_parallel_segments_match_brute_force():
    rng = np.random.default_rng(2)
    for _ in range(20):
        p0 = rng.normal(size=3)
        direction = rng.normal(size=3)
        p1 = p0 + direction
        offset = rng.normal(size=3) * 0.3
        q0 = p0 + offset + rng.uniform(-1, 1) * direction
        q1 = q0 + direction * rng.uniform(0.2, 1.5) + rng.normal(size=3) * 1e-9
        d, _, _ = segment_segment_distance(p0, p1, q0, q1)
        brute = brute_segment_distance(p0, p1, q0, q1)
        assert d <= brute + 1e-9
        assert brute - d < 2e-3


# --- point distances -------------------------------------------------------------------


def test_point_capsule_distances_hand_and_brute_force():
    caps = capsules([[0, 0, 0], [1, 1, 1]], [[1, 0, 0], [1, 1, 1]], [0.1, 0.2])
    points = np.array([[0.5, 0.5, 0.0], [1.5, 0, 0], [1, 1, 1.1], [0.5, 0, 0.05]])
    d = point_capsule_distances(points, caps)
    np.testing.assert_allclose(d[:, 0], [0.4, 0.4, np.sqrt(2.21) - 0.1, -0.05], atol=1e-12)
    np.testing.assert_allclose(d[2, 1], -0.1, atol=1e-12)
    rng = np.random.default_rng(3)
    caps = random_capsules(rng, 5)
    points = rng.uniform(-1.5, 1.5, (11, 3))
    d = point_capsule_distances(points, caps)
    for j in range(5):
        samples = sample_segment(caps.start_m[j], caps.end_m[j], 4001)
        brute = np.min(np.linalg.norm(points[:, None] - samples[None], axis=-1), axis=1)
        np.testing.assert_allclose(d[:, j], brute - caps.radius_m[j], atol=5e-4)
        assert np.all(d[:, j] <= brute - caps.radius_m[j] + 1e-9)


# --- capsule distances -----------------------------------------------------------------


def test_capsule_distance_hand_cases():
    a = capsules([[0, 0, 0]], [[1, 0, 0]], [0.1])
    b = capsules(
        [[0.5, 0, 1], [3, 0, 0], [0.5, 0, 0.15]],
        [[0.5, 0, 1], [3, 0, 0], [0.5, 1, 0.15]],
        [0.2, 0.5, 0.1],
    )
    d, ca, cb, n = capsule_distances(a, b)
    np.testing.assert_allclose(d[0], [0.7, 1.4, -0.05], atol=1e-12)
    np.testing.assert_allclose(n[0, 0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(ca[0, 0], [0.5, 0, 0.1], atol=1e-12)
    np.testing.assert_allclose(cb[0, 0], [0.5, 0, 0.8], atol=1e-12)
    np.testing.assert_allclose(n[0, 1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(ca[0, 1], [1.1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(cb[0, 1], [2.5, 0, 0], atol=1e-12)
    # Penetrating: the deepest points have crossed, their gap along the normal is -0.05.
    assert np.dot(cb[0, 2] - ca[0, 2], n[0, 2]) == pytest.approx(-0.05)


def test_capsule_normals_when_axes_touch():
    a = capsules([[0, 0, 0], [0.5, 0.5, 0]], [[1, 0, 0], [0.5, 0.5, 0]], [0.1, 0.1])
    b = capsules([[0.5, -1, 0], [0.5, 0.5, 0]], [[0.5, 1, 0], [0.5, 0.5, 0]], [0.1, 0.1])
    d, ca, cb, n = capsule_distances(a, b)
    np.testing.assert_allclose(d, [[-0.2, 0.3], [-0.2, -0.2]], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0)
    # Crossing axes, both centres at (0.5, 0, 0): +z.
    np.testing.assert_allclose(n[0, 0], [0, 0, 1])
    # A sphere on the axis of b: from its centre (0.5, 0.5, 0) to b's centre (0.5, 0, 0).
    np.testing.assert_allclose(n[1, 0], [0, -1, 0])
    # Concentric spheres: +z, the surface points are the poles.
    np.testing.assert_allclose(n[1, 1], [0, 0, 1])
    np.testing.assert_allclose(ca[1, 1], [0.5, 0.5, 0.1])
    np.testing.assert_allclose(cb[1, 1], [0.5, 0.5, -0.1])
    assert np.all(np.isfinite(ca)) and np.all(np.isfinite(cb))


def test_capsule_distances_random_invariants():
    rng = np.random.default_rng(4)
    a = random_capsules(rng, 9)
    b = random_capsules(rng, 16)
    d, ca, cb, n = capsule_distances(a, b)
    assert d.shape == (9, 16) and ca.shape == cb.shape == n.shape == (9, 16, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0)
    np.testing.assert_allclose(np.einsum("ijk,ijk->ij", cb - ca, n), d, atol=1e-12)
    # The surface points lie on the surfaces of their capsules.
    np.testing.assert_allclose(
        np.diagonal(point_capsule_distances(ca.reshape(-1, 3), a).reshape(9, 16, 9), 0, 0, 2),
        0.0,
        atol=1e-9,
    )
    axis, _, _ = segment_segment_distance(
        a.start_m[:, None], a.end_m[:, None], b.start_m[None], b.end_m[None]
    )
    np.testing.assert_allclose(d, axis - a.radius_m[:, None] - b.radius_m[None], atol=1e-12)
    d_ba, _, _, n_ba = capsule_distances(b, a)
    np.testing.assert_allclose(d_ba, d.T, atol=1e-12)
    np.testing.assert_allclose(n_ba, -n.transpose(1, 0, 2), atol=1e-9)


@pytest.mark.parametrize("cells", [1, 7, 64])
def test_batched_capsule_distances_give_each_cell_its_own_result_to_the_last_digit(cells):
    """A leading cell axis: robot-like sets with shared radii against per-cell body sets."""
    rng = np.random.default_rng(cells)
    robots = [random_capsules(rng, 8) for _ in range(cells)]
    humans = [random_capsules(rng, 17) for _ in range(cells)]
    touching = capsules([[0.5, 0.5, 0.0]], [[0.5, 0.5, 0.0]], [0.1])  # a sphere on an axis
    humans[0] = capsules(
        np.vstack([humans[0].start_m[:16], [[0.5, -1.0, 0.0]]]),
        np.vstack([humans[0].end_m[:16], [[0.5, 1.0, 0.0]]]),
        humans[0].radius_m,
    )
    robots[0] = capsules(
        np.vstack([robots[0].start_m[:7], touching.start_m]),
        np.vstack([robots[0].end_m[:7], touching.end_m]),
        robots[0].radius_m,
    )
    radius = robots[0].radius_m  # the robot's radii are the same in every cell
    robot = CapsuleSet(
        robots[0].names,
        np.stack([r.start_m for r in robots]),
        np.stack([r.end_m for r in robots]),
        radius,
    )
    human = CapsuleSet(
        humans[0].names,
        np.stack([h.start_m for h in humans]),
        np.stack([h.end_m for h in humans]),
        np.stack([h.radius_m for h in humans]),
    )
    batched = capsule_distances(robot, human)
    assert batched[0].shape == (cells, 8, 17) and batched[3].shape == (cells, 8, 17, 3)
    for cell in range(cells):
        alone = CapsuleSet(robots[cell].names, robots[cell].start_m, robots[cell].end_m, radius)
        for got, expected in zip(batched, capsule_distances(alone, humans[cell]), strict=True):
            np.testing.assert_array_equal(got[cell], expected)
    np.testing.assert_allclose(batched[3][0, 7, 16], [0.0, -1.0, 0.0])  # the centres' fallback


def test_concatenate_capsules():
    rng = np.random.default_rng(5)
    a, b = random_capsules(rng, 2), random_capsules(rng, 3)
    both = concatenate_capsules([a, b])
    assert len(both) == 5 and both.names == a.names + b.names
    np.testing.assert_array_equal(both.start_m[2:], b.start_m)
    np.testing.assert_array_equal(both.radius_m[:2], a.radius_m)
    assert len(concatenate_capsules([])) == 0
    assert concatenate_capsules([a]) is a


# --- sight lines -----------------------------------------------------------------------


def test_ray_hand_cases():
    origin = np.zeros((1, 3))
    target = np.array([[2.0, 0, 0]])
    caps = capsules(
        [[1, 0.05, 0], [1, 0.2, 0], [2.05, 0, 0], [1.98, 0.05, 0], [-1, 0, 0]],
        [[1, 0.05, 0], [1, 0.2, 0], [2.05, 0, 0], [1.98, 0.05, 0], [-1, 0, 0]],
        [0.1, 0.1, 0.04, 0.06, 0.5],
    )
    np.testing.assert_array_equal(
        ray_capsule_hit(origin, target, caps), [[True, False, False, True, False]]
    )
    # Leaving out the last 0.1 m keeps the capsule touching the target from counting.
    np.testing.assert_array_equal(
        ray_capsule_hit(origin, target, caps, target_margin_m=0.1),
        [[True, False, False, False, False]],
    )
    clearance, along = ray_capsule_clearance(origin, target, caps)
    np.testing.assert_allclose(clearance[0, :3], [-0.05, 0.1, 0.01], atol=1e-12)
    np.testing.assert_allclose(along[0, :3], [1.0, 1.0, 2.0], atol=1e-12)


def test_ray_against_capsule_crossing_it():
    # A long capsule lying across the sight line, below and then through it.
    origin = np.array([[0.0, 0, 0]])
    target = np.array([[0.0, 0, 3]])
    below = capsules([[-1, 0.3, 1.5]], [[1, 0.3, 1.5]], [0.25])
    through = capsules([[-1, 0.2, 1.5]], [[1, 0.2, 1.5]], [0.25])
    assert not ray_capsule_hit(origin, target, below)[0, 0]
    assert ray_capsule_hit(origin, target, through)[0, 0]


def test_ray_shorter_than_margin_reduces_to_origin():
    origin = np.zeros((2, 3))
    targets = np.array([[0.02, 0, 0], [0.0, 0, 0]])
    caps = capsules([[0.5, 0, 0], [0.01, 0, 0]], [[0.5, 0, 0], [0.01, 0, 0]], [0.1, 0.05])
    clearance, along = ray_capsule_clearance(origin, targets, caps, target_margin_m=0.05)
    np.testing.assert_allclose(clearance, [[0.4, -0.04], [0.4, -0.04]], atol=1e-12)
    np.testing.assert_allclose(along, 0.0)


def test_ray_matches_brute_force_and_shared_origin_path():
    rng = np.random.default_rng(6)
    caps = random_capsules(rng, 25)
    origin = np.array([2.5, -1.0, 1.5])
    targets = rng.uniform(-1.2, 1.2, (18, 3))
    margin = 0.05
    clearance, along = ray_capsule_clearance(np.tile(origin, (18, 1)), targets, caps, margin)
    shared_clearance, shared_along = ray_capsule_clearance(origin, targets, caps, margin)
    np.testing.assert_allclose(shared_clearance, clearance, atol=1e-9)
    np.testing.assert_allclose(shared_along, along, atol=1e-9)
    hits = ray_capsule_hit(origin, targets, caps, margin)
    assert 0 < hits.sum() < hits.size
    for k in range(18):
        length = np.linalg.norm(targets[k] - origin)
        end = origin + (targets[k] - origin) * (length - margin) / length
        samples = sample_segment(origin, end, 3001)
        sampled = point_capsule_distances(samples, caps)  # (3001, 25)
        sampled_clearance = sampled.min(axis=0)
        np.testing.assert_allclose(clearance[k], sampled_clearance, atol=2e-3)
        assert np.all(clearance[k] <= sampled_clearance + 1e-9)
        decided = np.abs(clearance[k]) > 2e-3
        np.testing.assert_array_equal(hits[k][decided], (sampled_clearance < 0)[decided])


def test_ray_rejects_bad_margin():
    caps = capsules([[0, 0, 0]], [[0, 0, 0]], [0.1])
    with pytest.raises(ValueError, match="target_margin_m"):
        ray_capsule_hit(np.zeros(3), np.ones((1, 3)), caps, target_margin_m=-0.1)
    with pytest.raises(ValueError, match="target_margin_m"):
        ray_capsule_hit(np.zeros(3), np.ones((1, 3)), caps, target_margin_m=float("nan"))


def test_ray_segment_clearance_equals_the_capsule_set_version_bit_for_bit():
    rng = np.random.default_rng(8)
    caps = random_capsules(rng, 25)
    targets = rng.uniform(-1.2, 1.2, (18, 3))
    for origin in (np.array([2.5, -1.0, 1.5]), rng.uniform(1.5, 2.5, (18, 3))):
        expected = ray_capsule_clearance(origin, targets, caps, 0.03)
        got = ray_segment_clearance(origin, targets, caps.start_m, caps.end_m, caps.radius_m, 0.03)
        for a, b in zip(expected, got, strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="target_margin_m"):
        ray_segment_clearance(np.zeros(3), targets, caps.start_m, caps.end_m, caps.radius_m, -1)


def test_capsule_distances_take_one_radius_for_a_whole_set():
    """A scalar radius applies to every capsule of its set (as numpy broadcasting did)."""
    a = CapsuleSet(
        ("a", "b"),
        np.array([[0, 0, 0], [1, 0, 0.0]]),
        np.array([[0, 0, 1], [1, 0, 1.0]]),
        np.array(0.1),
    )
    b = capsules([[0.5, 0.0, 0.5]], [[0.5, 0.0, 0.5]], [0.05])
    np.testing.assert_allclose(capsule_distances(a, b)[0], [[0.35], [0.35]], atol=1e-15)
