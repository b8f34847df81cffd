"""Mesh ray casting (Embree) for synthetic datasets: RGB, depth and part labels.

Conventions (project-wide, see ``docs/conventions.md``):

- World frame right-handed, z-up, metres. Camera frame OpenCV: x right, y down, z forward.
- ``world2cam`` (4, 4) maps homogeneous world points to camera coordinates; ``K`` (3, 3) in pixels.
- **Pixel centres are at integer image coordinates**: pixel (row ``v``, column ``u``) is centred at
  image point ``(u, v)``, the convention of OpenCV's point APIs (``cv2.calcOpticalFlowPyrLK``,
  ``cv2.projectPoints``). The ray of pixel (v, u) passes exactly through ``(u, v)``; the image
  centre is ``((W - 1) / 2, (H - 1) / 2)``.
- Depth is the camera-frame z of the surface (not the ray length), metres; 0 where no surface.

Design: one Embree BVH per part is built once, on the part's *canonical* mesh. Each frame the camera
rays are transformed into every part's local frame (with the inverse of ``part2world``) instead of
moving the geometry, so nothing is rebuilt per frame. Rays are culled per part by the image-space
bounding rectangle of the part's projected bounding box, and each part is queried with the current
nearest distance as the ray's far limit, so hidden surfaces are cut off early. The local ray
directions are *not* renormalised, so the ray parameter ``t`` is the same in world and local frames
(this also holds when ``part2world`` contains a scale).

Deforming geometry (a body mesh) cannot be moved by transforming rays: :class:`WorldMesh` gives a mesh
in world coordinates for one frame; :meth:`SceneRenderer.render` builds one BVH for it per call (about
45 ms for a 27k-triangle body, mostly Embree copying the triangles in) and shades it with per-vertex
colours interpolated at the hit.

We call ``embreex`` (the Embree binding that ``trimesh.ray.ray_pyembree.RayMeshIntersector`` wraps)
directly, because its ``run`` returns the hit distance and accepts per-ray far limits, and because
it releases the GIL so ray batches can run on two threads; ``trimesh`` builds the meshes.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import trimesh
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from arthoi_bench.geometry.camera import project_points

__all__ = [
    "PinholeCamera",
    "RenderOutput",
    "RenderPart",
    "SceneRenderer",
    "WorldMesh",
    "camera_rays",
    "intrinsics_from_fov",
    "look_at",
    "subpixel_offsets",
]

_FAR = np.float32(1e30)  # "no hit yet" ray limit (Embree accepts any finite float)
_MIN_RAYS_PER_THREAD = 8192
_NEAR = 1e-4  # metres; surfaces closer to the camera plane than this are not rendered
# Edges of a box whose corner k is (x[k >> 2 & 1], y[k >> 1 & 1], z[k & 1]): pairs differing in one bit.
_BOX_EDGES = np.array([(k, k | bit) for bit in (1, 2, 4) for k in range(8) if not k & bit])


# --------------------------------------------------------------------------------------------------
# Camera
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """A pinhole camera with OpenCV axes and integer pixel centres.

    Attributes:
        K: (3, 3) float intrinsics in pixels; a world point projects to continuous image
            coordinates ``(u, v)`` whose integer values are pixel centres.
        world2cam: (4, 4) float rigid transform, world → camera (OpenCV axes).
        width: Image width W in pixels (number of columns).
        height: Image height H in pixels (number of rows).
    """

    K: np.ndarray
    world2cam: np.ndarray
    width: int
    height: int

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64)
        w2c = np.array(self.world2cam, dtype=np.float64)
        if K.shape != (3, 3) or w2c.shape != (4, 4):
            raise ValueError(f"K must be (3, 3) and world2cam (4, 4), got {K.shape} and {w2c.shape}")
        if not (np.all(np.isfinite(K)) and np.all(np.isfinite(w2c))):
            raise ValueError("camera matrices must be finite")
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"image size must be positive, got {self.width}x{self.height}")
        K.setflags(write=False)
        w2c.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "world2cam", w2c)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @property
    def cam2world(self) -> np.ndarray:
        """(4, 4) camera → world transform."""
        return np.linalg.inv(self.world2cam)

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world coordinates, metres."""
        R = self.world2cam[:3, :3]
        return -np.linalg.solve(R, self.world2cam[:3, 3])

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points to the image.

        Args:
            points: (N, 3) world points, metres.

        Returns:
            ``(uv, z)``: (N, 2) continuous image coordinates (u = column, v = row; integers are
            pixel centres) and (N,) camera-frame depth z in metres.
        """
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        with np.errstate(divide="ignore", invalid="ignore"):  # points on the camera plane give inf
            return project_points(pts, self.K, self.world2cam)


def look_at(
    eye: np.ndarray | Sequence[float],
    target: np.ndarray | Sequence[float],
    up: np.ndarray | Sequence[float] = (0.0, 0.0, 1.0),
) -> np.ndarray:
    """World→camera extrinsics of a camera at ``eye`` looking at ``target`` (OpenCV axes).

    The camera z axis points from ``eye`` to ``target``; the camera y axis (image down) is the
    component of ``-up`` orthogonal to the viewing direction, so world ``up`` appears as image up
    (decreasing v); x = y × z points to the image right.

    Args:
        eye: (3,) camera centre in world, metres.
        target: (3,) world point that projects to the principal point.
        up: (3,) world up direction (default +z).

    Returns:
        (4, 4) float64 ``world2cam``.

    Raises:
        ValueError: if ``eye == target`` or the viewing direction is parallel to ``up``.
    """
    eye = np.asarray(eye, dtype=np.float64).reshape(3)
    target = np.asarray(target, dtype=np.float64).reshape(3)
    up = np.asarray(up, dtype=np.float64).reshape(3)
    forward = target - eye
    norm = np.linalg.norm(forward)
    if norm < 1e-12:
        raise ValueError("look_at: eye and target coincide")
    z = forward / norm
    x = np.cross(z, up)
    nx = np.linalg.norm(x)
    if nx < 1e-9 * max(np.linalg.norm(up), 1e-300):
        raise ValueError("look_at: viewing direction is parallel to up")
    x /= nx
    y = np.cross(z, x)
    world2cam = np.eye(4)
    world2cam[:3, :3] = np.stack([x, y, z])
    world2cam[:3, 3] = -world2cam[:3, :3] @ eye
    return world2cam


def intrinsics_from_fov(width: int, height: int, fov_x_rad: float) -> np.ndarray:
    """Intrinsics with square pixels and the principal point at the image centre.

    ``fx = fy = W / (2 tan(fov_x / 2))``; the principal point is ``((W - 1) / 2, (H - 1) / 2)``,
    the image centre under the integer-pixel-centre convention.

    Args:
        width: Image width W, pixels.
        height: Image height H, pixels.
        fov_x_rad: Horizontal field of view, radians, in (0, pi).

    Returns:
        (3, 3) float64 K.
    """
    if not 0.0 < fov_x_rad < math.pi:
        raise ValueError(f"fov_x_rad must be in (0, pi), got {fov_x_rad}")
    f = width / (2.0 * math.tan(0.5 * fov_x_rad))
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def subpixel_offsets(supersample: int) -> np.ndarray:
    """Sub-pixel sample offsets ``(k + 0.5) / s - 0.5`` for ``k = 0 .. s-1``.

    Args:
        supersample: Samples per pixel along each axis, s >= 1.

    Returns:
        (s,) float64 offsets in pixels, centred on 0 (s = 1 gives ``[0.0]``).
    """
    s = int(supersample)
    if s < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    return (np.arange(s) + 0.5) / s - 0.5


def _sample_grid(width: int, height: int, supersample: int) -> tuple[np.ndarray, np.ndarray]:
    """Image coordinates of the (H·s, W·s) sub-pixel grid, flattened row-major: (u, v), each (N,)."""
    off = subpixel_offsets(supersample)
    u = (np.arange(width)[:, None] + off[None, :]).reshape(-1)  # (W*s,)
    v = (np.arange(height)[:, None] + off[None, :]).reshape(-1)  # (H*s,)
    uu, vv = np.meshgrid(u, v)  # (H*s, W*s)
    return uu.reshape(-1), vv.reshape(-1)


def _directions_through(camera: PinholeCamera, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit world directions of rays through image points, and their camera-frame z components."""
    pix = np.stack([u, v, np.ones_like(u)], axis=1)
    d_cam = np.linalg.solve(camera.K, pix.T).T
    d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
    d_world = d_cam @ camera.world2cam[:3, :3]  # R^T d for each row
    return d_world, d_cam[:, 2]


def camera_rays(camera: PinholeCamera, supersample: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """One world-frame ray per (sub-)pixel.

    The rays form an (H·s, W·s) grid flattened row-major: ray ``r * (W*s) + c`` goes through image
    point ``(u, v) = (c // s + o[c % s], r // s + o[r % s])`` with ``o = subpixel_offsets(s)``, i.e.
    sub-row ``j`` and sub-column ``i`` of pixel (v, u) are at ``r = v*s + j``, ``c = u*s + i``.
    With ``s = 1`` ray ``v * W + u`` passes exactly through the pixel centre (u, v).

    Args:
        camera: The camera.
        supersample: Samples per pixel along each axis, s >= 1.

    Returns:
        ``(origins, directions)``: (N, 3) float64 world ray origins (all the camera centre) and
        (N, 3) float64 unit world directions, N = H·s·W·s.
    """
    u, v = _sample_grid(camera.width, camera.height, supersample)
    directions, _ = _directions_through(camera, u, v)
    origins = np.tile(camera.center, (directions.shape[0], 1))
    return origins, directions


# --------------------------------------------------------------------------------------------------
# Renderer
# --------------------------------------------------------------------------------------------------


@dataclass
class RenderPart:
    """A rigid part to render.

    Attributes:
        mesh: Triangle mesh in the part's canonical (local) frame, metres.
        texture: Callable mapping (N, 3) local points (metres) to (N, 3) RGB in [0, 1], e.g. a
            :class:`arthoi_bench.render.texture.ProceduralTexture`.
        label: Part label written to the label image, 1..255 (0 is background).
    """

    mesh: trimesh.Trimesh
    texture: Callable[[np.ndarray], np.ndarray]
    label: int


@dataclass(frozen=True, eq=False)
class WorldMesh:
    """A triangle mesh in world coordinates for one frame (e.g. a posed body), drawn with the rigid parts.

    Attributes:
        vertices: (V, 3) float world positions, metres.
        faces: (F, 3) int vertex indices.
        vertex_colors: (V, 3) float RGB in [0, 1], interpolated barycentrically at each hit.
        label: label written to the label image, 1..255.
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_colors: np.ndarray
    label: int


@dataclass(frozen=True)
class RenderOutput:
    """One rendered frame.

    Attributes:
        rgb: (H, W, 3) uint8, shaded colour averaged over the s×s sub-pixel samples.
        depth: (H, W) float32 camera-frame z of the surface seen through the pixel centre, metres;
            0 where the centre ray hits nothing.
        labels: (H, W) uint8 label of the part hit by the pixel-centre ray; 0 for background.
    """

    rgb: np.ndarray
    depth: np.ndarray
    labels: np.ndarray


@dataclass
class _PartGeometry:
    scene: rtcore_scene.EmbreeScene
    offset: np.ndarray  # (3,) float64: local BVH coordinates = local coordinates - offset
    corners: np.ndarray  # (8, 3) float64 local bounding-box corners
    face_normals: np.ndarray  # (F, 3) float64 unit normals, local frame
    texture: Callable[[np.ndarray], np.ndarray]
    label: int


_POOL: tuple[int, ThreadPoolExecutor] | None = None  # (owner pid, pool)


def _pool() -> ThreadPoolExecutor:
    """Shared worker threads for ray batches, re-created in a forked child (threads do not survive fork)."""
    global _POOL
    if _POOL is None or _POOL[0] != os.getpid():
        _POOL = (os.getpid(), ThreadPoolExecutor(max_workers=max(1, min(4, os.cpu_count() or 1))))
    return _POOL[1]


@dataclass
class _FrameHits:
    t: np.ndarray  # (R,) float32 ray parameter of the nearest hit (_FAR if none)
    part: np.ndarray  # (R,) int16 part index, -1 if none
    prim: np.ndarray  # (R,) int32 face index in that part
    uv: np.ndarray | None = None  # (R, 2) float32 barycentric (u, v) of world-mesh hits
    linear_inv: list[np.ndarray] = field(default_factory=list)  # per part (3, 3) world→local linear
    origin_local: list[np.ndarray] = field(default_factory=list)  # per part (3,) camera centre, local


class SceneRenderer:
    """Ray-casting renderer for a fixed camera and a set of rigid, textured parts.

    Colour: Lambert shading with a two-sided term ``|n · l|`` (face normals, transformed to world
    with the inverse transpose of ``part2world``) and one directional light plus ambient:
    ``rgb = texture(x_local) * (ambient + (1 - ambient) |n · l|)``; background pixels get
    ``background``. Each pixel averages s×s sub-pixel samples at offsets ``(k + 0.5)/s - 0.5``.

    Depth and labels are *point samples at the pixel centre*, never averaged: for odd s the centre
    sub-sample is used; for even s (no sub-sample at the centre) one extra ray per pixel is shot
    exactly through the pixel centre (+25 % rays for s = 2). So depth and labels are identical for
    every s and equal what ``supersample=1`` gives, and the depth at pixel (v, u) is the surface on
    the ray through image point (u, v).

    The renderer keeps no per-frame state; ``render`` is safe to call repeatedly.
    """

    def __init__(
        self,
        parts: Sequence[RenderPart],
        camera: PinholeCamera,
        supersample: int = 2,
        ambient: float = 0.35,
        light_dir: np.ndarray | Sequence[float] | None = None,
        background: np.ndarray | Sequence[float] = (0.5, 0.5, 0.5),
        num_threads: int | None = None,
    ) -> None:
        """Build one BVH per part (canonical pose) and the camera's rays.

        Args:
            parts: Parts to render; the order defines the order of ``part2world`` in :meth:`render`.
            camera: Fixed camera.
            supersample: Colour samples per pixel along each axis, s >= 1.
            ambient: Ambient fraction in [0, 1] of the shading.
            light_dir: (3,) world direction towards the light (the sign is irrelevant with two-sided
                shading). Default: a headlight from slightly above and left of the camera,
                camera-frame direction (-0.3, -0.6, -1) normalised.
            background: (3,) RGB in [0, 1] for pixels without a hit.
            num_threads: Threads for ray queries (default ``min(2, cpu_count)``); 1 = no threads.
        """
        if len(parts) == 0:
            raise ValueError("SceneRenderer needs at least one part")
        if not 0.0 <= ambient <= 1.0:
            raise ValueError(f"ambient must be in [0, 1], got {ambient}")
        self.camera = camera
        self.supersample = int(supersample)
        self.ambient = float(ambient)
        self.background = np.asarray(background, dtype=np.float32).reshape(3)
        self.num_threads = max(
            1, int(num_threads if num_threads is not None else min(2, os.cpu_count() or 1))
        )

        R = camera.world2cam[:3, :3]
        if light_dir is None:
            toward_light_cam = np.array([-0.3, -0.6, -1.0])
            light = R.T @ toward_light_cam
        else:
            light = np.asarray(light_dir, dtype=np.float64).reshape(3)
        if np.linalg.norm(light) < 1e-12:
            raise ValueError("light_dir must be non-zero")
        self.light_dir = light / np.linalg.norm(light)

        self._parts = [self._build_part(p) for p in parts]
        self._label_lut = np.zeros(len(parts) + 1, dtype=np.uint8)
        self._label_lut[1:] = [p.label for p in self._parts]

        # Ray set: the (H*s, W*s) colour samples, then (for even s) one centre ray per pixel.
        W, H, s = camera.width, camera.height, self.supersample
        u, v = _sample_grid(W, H, s)
        self._n_color = u.shape[0]
        if s % 2 == 1:
            rows = np.arange(H)[:, None] * s + s // 2
            cols = np.arange(W)[None, :] * s + s // 2
            self._centre_index = (rows * (W * s) + cols).reshape(-1)
        else:
            uc, vc = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
            u = np.concatenate([u, uc.reshape(-1)])
            v = np.concatenate([v, vc.reshape(-1)])
            self._centre_index = self._n_color + np.arange(H * W)
        dirs, zfac = _directions_through(camera, u, v)
        self._dirs = np.ascontiguousarray(dirs, dtype=np.float32)  # (R, 3) unit, world
        self._zfac = zfac.astype(np.float32)  # (R,) camera z per unit ray length
        # Ray grids for culling: (first ray index, rows, cols, samples per pixel).
        self._grids = [(0, H * s, W * s, s)]
        if s % 2 == 0:
            self._grids.append((self._n_color, H, W, 1))
        self._center = camera.center

    @staticmethod
    def _build_part(part: RenderPart) -> _PartGeometry:
        mesh = part.mesh
        if len(mesh.faces) == 0:
            raise ValueError("RenderPart.mesh has no faces")
        label = int(part.label)
        if not 1 <= label <= 255:
            raise ValueError(f"part label must be in 1..255, got {part.label}")
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        offset = 0.5 * (lo + hi)  # centre the BVH near 0 for float32 precision
        scene = rtcore_scene.EmbreeScene()
        TriangleMesh(
            scene=scene,
            vertices=np.ascontiguousarray(vertices - offset, dtype=np.float32),
            indices=np.ascontiguousarray(mesh.faces, dtype=np.int32),
        )
        corners = np.array(
            [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
        )
        # Face normals from the triangles as given (trimesh may zero those of degenerate faces).
        tri = vertices[np.asarray(mesh.faces)]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        normals = np.where(length > 0.0, normals / np.where(length > 0.0, length, 1.0), [0.0, 0.0, 1.0])
        return _PartGeometry(scene, offset, corners, normals, part.texture, label)

    # ---------------------------------------------------------------------------------------------

    def _image_rect(self, part2world: np.ndarray, corners: np.ndarray) -> tuple[float, ...] | None:
        """Image rectangle (umin, umax, vmin, vmax) that contains every visible point of a part.

        It bounds the projection of the part's bounding box (``corners`` (8, 3), local frame) clipped to
        camera z >= ``_NEAR``, plus a one-pixel margin; None if the box is entirely behind that plane.
        """
        box2cam = self.camera.world2cam @ part2world
        cam = corners @ box2cam[:3, :3].T + box2cam[:3, 3]  # (8, 3) camera frame
        front = cam[:, 2] >= _NEAR
        if not front.any():
            return None
        if not front.all():
            # Box straddles the near plane: bound the visible polytope box ∩ {z >= near}, whose vertices
            # are the corners in front plus the crossings of the box edges with the plane.
            i, j = _BOX_EDGES[:, 0], _BOX_EDGES[:, 1]
            crossing = front[i] != front[j]
            a, b = cam[i[crossing]], cam[j[crossing]]
            w = (_NEAR - a[:, 2]) / (b[:, 2] - a[:, 2])
            cam = np.concatenate([cam[front], a + w[:, None] * (b - a)])
        pix = cam @ self.camera.K.T
        uv = pix[:, :2] / pix[:, 2:3]
        margin = 1.0  # pixels; covers float32 round-off of the rays
        umin, vmin = uv.min(axis=0) - margin
        umax, vmax = uv.max(axis=0) + margin
        return float(umin), float(umax), float(vmin), float(vmax)

    def _grid_candidates(self, rect: tuple[float, ...]) -> np.ndarray:
        """Indices of the rays whose image points lie inside ``rect`` (umin, umax, vmin, vmax)."""
        umin, umax, vmin, vmax = rect
        chunks = []
        for first, rows, cols, g in self._grids:
            # Sample c of a grid with g samples per pixel sits at image coordinate (c + 0.5) / g - 0.5.
            c0 = max(0, math.ceil(g * (umin + 0.5) - 0.5))
            c1 = min(cols - 1, math.floor(g * (umax + 0.5) - 0.5))
            r0 = max(0, math.ceil(g * (vmin + 0.5) - 0.5))
            r1 = min(rows - 1, math.floor(g * (vmax + 0.5) - 0.5))
            if c0 > c1 or r0 > r1:
                continue
            r = np.arange(r0, r1 + 1)[:, None] * cols + first
            chunks.append((r + np.arange(c0, c1 + 1)[None, :]).reshape(-1))
        if not chunks:
            return np.zeros(0, dtype=np.int64)
        return np.concatenate(chunks)

    def _query(
        self,
        scene: rtcore_scene.EmbreeScene,
        origin: np.ndarray,
        dirs: np.ndarray,
        tmax: np.ndarray,
        keys: tuple[str, ...] = ("tfar", "primID"),
    ) -> tuple[np.ndarray, ...]:
        """Nearest hits closer than ``tmax``: Embree's arrays named ``keys``.

        The default gives ((n,) float32 t, (n,) int32 face or -1); ``"u"``, ``"v"`` are the barycentric
        coordinates of the hit.
        """
        n = dirs.shape[0]
        origins = np.empty((n, 3), dtype=np.float32)
        origins[:] = origin.astype(np.float32)

        def run(a: int, b: int) -> dict[str, np.ndarray]:
            return scene.run(origins[a:b], dirs[a:b], dists=tmax[a:b], output=1)

        chunks = min(self.num_threads, max(1, n // _MIN_RAYS_PER_THREAD))
        if chunks <= 1:
            res = run(0, n)
            return tuple(res[key] for key in keys)
        bounds = np.linspace(0, n, chunks + 1).astype(int)
        futures = [_pool().submit(run, int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        results = [f.result() for f in futures]
        return tuple(np.concatenate([r[key] for r in results]) for key in keys)

    def _cast(self, transforms: list[np.ndarray]) -> _FrameHits:
        """Nearest hit of every ray over all parts."""
        n_rays = self._dirs.shape[0]
        hits = _FrameHits(
            t=np.full(n_rays, _FAR, dtype=np.float32),
            part=np.full(n_rays, -1, dtype=np.int16),
            prim=np.full(n_rays, -1, dtype=np.int32),
        )
        for part2world in transforms:
            inv = np.linalg.inv(part2world)
            hits.linear_inv.append(inv[:3, :3])
            hits.origin_local.append(inv[:3, :3] @ self._center + inv[:3, 3])
        # Nearest parts first, so that farther parts are queried with tight ray limits.
        distance = [
            np.linalg.norm(T[:3, :3] @ g.offset + T[:3, 3] - self._center)
            for g, T in zip(self._parts, transforms, strict=True)
        ]
        for index in np.argsort(distance, kind="stable"):
            geom = self._parts[index]
            rect = self._image_rect(transforms[index], geom.corners)
            if rect is None:
                continue
            cand = self._grid_candidates(rect)
            if cand.size == 0:
                continue
            linear_t = hits.linear_inv[index].T.astype(np.float32)
            dirs_local = np.take(self._dirs, cand, axis=0) @ linear_t
            origin = hits.origin_local[index] - geom.offset
            t, prim = self._query(geom.scene, origin, dirs_local, np.take(hits.t, cand))
            hit = np.flatnonzero(prim >= 0)  # Embree only reports hits closer than tmax
            idx = cand[hit]
            hits.t[idx] = t[hit]
            hits.part[idx] = index
            hits.prim[idx] = prim[hit]
        return hits

    def _cast_world(self, hits: _FrameHits, meshes: Sequence[WorldMesh]) -> list[np.ndarray]:
        """Intersect world meshes after the parts (mesh i gets part index ``len(parts) + i``).

        Returns:
            Per mesh, its (F, 3) float64 unit world face normals.
        """
        normals = []
        hits.uv = np.zeros((len(hits.t), 2), np.float32)
        for i, mesh in enumerate(meshes):
            vertices = np.asarray(mesh.vertices, np.float64)
            faces = np.asarray(mesh.faces)
            colors = np.asarray(mesh.vertex_colors)
            if vertices.ndim != 2 or vertices.shape[1] != 3 or not np.all(np.isfinite(vertices)):
                raise ValueError(f"WorldMesh {i}: vertices must be finite (V, 3), got {vertices.shape}")
            if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0 or faces.min() < 0:
                raise ValueError(f"WorldMesh {i}: faces must be a non-empty (F, 3) index array")
            if faces.max() >= len(vertices) or colors.shape != vertices.shape:
                raise ValueError(f"WorldMesh {i}: faces index past the vertices or colours are not (V, 3)")
            if not 1 <= int(mesh.label) <= 255:
                raise ValueError(f"WorldMesh {i}: label must be in 1..255, got {mesh.label}")
            tri = vertices[faces]
            normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            normals.append(normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300))
            lo, hi = vertices.min(axis=0), vertices.max(axis=0)
            corners = np.array(
                [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
            )
            rect = self._image_rect(np.eye(4), corners)
            if rect is None:
                continue
            cand = self._grid_candidates(rect)
            if cand.size == 0:
                continue
            offset = 0.5 * (lo + hi)  # centre the BVH near 0 for float32 precision
            scene = rtcore_scene.EmbreeScene()
            TriangleMesh(
                scene=scene,
                vertices=np.ascontiguousarray(vertices - offset, np.float32),
                indices=np.ascontiguousarray(faces, np.int32),
            )
            dirs = np.take(self._dirs, cand, axis=0)
            t, prim, u, v = self._query(
                scene, self._center - offset, dirs, np.take(hits.t, cand), ("tfar", "primID", "u", "v")
            )
            hit = np.flatnonzero(prim >= 0)
            idx = cand[hit]
            hits.t[idx] = t[hit]
            hits.part[idx] = len(self._parts) + i
            hits.prim[idx] = prim[hit]
            hits.uv[idx, 0], hits.uv[idx, 1] = u[hit], v[hit]
        return normals

    def render(
        self, part2world: Sequence[np.ndarray], world_meshes: Sequence[WorldMesh] = ()
    ) -> RenderOutput:
        """Render one frame.

        Args:
            part2world: One (4, 4) transform per part (same order as ``parts``), mapping the part's
                canonical (local) coordinates to world. Rigid transforms are expected; affine ones
                are handled too (normals use the inverse transpose).
            world_meshes: meshes given in world coordinates for this frame (e.g. a posed body); each
                gets its own BVH, its label and per-vertex colours with the same Lambert shading.

        Returns:
            The frame's RGB, depth and labels (see :class:`RenderOutput`).
        """
        if len(part2world) != len(self._parts):
            raise ValueError(f"expected {len(self._parts)} part transforms, got {len(part2world)}")
        transforms = []
        for T in part2world:
            A = np.asarray(T, dtype=np.float64)
            if A.shape != (4, 4) or not np.all(np.isfinite(A)):
                raise ValueError("each part2world must be a finite (4, 4) matrix")
            transforms.append(A)
        hits = self._cast(transforms)
        world_normals = self._cast_world(hits, world_meshes) if world_meshes else []

        # Colour samples: texture at the local hit point times per-face Lambert shading.
        n_color = self._n_color
        colour = np.empty((n_color, 3), dtype=np.float32)
        colour[:] = self.background
        part_c = hits.part[:n_color]
        for index, geom in enumerate(self._parts):
            sel = np.flatnonzero(part_c == index)
            if sel.size == 0:
                continue
            linear = hits.linear_inv[index]
            dirs_local = np.take(self._dirs, sel, axis=0) @ linear.T.astype(np.float32)
            dirs_local *= np.take(hits.t, sel)[:, None]
            dirs_local += hits.origin_local[index].astype(np.float32)  # now: local hit points
            albedo = np.asarray(geom.texture(dirs_local), dtype=np.float32).reshape(-1, 3)
            normals = geom.face_normals @ linear  # (F, 3) world normals (inverse transpose, row form)
            normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
            shade = (self.ambient + (1.0 - self.ambient) * np.abs(normals @ self.light_dir)).astype(
                np.float32
            )
            albedo *= np.take(shade, np.take(hits.prim, sel))[:, None]
            colour[sel] = albedo
        for i, (mesh, normals) in enumerate(zip(world_meshes, world_normals, strict=True)):
            sel = np.flatnonzero(part_c == len(self._parts) + i)
            if sel.size == 0:
                continue
            prim = np.take(hits.prim, sel)
            corner = np.asarray(mesh.faces)[prim]  # (n, 3) vertex indices of the hit faces
            u, v = hits.uv[sel, :1], hits.uv[sel, 1:]
            vertex_colors = np.asarray(mesh.vertex_colors, np.float32)
            albedo = (1 - u - v) * vertex_colors[corner[:, 0]] + u * vertex_colors[corner[:, 1]]
            albedo += v * vertex_colors[corner[:, 2]]
            shade = self.ambient + (1.0 - self.ambient) * np.abs(normals[prim] @ self.light_dir)
            colour[sel] = albedo * shade[:, None].astype(np.float32)
        W, H, s = self.camera.width, self.camera.height, self.supersample
        if s > 1:
            blocks = colour.reshape(H, s, W, s, 3)
            total = blocks[:, 0, :, 0].copy()
            for j in range(s):
                for i in range(s):
                    if i or j:
                        total += blocks[:, j, :, i]
            colour = total
            colour *= np.float32(255.0 / (s * s))
        else:
            colour = colour.reshape(H, W, 3) * np.float32(255.0)
        colour += np.float32(0.5)
        np.clip(colour, 0.0, 255.0, out=colour)
        rgb = colour.astype(np.uint8)

        # Point samples through the pixel centres.
        ci = self._centre_index
        part_centre = hits.part[ci]
        depth = hits.t[ci] * self._zfac[ci]
        depth[part_centre < 0] = 0.0
        lut = self._label_lut
        if world_meshes:
            lut = np.concatenate([lut, np.array([int(m.label) for m in world_meshes], np.uint8)])
        labels = lut[part_centre + 1]
        return RenderOutput(rgb=rgb, depth=depth.reshape(H, W), labels=labels.reshape(H, W))
