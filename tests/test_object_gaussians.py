import numpy as np

from arthoi_bench.geometry.rotations import quat_wxyz_to_matrix
from arthoi_bench.methods.arthoi.object_gaussians import gaussians_from_canonical, quat_from_normals
from arthoi_bench.testing import make_toy_sample


def test_quaternions_turn_z_onto_the_normals():
    rng = np.random.default_rng(0)
    normals = rng.normal(size=(50, 3))
    normals = np.concatenate(
        [normals / np.linalg.norm(normals, axis=1, keepdims=True), [[0, 0, 1.0], [0, 0, -1.0]]]
    )
    rotations = quat_wxyz_to_matrix(quat_from_normals(normals))
    np.testing.assert_allclose(rotations @ np.array([0, 0, 1.0]), normals, atol=1e-9)


def test_gaussians_follow_the_canonical_points():
    canonical = make_toy_sample().canonical_object
    cloud = gaussians_from_canonical(canonical)
    assert len(cloud) == len(canonical.points)
    np.testing.assert_allclose(cloud.means, canonical.points, atol=1e-6)
    # The toy panels are 6 × 6 grids with 0.19 m × 0.2 m spacing: the disc radius is that spacing.
    assert np.all((cloud.scales[:, 0] > 0.18) & (cloud.scales[:, 0] < 0.25))
    np.testing.assert_allclose(cloud.scales[:, 2], 0.1 * cloud.scales[:, 0])
    np.testing.assert_allclose(cloud.colors, 128 / 255)
    sub = gaussians_from_canonical(canonical, max_gaussians=10, rng=np.random.default_rng(1))
    assert len(sub) == 10 and np.all(np.diff(sub.point_index) > 0)
