"""What a render shows of each part (methods/arthoi/track_refresh.py: part_coverage)."""

from __future__ import annotations

import numpy as np

from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud
from arthoi_bench.methods.arthoi.track_refresh import part_coverage

K = np.array([[50.0, 0.0, 31.5], [0.0, 50.0, 23.5], [0.0, 0.0, 1.0]])
WIDTH, HEIGHT = 64, 48


def _plane(z: float, half_width: float, spacing: float, tilt: float = 0.0) -> np.ndarray:
    """Centres on a plane at depth z (tilted about the vertical axis by ``tilt`` radians)."""
    xs = np.arange(-half_width, half_width + 1e-9, spacing)
    gx, gy = np.meshgrid(xs, xs * 0.75)
    return np.column_stack([gx.ravel() * np.cos(tilt), gy.ravel(), z + gx.ravel() * np.sin(tilt)])


def _cloud(points: np.ndarray, sigma: float, normal_tilt: float = 0.0) -> GaussianCloud:
    n = len(points)
    # Flat Gaussians: local z (the thin axis) is the plane's normal, turned about y by the tilt.
    quat = [np.cos(-normal_tilt / 2), 0.0, np.sin(-normal_tilt / 2), 0.0]
    return GaussianCloud(
        means=points, quats=np.tile(quat, (n, 1)), scales=np.tile([sigma, sigma, 1e-3], (n, 1)),
        opacities=np.full(n, 0.95), colors=np.full((n, 3), 0.5), point_index=np.arange(n),
    )  # fmt: skip


def _behind(back: np.ndarray) -> np.ndarray:
    """Centres of the 3-m plane behind the 2-m one (which covers |x| < 0.45, |y| < 0.34 at 3 m)."""
    return (np.abs(back[:, 0]) < 0.4) & (np.abs(back[:, 1]) < 0.3)


def _pixels(points: np.ndarray) -> np.ndarray:
    return np.rint(points[:, :2] / points[:, 2:3] * 50.0 + np.array([31.5, 23.5])).astype(int)


def test_part_coverage_a_plane_hides_the_one_behind() -> None:
    # Part 1: a plane at 2 m; part 0: a wider plane at 3 m behind it.
    front = _plane(2.0, 0.3, 0.02)
    back = _plane(3.0, 0.9, 0.02)
    cloud = _cloud(np.concatenate([front, back]), 0.02)
    part = np.concatenate([np.ones(len(front), int), np.zeros(len(back), int)])
    coverage = part_coverage(cloud, part, np.eye(4)[None], K, np.eye(4), WIDTH, HEIGHT)
    assert coverage.part_weight.shape == (2, HEIGHT, WIDTH)
    seen = coverage.gaussian_weight >= 0.02  # TrackRefresher.min_weight_px
    assert seen[: len(front)].mean() > 0.95
    # Hidden: the back plane's centres behind the front one get (almost) no weight.
    assert coverage.gaussian_weight[len(front) :][_behind(back)].max() < 0.01
    behind = _behind(back)
    beside = (np.abs(back[:, 0]) > 0.6) | (np.abs(back[:, 1]) > 0.5)
    uv = _pixels(back)
    inside = (uv[:, 0] >= 1) & (uv[:, 0] < WIDTH - 1) & (uv[:, 1] >= 1) & (uv[:, 1] < HEIGHT - 1)
    assert not seen[len(front) :][behind].any()
    assert seen[len(front) :][beside & inside].mean() > 0.95
    # Part weights: the front plane's footprint is part 1, around it part 0; together the alpha.
    centre = _pixels(np.array([[0.0, 0.0, 2.0]]))[0]
    assert coverage.part_weight[1, centre[1], centre[0]] > 0.9
    assert coverage.part_weight[0, 24, 44] > 0.9 and coverage.part_weight[1, 24, 44] < 0.01  # beside it
    # The Gaussians' weights add up to the image's summed alpha.
    total = coverage.part_weight.sum()
    assert abs(coverage.gaussian_weight.sum() - total) < 1e-3 * total


def test_part_coverage_sees_a_plane_at_a_grazing_angle() -> None:
    # A plane turned 75° from facing the camera, dense centres: most must count as seen, though a
    # centre's neighbours along the plane are nearer than it at its own pixel.
    tilt = np.radians(75.0)
    plane = _plane(2.0, 0.4, 0.02, tilt=tilt)
    cloud = _cloud(plane, 0.02, normal_tilt=tilt)
    coverage = part_coverage(cloud, np.ones(len(plane), int), np.eye(4)[None], K, np.eye(4), WIDTH, HEIGHT)
    uv = _pixels(plane)
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < WIDTH) & (uv[:, 1] >= 0) & (uv[:, 1] < HEIGHT)
    # Seen centres: at least as many as there are pixels the plane covers (each pixel shows one).
    covered = int((coverage.part_weight[1] > 0.5).sum())
    assert (coverage.gaussian_weight[inside] >= 0.02).sum() >= 0.5 * covered
    assert covered > 50


def test_part_coverage_moves_the_parts_and_batches_labels() -> None:
    # Four parts (two renders of three labels): part k is a small plane at x = 0.3 (k − 2) after its pose.
    planes = [_plane(2.0, 0.05, 0.01) for _ in range(4)]
    cloud = _cloud(np.concatenate(planes), 0.01)
    part = np.concatenate([np.full(len(p), k) for k, p in enumerate(planes)])
    poses = np.tile(np.eye(4), (3, 1, 1))
    for k in range(1, 4):
        poses[k - 1, 0, 3] = 0.3 * (k - 2) + (0.0 if k != 2 else 0.0)
    poses[1, 1, 3] = 0.3  # part 2 moved down instead of sideways
    coverage = part_coverage(cloud, part, poses, K, np.eye(4), WIDTH, HEIGHT)
    assert coverage.part_weight.shape == (4, HEIGHT, WIDTH)
    expected = {0: (0.0, 0.0), 1: (-0.3, 0.0), 2: (0.0, 0.3), 3: (0.3, 0.0)}
    for k, (x, y) in expected.items():
        u, v = _pixels(np.array([[x, y, 2.0]]))[0]
        assert coverage.part_weight[k, v, u] > 0.9, k
        assert coverage.part_weight[:, v, u].sum() < 1.0 + 1e-5
    assert (coverage.gaussian_weight > 0).all()


def test_seed_tracks_binds_points_in_the_region_to_candidate_gaussians() -> None:
    from arthoi_bench.methods.arthoi.track_refresh import seed_tracks

    rng = np.random.default_rng(0)
    video = np.repeat(rng.integers(0, 255, (1, HEIGHT, WIDTH, 3), dtype=np.uint8), 4, axis=0)
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH]
    uv = np.column_stack([u.ravel(), v.ravel()]).astype(float) + 0.3  # one "Gaussian" per pixel
    region = np.zeros((HEIGHT, WIDTH), dtype=bool)
    region[10:30, 10:30] = True
    candidates = np.flatnonzero(u.ravel() < 20)  # only the left half of the region may bind

    class Still:  # a tracker for a still video that loses every point in the top rows at the start
        def track(self, video, points, t_src, t_tgt):  # noqa: ANN001, ANN202
            n = abs(t_tgt - t_src) + 1
            seen = np.ones((n, len(points)), dtype=bool)
            seen[:, points[:, 1] < 14] = False
            return np.repeat(points[None], n, axis=0), seen

    tracks, gaussians = seed_tracks(video, 1, region, uv, candidates, Still(), 50, match_px=1.0)
    assert tracks.shape == (4, len(gaussians), 2) and 10 <= len(gaussians) <= 50
    assert np.isnan(tracks[0]).all() and np.isfinite(tracks[1:]).all()
    assert np.isin(gaussians, candidates).all()
    points = tracks[1]
    assert (points[:, 0] < 20.5).all() and (points[:, 1] >= 14).all()  # bound left half; unseen dropped
    distance = np.linalg.norm(uv[gaussians] - points, axis=1)
    assert (distance <= 1.0).all() and np.isclose(distance, np.hypot(0.3, 0.3)).mean() > 0.5
    empty = seed_tracks(video, 1, np.zeros_like(region), uv, candidates, Still(), 50, 1.0)
    assert empty[0].shape == (4, 0, 2) and empty[1].shape == (0,)
