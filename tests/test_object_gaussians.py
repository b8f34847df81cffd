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


def test_pixel_gaussians_lie_on_the_surface_with_the_pixel_colours() -> None:
    from arthoi_bench.api import CanonicalObject
    from arthoi_bench.geometry.camera import project_points
    from arthoi_bench.methods.arthoi.object_gaussians import concatenate_clouds, pixel_gaussians

    width, height, focal = 20, 16, 30.0
    K = np.array([[focal, 0, (width - 1) / 2], [0, focal, (height - 1) / 2], [0, 0, 1]])
    world2cam = np.eye(4)  # camera at the origin looking along +z
    gx, gy = np.meshgrid(np.linspace(-0.6, 0.6, 41), np.linspace(-0.5, 0.5, 31))
    points = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, 2.0)])  # the plane z = 2 m
    canonical = CanonicalObject(
        vertices=points[:3], faces=np.array([[0, 1, 2]]), vertex_colors=np.zeros((3, 3), np.uint8),
        points=points, point_colors=np.zeros((len(points), 3), np.uint8),
        point_normals=np.tile([0.0, 0.0, -1.0], (len(points), 1)),
    )  # fmt: skip
    depth = np.full((height, width), 2.0)
    depth[:, :3] = 0.0  # no surface there
    image = np.random.default_rng(1).integers(0, 256, (height, width, 3), dtype=np.uint8)
    mask = np.ones((height, width), dtype=bool)
    mask[0] = False  # an occluder over the first row
    cloud = pixel_gaussians(canonical, depth, image, mask, K, world2cam)
    assert len(cloud) == (height - 1) * (width - 3)
    np.testing.assert_allclose(cloud.means[:, 2], 2.0)
    uv, _ = project_points(cloud.means, K, world2cam)
    cols, rows = np.rint(uv[:, 0]).astype(int), np.rint(uv[:, 1]).astype(int)
    np.testing.assert_allclose(uv, np.column_stack([cols, rows]), atol=1e-9)  # pixel centres
    np.testing.assert_allclose(cloud.colors, image[rows, cols] / 255.0)
    np.testing.assert_allclose(cloud.scales[:, 0], 0.6 * 2.0 / focal)  # 0.6 pixel footprints
    distances = np.linalg.norm(cloud.means[:, None] - points[None], axis=-1)
    np.testing.assert_allclose(distances[np.arange(len(cloud)), cloud.point_index], distances.min(axis=1))
    both = concatenate_clouds(cloud, cloud)
    assert len(both) == 2 * len(cloud) and both.point_index.shape == (2 * len(cloud),)


def test_pixel_stride_caps_the_gaussian_count() -> None:
    from arthoi_bench.methods.arthoi.method import pixel_stride

    assert pixel_stride(4409, 4000) == 2 and pixel_stride(3999, 4000) == 1
    assert pixel_stride(9203, 4000) == 2 and pixel_stride(16001, 4000) == 3
    assert pixel_stride(10**6, 0) == 1  # no cap
    for n in (1, 4001, 9203, 123456):
        s = pixel_stride(n, 4000)
        assert n / s**2 <= 4000 and (s == 1 or n / (s - 1) ** 2 > 4000)
