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


def test_appearance_fit_recovers_colours_of_a_render():
    import torch

    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud, fit_appearance
    from arthoi_bench.render.gaussians import rasterize

    rng = np.random.default_rng(0)
    n = 150
    grid = np.stack(np.meshgrid(np.linspace(-0.3, 0.3, 15), np.linspace(-0.2, 0.2, 10)), -1).reshape(-1, 2)
    means = np.column_stack([grid, np.full(n, 2.0)])  # a plane facing the camera 2 m away
    truth = GaussianCloud(
        means=means, quats=np.tile([1.0, 0, 0, 0], (n, 1)), scales=np.tile([0.016, 0.016, 0.002], (n, 1)),
        opacities=np.full(n, 0.95), colors=rng.uniform(0.1, 0.9, (n, 3)), point_index=np.arange(n),
    )  # fmt: skip
    K = np.array([[60.0, 0, 31.5], [0, 60.0, 23.5], [0, 0, 1]])
    world2cam = np.eye(4)
    out = rasterize(*(torch.as_tensor(a, dtype=torch.float32) for a in (means, truth.quats, truth.scales,
                      truth.opacities, truth.colors, world2cam, K)), 64, 48, backend="torch")  # fmt: skip
    image = (out.rgb.numpy() * 255).round().astype(np.uint8)
    mask = out.alpha.numpy() > 0.5
    start = GaussianCloud(
        means, truth.quats, truth.scales, np.full(n, 0.5), np.full((n, 3), 0.5), truth.point_index
    )
    fitted, losses = fit_appearance(start, image, mask, K, world2cam, iterations=100, backend="torch")
    assert losses[-1] < 0.1 * losses[0]
    visible = np.abs(means[:, 0]) < 0.25  # interior Gaussians (edge ones are partly cut by the image)
    assert np.abs(fitted.colors[visible] - truth.colors[visible]).mean() < 0.06
