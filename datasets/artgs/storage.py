"""Reading the ArtGS data layout (normative description: docs/datasets.md, section ``artgs``).

```
<scene>/
  transforms_{train,test}_{start,end}.json   camera_angle_x (rad), frames[{file_path, transform_matrix}]
                                             transform_matrix: camera → world, OpenGL camera axes
  {start,end}/{train,test}/rgba/NNNN.png     RGBA views; alpha = the object's mask
  {start,end}/{train,test}/depth/NNNN.png    16-bit depth in millimetres (0 = none), optional
  gt/trans.json                              trans_info: one dict or a list (one per moving part) of
                                             {axis: {o, d}, type: rotate|translate, rotate|translate: {l, r}}
  gt/{start,end}/{state}_static_rotate.ply   the static part
  gt/{start,end}/{state}_dynamic_rotate.ply  the moving part (one joint), or
  gt/{start,end}/{state}_dynamic_<i>_rotate.ply  one per joint, in trans_info order (sorted by i)
```

Conversions (each in one place): camera poses through
:func:`arthoi_bench.geometry.camera.opengl_cam2world_to_world2cam`; ``fx = fy = W / (2 tan(fovx / 2))``
and the principal point at the image centre, ``((W − 1) / 2, (H − 1) / 2)`` with integer pixel centres
(unless the file gives ``fl_x``/``fl_y``/``cx``/``cy``, which are taken as given); rotate limits in
degrees → radians. The meshes, axes and cameras share ArtGS's z-up world; its units are taken as metres.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api import Camera, DatasetError
from arthoi_bench.geometry.camera import opengl_cam2world_to_world2cam
from arthoi_bench.geometry.rotations import prismatic_transform, revolute_transform

STATES = ("start", "end")
SPLITS = ("train", "test")
DEPTH_SCALE = 1000.0  # depth PNGs hold millimetres
ALPHA_THRESHOLD = 128  # mask = alpha >= 128 (at least half covered)
#: Largest mean distance, as a fraction of the part's size, between the end-state mesh of a moving part
#: and its start-state mesh moved by the joint of trans.json.
MOTION_TOLERANCE = 0.02


@dataclass(frozen=True)
class Joint:
    """One moving part's joint from ``gt/trans.json``.

    Attributes:
        joint_type: ``revolute`` (ArtGS ``rotate``) or ``prismatic`` (``translate``).
        origin: (3,) a point on the axis, world.
        direction: (3,) unit axis direction, world.
        start: the joint state of the ``start`` meshes (``l``): radians or metres.
        end: the joint state of the ``end`` meshes (``r``): radians or metres.
    """

    joint_type: str
    origin: np.ndarray
    direction: np.ndarray
    start: float
    end: float

    def transform(self, fraction: float) -> np.ndarray:
        """(4, 4) start-state → world transform after ``fraction`` of the start → end motion."""
        delta = fraction * (self.end - self.start)
        if self.joint_type == "revolute":
            return revolute_transform(self.direction, self.origin, delta)
        return prismatic_transform(self.direction, delta)

    def flipped(self) -> Joint:
        """The same states about the opposite axis direction (the motion runs the other way)."""
        return Joint(self.joint_type, self.origin, -self.direction, self.start, self.end)


@dataclass(frozen=True)
class View:
    """One frame of a ``transforms_<split>_<state>.json``.

    Attributes:
        index: position in the file's ``frames``.
        rgba_path: the RGBA image.
        depth_path: the 16-bit depth image (it may be missing).
        camera: the camera (OpenCV axes, pixels).
    """

    index: int
    rgba_path: Path
    depth_path: Path
    camera: Camera


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise DatasetError(f"{path}: missing")
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: not valid JSON ({exc})") from None


def _vector(path: Path, field: str, value: Any) -> np.ndarray:
    try:
        out = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        out = np.zeros(0)
    if out.shape != (3,) or not np.isfinite(out).all():
        raise DatasetError(f"{path}: field '{field}' must be 3 finite numbers, got {value!r}")
    return out


def _number(path: Path, field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DatasetError(f"{path}: field '{field}' must be a finite number, got {value!r}")
    return float(value)


def read_joints(path: Path) -> list[Joint]:
    """The joints of ``gt/trans.json`` (``trans_info`` a dict, or a list in part order).

    Raises:
        DatasetError: naming the file and the field that is missing or malformed.
    """
    document = _read_json(path)
    info = document.get("trans_info") if isinstance(document, dict) else None
    listed = isinstance(info, list)
    if isinstance(info, dict):
        info = [info]
    if not isinstance(info, list) or not info:
        raise DatasetError(f"{path}: field 'trans_info' must be a dict or a non-empty list of dicts")
    joints = []
    for i, entry in enumerate(info):
        field = f"trans_info[{i}]" if listed else "trans_info"
        if not isinstance(entry, dict):
            raise DatasetError(f"{path}: field '{field}' must be a dict")
        kind = entry.get("type")
        if kind not in ("rotate", "translate"):
            raise DatasetError(f"{path}: field '{field}.type' must be 'rotate' or 'translate', got {kind!r}")
        axis = entry.get("axis")
        if not isinstance(axis, dict):
            raise DatasetError(f"{path}: field '{field}.axis' must be a dict with 'o' and 'd'")
        origin = _vector(path, f"{field}.axis.o", axis.get("o"))
        direction = _vector(path, f"{field}.axis.d", axis.get("d"))
        norm = float(np.linalg.norm(direction))
        if norm < 1e-9:
            raise DatasetError(f"{path}: field '{field}.axis.d' is a zero vector")
        limits = entry.get(kind)
        if not isinstance(limits, dict):
            raise DatasetError(f"{path}: field '{field}.{kind}' must be a dict with 'l' and 'r'")
        low = _number(path, f"{field}.{kind}.l", limits.get("l"))
        high = _number(path, f"{field}.{kind}.r", limits.get("r"))
        if kind == "rotate":
            joints.append(Joint("revolute", origin, direction / norm, math.radians(low), math.radians(high)))
        else:
            # ArtGS moves a translate joint by (r − l) · d: keep that displacement with a unit axis.
            joints.append(Joint("prismatic", origin, direction / norm, low * norm, high * norm))
    return joints


def part_mesh_paths(scene: Path, state: str, n_joints: int) -> list[Path]:
    """``[static, dynamic…]`` mesh files of one state, the dynamic ones in ``trans_info`` order.

    One joint: ``{state}_dynamic_rotate.ply`` (or a single ``{state}_dynamic_<i>_rotate.ply``); several:
    ``{state}_dynamic_<i>_rotate.ply`` sorted by ``i`` (the indices need not be contiguous).

    Raises:
        DatasetError: a missing file, or as many dynamic meshes as joints cannot be found.
    """
    folder = scene / "gt" / state
    static = folder / f"{state}_static_rotate.ply"
    if not static.is_file():
        raise DatasetError(f"{static}: missing (the static part's mesh)")
    pattern = re.compile(rf"^{state}_dynamic_(\d+)_rotate\.ply$")
    indexed = sorted(
        (int(m.group(1)), p)
        for p in folder.glob(f"{state}_dynamic_*_rotate.ply")
        if (m := pattern.match(p.name))
    )
    single = folder / f"{state}_dynamic_rotate.ply"
    if n_joints == 1 and single.is_file():
        dynamic = [single]
    else:
        dynamic = [p for _, p in indexed]
    if len(dynamic) != n_joints:
        found = len(indexed) + int(single.is_file())
        raise DatasetError(
            f"{folder}: {found} dynamic part meshes ({state}_dynamic[_<i>]_rotate.ply), but "
            f"gt/trans.json field 'trans_info' has {n_joints} joints"
        )
    return [static, *dynamic]


def read_mesh(path: Path) -> Any:
    """A triangle mesh (trimesh) from a PLY/OBJ file; a missing, corrupt or empty file raises DatasetError."""
    import trimesh

    if not path.is_file():
        raise DatasetError(f"{path}: missing")
    try:
        mesh = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types on corrupt files
        raise DatasetError(f"{path}: unreadable mesh ({exc})") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))))
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))))
    if len(faces) == 0 or not np.isfinite(vertices).all():
        raise DatasetError(f"{path}: field 'faces' is empty or 'vertices' are not finite")
    return mesh


def _image_size(path: Path) -> tuple[int, int]:
    from PIL import Image

    if not path.is_file():
        raise DatasetError(f"{path}: missing image")
    try:
        with Image.open(path) as image:
            return image.size
    except Exception as exc:  # PIL raises several types on corrupt files
        raise DatasetError(f"{path}: unreadable image ({exc})") from None


def _frame_path(scene: Path, json_path: Path, index: int, file_path: Any) -> Path:
    if not isinstance(file_path, str) or not file_path:
        raise DatasetError(f"{json_path}: field 'frames[{index}].file_path' must be a non-empty string")
    path = (scene / file_path).resolve()
    if not path.suffix:
        path = path.with_suffix(".png")
    return path


def read_views(scene: Path, split: str, state: str) -> list[View]:
    """The cameras and image paths of ``transforms_<split>_<state>.json``.

    Intrinsics: ``fl_x``/``fl_y``/``cx``/``cy`` (pixels) when the file has them, else
    ``fx = fy = W / (2 tan(camera_angle_x / 2))`` and the image centre ``((W − 1) / 2, (H − 1) / 2)``.
    The image size is ``w``/``h`` when given, else that of the first RGBA image.

    Raises:
        DatasetError: naming the file and the field.
    """
    path = scene / f"transforms_{split}_{state}.json"
    document = _read_json(path)
    frames = document.get("frames") if isinstance(document, dict) else None
    if not isinstance(frames, list) or not frames:
        raise DatasetError(f"{path}: field 'frames' must be a non-empty list")
    paths = [_frame_path(scene, path, i, f.get("file_path") if isinstance(f, dict) else None)
             for i, f in enumerate(frames)]  # fmt: skip
    if "w" in document and "h" in document:
        width = int(_number(path, "w", document["w"]))
        height = int(_number(path, "h", document["h"]))
    else:
        width, height = _image_size(paths[0])
    if "fl_x" in document:
        fx = _number(path, "fl_x", document["fl_x"])
        fy = _number(path, "fl_y", document.get("fl_y", fx))
        cx = _number(path, "cx", document.get("cx", (width - 1) / 2))
        cy = _number(path, "cy", document.get("cy", (height - 1) / 2))
    else:
        fov_x = _number(path, "camera_angle_x", document.get("camera_angle_x"))
        if not 0.0 < fov_x < math.pi:
            raise DatasetError(f"{path}: field 'camera_angle_x' must be in (0, pi) radians, got {fov_x}")
        fx = fy = width / (2.0 * math.tan(fov_x / 2.0))
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    views = []
    for i, (frame, rgba_path) in enumerate(zip(frames, paths, strict=True)):
        try:
            cam2world = np.asarray(frame["transform_matrix"], dtype=np.float64)
        except (KeyError, TypeError, ValueError):
            cam2world = np.zeros(0)
        rot = cam2world[:3, :3] if cam2world.shape == (4, 4) else np.zeros((3, 3))
        if (
            cam2world.shape != (4, 4)
            or not np.isfinite(cam2world).all()
            or np.abs(rot @ rot.T - np.eye(3)).max() > 1e-3
            or np.linalg.det(rot) < 0
        ):
            raise DatasetError(f"{path}: field 'frames[{i}].transform_matrix' is not a rigid 4x4 transform")
        depth_path = rgba_path.parent.parent / "depth" / rgba_path.name
        camera = Camera(K.copy(), opengl_cam2world_to_world2cam(cam2world), width, height)
        views.append(View(i, rgba_path, depth_path, camera))
    return views


def read_view_images(view: View) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The images of one view.

    Returns:
        rgb (H, W, 3) uint8, mask (H, W) bool = alpha ≥ 128, depth (H, W) float32 camera-z metres
        (0 = none) or None when the view has no depth image.

    Raises:
        DatasetError: a missing or corrupt image, or one of another size than the camera's.
    """
    import cv2

    if not view.rgba_path.is_file():
        raise DatasetError(f"{view.rgba_path}: missing image")
    image = cv2.imread(str(view.rgba_path), cv2.IMREAD_UNCHANGED)
    shape = (view.camera.height, view.camera.width)
    if image is None or image.ndim != 3 or image.shape[2] != 4 or image.dtype != np.uint8:
        raise DatasetError(f"{view.rgba_path}: not an 8-bit RGBA image")
    if image.shape[:2] != shape:
        raise DatasetError(f"{view.rgba_path}: image is {image.shape[1]}x{image.shape[0]}, camera says "
                           f"{shape[1]}x{shape[0]}")  # fmt: skip
    rgb = np.ascontiguousarray(image[..., 2::-1])
    mask = image[..., 3] >= ALPHA_THRESHOLD
    depth = None
    if view.depth_path.is_file():
        raw = cv2.imread(str(view.depth_path), cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint16 or raw.shape != shape:
            raise DatasetError(f"{view.depth_path}: expected a {shape[1]}x{shape[0]} 16-bit depth image")
        depth = raw.astype(np.float32) / DEPTH_SCALE
    return rgb, mask, depth


def motion_residual(joint: Joint, start_mesh: Any, end_mesh: Any, n_points: int = 400) -> float:
    """Mean distance from the moved start-state mesh to the end-state mesh, over its size (bbox diagonal).

    Points are sampled evenly over the start mesh's vertices (deterministic) and compared with the closest
    point of the end mesh's surface.
    """
    import trimesh

    vertices = np.asarray(start_mesh.vertices, np.float64)
    chosen = vertices[np.linspace(0, len(vertices) - 1, min(n_points, len(vertices))).astype(int)]
    moved = chosen @ joint.transform(1.0)[:3, :3].T + joint.transform(1.0)[:3, 3]
    _, distance, _ = trimesh.proximity.closest_point(end_mesh, moved)
    size = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    return float(np.mean(distance)) / max(size, 1e-12)
