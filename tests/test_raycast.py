from __future__ import annotations

import time

import cv2
import numpy as np
import pytest
import trimesh

from arthoi_bench.render.raycast import (
    PinholeCamera,
    RenderPart,
    SceneRenderer,
    camera_rays,
    intrinsics_from_fov,
    look_at,
    subpixel_offsets,
)
from arthoi_bench.render.texture import ProceduralTexture

W, H = 80, 60


def _camera(width: int = W, height: int = H, fov_deg: float = 50.0) -> PinholeCamera:
    # Looks along world +y from 2 m away; camera x = world x, camera y = world -z.
    world2cam = look_at(eye=(0.0, -2.0, 0.5), target=(0.0, 0.0, 0.5))
    return PinholeCamera(intrinsics_from_fov(width, height, np.deg2rad(fov_deg)), world2cam, width, height)


def _grey(points: np.ndarray) -> np.ndarray:
    return np.full((len(points), 3), 0.8)


def _quad(half: float) -> trimesh.Trimesh:
    """Square of side 2*half in the local z = 0 plane (normal +z)."""
    v = np.array([[-half, -half, 0.0], [half, -half, 0.0], [half, half, 0.0], [-half, half, 0.0]])
    return trimesh.Trimesh(v, np.array([[0, 1, 2], [0, 2, 3]]), process=False)


def _in_camera(camera: PinholeCamera, cam_point: np.ndarray) -> np.ndarray:
    """part2world putting the local frame at camera-frame point, with axes aligned to the camera."""
    cam2part = np.eye(4)
    cam2part[:3, 3] = cam_point
    return camera.cam2world @ cam2part


def test_look_at_target_projects_to_principal_point_and_up_is_image_up():
    eye, target = np.array([1.3, -2.1, 1.4]), np.array([0.2, 0.3, 0.6])
    cam = PinholeCamera(intrinsics_from_fov(W, H, 1.0), look_at(eye, target), W, H)
    R = cam.world2cam[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(cam.center, eye, atol=1e-12)
    uv, z = cam.project(np.stack([target, target + (0.0, 0.0, 0.1)]))
    np.testing.assert_allclose(uv[0], [(W - 1) / 2, (H - 1) / 2], atol=1e-9)
    assert z[0] == pytest.approx(np.linalg.norm(target - eye))
    assert uv[1, 1] < uv[0, 1] - 1.0  # world up is image up (smaller v)
    assert uv[1, 0] == pytest.approx(uv[0, 0], abs=1e-9)  # no roll: up stays vertical
    # A point to the camera's right (x = forward × up) appears at larger u.
    right = np.cross(target - eye, (0.0, 0.0, 1.0))
    uv_r, _ = cam.project((target + 0.1 * right / np.linalg.norm(right))[None])
    assert uv_r[0, 0] > uv[0, 0] + 1.0
    with pytest.raises(ValueError):
        look_at((0, 0, 0), (0, 0, 1))


def test_intrinsics_from_fov_edges_at_half_pixel():
    K = intrinsics_from_fov(W, H, np.deg2rad(60.0))
    # A ray at fov/2 reaches the outer edge of the last pixel: u = W - 0.5 (pixel centres at integers).
    u = K[0, 0] * np.tan(np.deg2rad(30.0)) + K[0, 2]
    assert u == pytest.approx(W - 0.5)
    assert K[1, 2] == pytest.approx((H - 1) / 2)


def test_camera_rays_pass_through_integer_pixel_centres():
    cam = _camera()
    origins, dirs = camera_rays(cam)
    assert origins.shape == dirs.shape == (H * W, 3)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0, atol=1e-12)
    uv, z = cam.project(origins + 1.7 * dirs)
    assert np.all(z > 0)
    vv, uu = np.mgrid[0:H, 0:W]
    np.testing.assert_allclose(uv, np.stack([uu.ravel(), vv.ravel()], axis=1), atol=1e-9)
    # Supersampled: an (H*s, W*s) row-major grid at offsets (k + 0.5)/s - 0.5.
    s = 2
    np.testing.assert_allclose(subpixel_offsets(s), [-0.25, 0.25])
    _, dirs2 = camera_rays(cam, supersample=s)
    uv2, _ = cam.project(cam.center + dirs2)
    uv2 = uv2.reshape(H * s, W * s, 2)
    np.testing.assert_allclose(uv2[0, 0], [-0.25, -0.25], atol=1e-9)
    np.testing.assert_allclose(uv2[3, 4], [1.75, 1.25], atol=1e-9)  # pixel (1, 2), sub (1, 0)


@pytest.mark.parametrize("supersample", [1, 2, 3])
def test_tiny_box_hits_the_pixel_its_centre_projects_to(supersample):
    cam = _camera()
    f = cam.K[0, 0]
    u0, v0, z0 = 21, 37, 2.0
    # Box centre projects to (u0 + 0.15, v0 - 0.1): under the integer-centre convention only pixel (v0, u0)
    # sees it (an i + 0.5 convention would put the hit elsewhere or nowhere).
    uc, vc = u0 + 0.15, v0 - 0.1
    half_px = 0.3
    e = 2 * half_px * z0 / (f + half_px)  # front face at z0 - e/2 spans ±0.3 px around the centre
    centre_cam = np.array([(uc - cam.K[0, 2]) * z0 / f, (vc - cam.K[1, 2]) * z0 / f, z0])
    box = trimesh.creation.box(extents=(e, e, e))
    renderer = SceneRenderer([RenderPart(box, _grey, 7)], cam, supersample=supersample)
    out = renderer.render([_in_camera(cam, centre_cam)])
    # The hit pixel is the rounded projection of the (world) box centre.
    X = (_in_camera(cam, centre_cam) @ np.array([0, 0, 0, 1.0]))[:3]
    uv, _ = cam.project(X[None])
    assert tuple(np.round(uv[0]).astype(int)) == (u0, v0)
    assert np.argwhere(out.labels > 0).tolist() == [[v0, u0]]
    assert out.labels[v0, u0] == 7
    assert out.depth[v0, u0] == pytest.approx(z0 - e / 2, abs=1e-6)
    assert np.count_nonzero(out.depth) == 1


def test_plane_facing_camera_has_constant_depth():
    cam = _camera()
    d = 1.37
    renderer = SceneRenderer([RenderPart(_quad(5.0), _grey, 1)], cam, supersample=2)
    out = renderer.render([_in_camera(cam, np.array([0.0, 0.0, d]))])
    assert out.depth.dtype == np.float32 and out.depth.shape == (H, W)
    assert out.labels.dtype == np.uint8 and np.all(out.labels == 1)
    np.testing.assert_allclose(out.depth, d, rtol=1e-6)
    # Seen from behind (normal away from the camera) it is still hit and shaded (two-sided).
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    back = renderer.render([_in_camera(cam, np.array([0.0, 0.0, d])) @ flip])
    np.testing.assert_allclose(back.depth, d, rtol=1e-6)
    np.testing.assert_array_equal(back.rgb, out.rgb)


def test_tilted_plane_depth_is_camera_z_not_ray_length():
    cam = _camera()
    # World plane y = 0.5, seen by a camera at y = -2 looking along +y: camera z = 2.5 everywhere.
    plane = _quad(10.0)
    to_world = trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0))
    to_world[:3, 3] = (0.0, 0.5, 0.5)
    out = SceneRenderer([RenderPart(plane, _grey, 1)], cam, supersample=1).render([to_world])
    assert np.all(out.labels == 1)
    np.testing.assert_allclose(out.depth, 2.5, rtol=1e-6)


@pytest.mark.parametrize("order", [(0, 1), (1, 0)])
def test_nearer_box_occludes_farther(order):
    cam = _camera()
    near = RenderPart(trimesh.creation.box(extents=(0.4, 0.4, 0.2)), _grey, 2)
    far = RenderPart(trimesh.creation.box(extents=(4.0, 4.0, 0.2)), _grey, 1)
    poses = [_in_camera(cam, np.array([0.1, 0.0, 1.5])), _in_camera(cam, np.array([0.0, 0.0, 3.0]))]
    parts = [near, far]
    renderer = SceneRenderer([parts[i] for i in order], cam, supersample=2)
    out = renderer.render([poses[i] for i in order])
    uv, _ = cam.project((poses[0] @ np.array([0, 0, 0, 1.0]))[None, :3])
    u, v = np.round(uv[0]).astype(int)
    assert out.labels[v, u] == 2
    assert out.depth[v, u] == pytest.approx(1.4, abs=1e-5)
    assert out.labels[2, 2] == 1
    assert out.depth[2, 2] == pytest.approx(2.9, abs=1e-5)
    near_mask = out.labels == 2
    assert 0 < near_mask.sum() < out.labels.size
    assert np.all(out.depth[near_mask] < 1.41) and np.all(out.depth[out.labels == 1] > 2.89)


def test_translating_a_part_shifts_its_mask():
    cam = _camera(160, 120)
    f = cam.K[0, 0]
    z, half = 2.0, 0.3
    renderer = SceneRenderer([RenderPart(_quad(half), _grey, 1)], cam, supersample=1)
    base = trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0))  # quad normal → -y (camera)
    base[:3, 3] = (0.0, 0.0, 0.5)  # 2 m in front of the camera
    centroids = []
    dx = 0.0437  # world x = camera x
    for shift in (0.0, dx):
        pose = trimesh.transformations.translation_matrix((shift, 0.0, 0.0)) @ base
        mask = renderer.render([pose]).labels > 0
        vv, uu = np.nonzero(mask)
        centroids.append((uu.mean(), vv.mean()))
    du = centroids[1][0] - centroids[0][0]
    assert du == pytest.approx(f * dx / z, abs=0.5)
    assert centroids[1][1] == pytest.approx(centroids[0][1], abs=1e-9)


def _textured_quad_renders(shift_px: float, supersample: int = 2):
    cam = _camera(128, 96, fov_deg=40.0)
    z = 1.0
    tex = ProceduralTexture(seed=5, base_color=(0.55, 0.45, 0.4))
    renderer = SceneRenderer([RenderPart(_quad(1.0), tex, 1)], cam, supersample=supersample)
    dx = shift_px * z / cam.K[0, 0]
    a = renderer.render([_in_camera(cam, np.array([0.0, 0.0, z]))])
    b = renderer.render([_in_camera(cam, np.array([dx, 0.0, z]))])
    return a, b


def test_texture_moves_with_the_part():
    k = 6
    a, b = _textured_quad_renders(float(k))
    ga = a.rgb.astype(np.float64).mean(axis=2)
    gb = b.rgb.astype(np.float64).mean(axis=2)
    assert ga.std() > 10.0  # textured, not flat
    # Shifted by exactly k pixels: the images agree after undoing the shift ...
    same = np.corrcoef(ga[:, :-k].ravel(), gb[:, k:].ravel())[0, 1]
    assert same > 0.99
    assert np.abs(ga[:, :-k] - gb[:, k:]).max() <= 2.0
    # ... and not without it (the texture is not fixed in the image).
    assert np.corrcoef(ga.ravel(), gb.ravel())[0, 1] < 0.9


def test_lucas_kanade_tracks_the_texture_at_subpixel_accuracy():
    shift = 2.4
    a, b = _textured_quad_renders(shift)
    ga = cv2.cvtColor(a.rgb, cv2.COLOR_RGB2GRAY)
    gb = cv2.cvtColor(b.rgb, cv2.COLOR_RGB2GRAY)
    pts = cv2.goodFeaturesToTrack(ga, maxCorners=200, qualityLevel=0.01, minDistance=4)
    assert pts is not None and len(pts) >= 50
    new, status, _ = cv2.calcOpticalFlowPyrLK(ga, gb, pts, None, winSize=(15, 15), maxLevel=2)
    ok = status.ravel() == 1
    flow = (new - pts).reshape(-1, 2)[ok]
    assert ok.mean() > 0.9
    assert np.median(np.abs(flow[:, 0] - shift)) < 0.15
    assert np.median(np.abs(flow[:, 1])) < 0.15


def test_supersampling_keeps_depth_and_labels_of_the_pixel_centre():
    cam = _camera()
    parts = [
        RenderPart(trimesh.creation.icosphere(subdivisions=3, radius=0.35), _grey, 1),
        RenderPart(trimesh.creation.box(extents=(0.3, 0.3, 0.3)), _grey, 2),
    ]
    rot = trimesh.transformations.rotation_matrix(0.4, (0.3, 0.5, 0.8))
    poses = [_in_camera(cam, np.array([0.0, 0.0, 2.0])), _in_camera(cam, np.array([0.3, 0.1, 1.6])) @ rot]
    outs = [SceneRenderer(parts, cam, supersample=s).render(poses) for s in (1, 2, 3)]
    for out in outs[1:]:
        np.testing.assert_array_equal(out.labels, outs[0].labels)
        np.testing.assert_allclose(out.depth, outs[0].depth, atol=1e-6)
    # Anti-aliased edges: supersampled colour takes in-between values along the silhouette.
    bg = np.array([128, 128, 128])
    n_mixed = [np.count_nonzero(np.any(o.rgb != bg, axis=2) & (o.labels == 0)) for o in outs]
    assert n_mixed[0] == 0 and n_mixed[1] > 0
    # Threads do not change the result.
    single = SceneRenderer(parts, cam, supersample=2, num_threads=1).render(poses)
    np.testing.assert_array_equal(single.rgb, outs[1].rgb)


def test_shading_and_background():
    cam = _camera()
    renderer = SceneRenderer(
        [RenderPart(_quad(0.2), _grey, 3)], cam, supersample=1, ambient=0.35, background=(0.0, 0.2, 1.0)
    )
    # Light along the viewing axis, quad facing the camera: full Lambert term → albedo.
    pose = _in_camera(cam, np.array([0.0, 0.0, 2.0]))
    out = renderer.render([pose])
    np.testing.assert_array_equal(out.rgb[0, 0], [0, 51, 255])
    lit = SceneRenderer(
        [RenderPart(_quad(0.2), _grey, 3)], cam, supersample=1, light_dir=-cam.world2cam[2, :3]
    )
    v, u = (H - 1) // 2, (W - 1) // 2
    assert lit.render([pose]).rgb[v, u].tolist() == [204, 204, 204]
    # Tilted away from the light: darker, but not below ambient.
    tilt = pose @ trimesh.transformations.rotation_matrix(1.2, (0, 1, 0))
    dim = int(lit.render([tilt]).rgb[v, u, 0])
    assert round(204 * 0.35) <= dim < 204


def test_renderer_validates_inputs():
    cam = _camera()
    with pytest.raises(ValueError):
        SceneRenderer([RenderPart(_quad(0.2), _grey, 0)], cam)
    renderer = SceneRenderer([RenderPart(_quad(0.2), _grey, 1)], cam)
    with pytest.raises(ValueError):
        renderer.render([np.eye(4), np.eye(4)])
    with pytest.raises(ValueError):
        renderer.render([np.full((4, 4), np.nan)])


def test_part_behind_camera_is_not_rendered_and_part_around_camera_is():
    cam = _camera()
    renderer = SceneRenderer([RenderPart(trimesh.creation.box(extents=(0.5, 0.5, 0.5)), _grey, 1)], cam)
    behind = renderer.render([_in_camera(cam, np.array([0.0, 0.0, -2.0]))])
    assert not behind.labels.any()
    # Camera inside a large box: the box's inner faces are seen everywhere (no culling by the bound).
    room = SceneRenderer([RenderPart(trimesh.creation.box(extents=(4.0, 4.0, 4.0)), _grey, 1)], cam)
    inside = room.render([_in_camera(cam, np.zeros(3))])
    assert inside.labels.all()
    assert inside.depth.min() == pytest.approx(2.0, abs=1e-5)


def test_floor_reaching_behind_the_camera_matches_analytic_coverage():
    cam = _camera()  # eye at height 0.5, looking horizontally
    floor = RenderPart(_quad(3.0), _grey, 9)  # z = 0 plane, |x|, |y| <= 3 around the world origin
    out = SceneRenderer([floor], cam, supersample=2).render([np.eye(4)])
    origins, dirs = camera_rays(cam)
    with np.errstate(divide="ignore"):
        t = np.where(dirs[:, 2] < 0, -origins[:, 2] / dirs[:, 2], np.inf)
    hit_point = origins + np.where(np.isfinite(t), t, 0.0)[:, None] * dirs
    expected = np.isfinite(t) & np.all(np.abs(hit_point[:, :2]) <= 3.0, axis=1)
    np.testing.assert_array_equal(out.labels.ravel() == 9, expected)
    z_cam = (hit_point @ cam.world2cam[:3, :3].T + cam.world2cam[:3, 3])[:, 2]
    np.testing.assert_allclose(out.depth.ravel()[expected], z_cam[expected], rtol=1e-5)


def test_texture_is_deterministic_band_limited_and_fast_enough():
    pts = np.random.default_rng(0).uniform(-0.5, 0.5, (200_000, 3))
    tex = ProceduralTexture(seed=11, base_color=(0.5, 0.4, 0.3))
    t0 = time.perf_counter()
    c = tex(pts)
    elapsed = time.perf_counter() - t0
    assert elapsed < 5.0  # sanity only; the target is < 50 ms on 2 cores
    assert c.shape == (200_000, 3) and c.dtype == np.float32
    assert c.min() >= 0.0 and c.max() <= 1.0
    np.testing.assert_array_equal(
        ProceduralTexture(seed=11, base_color=(0.5, 0.4, 0.3))(pts[:1000]), c[:1000]
    )
    np.testing.assert_array_equal(
        ProceduralTexture(seed=np.random.default_rng(3))(pts[:100]),
        ProceduralTexture(seed=np.random.default_rng(3))(pts[:100]),
    )
    assert not np.allclose(ProceduralTexture(seed=12, base_color=(0.5, 0.4, 0.3))(pts[:1000]), c[:1000])
    # Mean near the base colour; luminance contrast of tens of percent; some hue variation.
    np.testing.assert_allclose(c.mean(axis=0), [0.5, 0.4, 0.3], atol=0.03)
    lum = c.mean(axis=1)
    assert 0.1 < lum.std() / lum.mean() < 0.5
    chroma = c - lum[:, None]
    assert chroma.std(axis=0).min() > 0.01
    lo, hi = tex.wavelength_range
    assert 0.015 <= lo < 0.02 and 0.06 < hi <= 0.12
    # Smooth: colours of points 1 mm apart differ little compared with the overall spread.
    step = tex(pts[:5000] + np.array([0.001, 0.0, 0.0])) - c[:5000]
    assert np.abs(step).mean() < 0.2 * c.std()
    with pytest.raises(ValueError):
        ProceduralTexture(base_color=(1.2, 0.0, 0.0))


def test_world_mesh_is_drawn_with_depth_labels_and_vertex_colours():
    from arthoi_bench.render.raycast import WorldMesh

    cam = _camera()  # at (0, -2, 0.5) looking along +y
    wall = RenderPart(_quad(2.0), _grey, 1)
    wall_pose = _in_camera(cam, np.array([0.0, 0.0, 3.0]))  # a wall 3 m in front
    # A red/green quad 1 m in front of the camera, in world coordinates (y = -1 plane), left half only.
    vertices = np.array([[-0.6, -1.0, 0.1], [0.0, -1.0, 0.1], [0.0, -1.0, 0.9], [-0.6, -1.0, 0.9]])
    colors = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    quad = WorldMesh(vertices, np.array([[0, 1, 2], [0, 2, 3]]), colors, label=7)
    renderer = SceneRenderer([wall], cam, supersample=1, ambient=1.0)
    out = renderer.render([wall_pose], world_meshes=[quad])
    plain = renderer.render([wall_pose])
    uv, _ = cam.project(np.array([[-0.3, -1.0, 0.5], [0.3, -1.0, 0.5]]))
    (u_in, v_in), (u_out, v_out) = np.round(uv).astype(int)
    assert out.labels[v_in, u_in] == 7 and out.labels[v_out, u_out] == 1
    assert out.depth[v_in, u_in] == pytest.approx(1.0, abs=1e-3)  # camera z of the y = -1 plane
    assert out.depth[v_out, u_out] == pytest.approx(plain.depth[v_out, u_out])
    # Barycentric colour: red at x = -0.6, green at x = 0; at x = -0.3 about half of each.
    red, green = out.rgb[v_in, u_in, :2].astype(int)
    assert abs(red - green) < 30 and red + green > 200
    # The rigid wall moved in front of the quad hides it.
    near = renderer.render([_in_camera(cam, np.array([0.0, 0.0, 0.5]))], world_meshes=[quad])
    assert near.labels[v_in, u_in] == 1
    with pytest.raises(ValueError, match="label"):
        renderer.render([wall_pose], world_meshes=[WorldMesh(vertices, quad.faces, colors, 0)])
