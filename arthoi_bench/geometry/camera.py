"""Pinhole camera conventions: OpenCV axes, pixel centres at integer coordinates.

A world point ``X`` projects to continuous image coordinates ``(u, v) = π(K · world2cam · X)`` where
``(u, v) = (c, r)`` is the centre of the pixel in column ``c`` and row ``r`` — the convention of
OpenCV's point APIs (``cv2.calcOpticalFlowPyrLK``). Ray casters shoot through ``(c, r)``, not
``(c + 0.5, r + 0.5)``. Depth is the camera-space z in metres.
"""

from __future__ import annotations

import numpy as np

from arthoi_bench.geometry.rotations import apply_transform, invert_transform


def project_points(
    points_world: np.ndarray, K: np.ndarray, world2cam: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Project world points to pixels.

    Args:
        points_world: (N, 3) metres, world frame.
        K: (3, 3) intrinsics in pixels.
        world2cam: (4, 4) extrinsics (OpenCV camera axes).

    Returns:
        uv (N, 2) pixel coordinates (integer = pixel centre) and depth (N,) camera z in metres.
    """
    points_cam = apply_transform(world2cam, points_world)
    depth = points_cam[:, 2]
    uvw = points_cam @ K.T
    return uvw[:, :2] / uvw[:, 2:3], depth


def backproject_pixels(uv: np.ndarray, depth: np.ndarray, K: np.ndarray, world2cam: np.ndarray) -> np.ndarray:
    """Lift pixels with camera-z depth to world points (inverse of :func:`project_points`).

    Args:
        uv: (N, 2) pixel coordinates (integer = pixel centre).
        depth: (N,) camera z in metres.
        K: (3, 3) intrinsics.
        world2cam: (4, 4) extrinsics.

    Returns:
        (N, 3) world points in metres.
    """
    ones = np.ones((len(uv), 1))
    rays = np.concatenate([uv, ones], axis=1) @ np.linalg.inv(K).T
    return apply_transform(invert_transform(world2cam), rays * depth[:, None])


def sample_depth_bilinear(depth_map: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample a depth map at sub-pixel positions, refusing to blend across holes.

    Args:
        depth_map: (H, W) camera-z depth in metres, 0 where there is no surface.
        uv: (N, 2) pixel coordinates (integer = pixel centre).

    Returns:
        (N,) depth; NaN where a neighbour is empty, outside the image, or the neighbours span more than
        5 cm (a depth edge, where interpolation would invent a surface).
    """
    height, width = depth_map.shape
    u0 = np.floor(uv[:, 0]).astype(int)
    v0 = np.floor(uv[:, 1]).astype(int)
    inside = (u0 >= 0) & (v0 >= 0) & (u0 + 1 < width) & (v0 + 1 < height)
    out = np.full(len(uv), np.nan)
    if not inside.any():
        return out
    u0i, v0i = u0[inside], v0[inside]
    du = uv[inside, 0] - u0i
    dv = uv[inside, 1] - v0i
    d00 = depth_map[v0i, u0i]
    d01 = depth_map[v0i, u0i + 1]
    d10 = depth_map[v0i + 1, u0i]
    d11 = depth_map[v0i + 1, u0i + 1]
    stack = np.stack([d00, d01, d10, d11])
    valid = (stack > 0).all(axis=0) & (stack.max(axis=0) - stack.min(axis=0) < 0.05)
    value = (1 - dv) * ((1 - du) * d00 + du * d01) + dv * ((1 - du) * d10 + du * d11)
    out[inside] = np.where(valid, value, np.nan)
    return out


#: OpenGL / Blender camera axes (x right, y up, looking along −z) → OpenCV (x right, y down, z forward).
OPENGL_TO_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])


def opengl_cam2world_to_world2cam(cam2world_gl: np.ndarray) -> np.ndarray:
    """The one conversion of OpenGL camera-to-world poses (NeRF / Blender / ArtGS) to OpenCV ``world2cam``.

    The camera's y and z axes flip (columns 1 and 2 of the rotation), then the pose is inverted.

    Args:
        cam2world_gl: (..., 4, 4) rigid camera → world transforms with OpenGL camera axes.

    Returns:
        (..., 4, 4) float64 world → camera transforms with OpenCV axes.
    """
    cam2world_cv = np.asarray(cam2world_gl, dtype=np.float64) @ OPENGL_TO_OPENCV
    return invert_transform(cam2world_cv)
