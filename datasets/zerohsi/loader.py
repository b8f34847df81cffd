"""The ``zerohsi`` loader: ZeroHSI-style synthesis tasks from a documented manifest (docs/datasets.md).

ZeroHSI synthesises a human–scene interaction from a scene, an object asset, a text prompt, an initial
human position and heading, and an output length; there is no input video. Its files are not public, so
this toolkit defines the manifest ``<data root>/zerohsi/manifest.json``::

    {"format": "arthoi-bench/zerohsi-manifest", "format_version": 1,
     "samples": [{"id": "living-room-vase",
                  "prompt": "The person is lifting a vase.",
                  "scene": {"mesh": "scenes/living_room.ply", "up": "z", "floor_height": 0.0},
                  "object": {"mesh": "objects/vase.obj", "up": "z", "object2world": [[1, 0, 0, 1.2], …]},
                  "human": {"position": [0.0, -1.0], "heading_deg": 90.0},
                  "n_frames": 90, "fps": 30,
                  "camera": {"K": [[…]], "world2cam": [[…]], "width": 192, "height": 144}}]}

Paths are relative to the manifest's folder; ``up`` ``"y"`` meshes are turned z-up with
:func:`arthoi_bench.body.conversion.y_up_to_z_up` (the one place for it), then ``object2world`` (4×4,
default identity) places the object; units are metres. ``heading_deg`` is the direction the person
faces, counter-clockwise from +x about +z. ``camera`` is optional (OpenCV ``world2cam``, pixels).

The :class:`Sample` a method gets: ``video`` = one render of the scene and the object from the camera,
repeated ``n_frames`` times (the output length; a still observation, not a motion to reconstruct),
``masks.object`` its object pixels, ``canonical_object`` the placed object (procedural texture colours,
as rendered), ``scene`` the floor height and the scene mesh, ``prompt``, ``fps``, and the task in
``provenance["task"]``: ``initial_position`` (3,) metres on the floor, ``initial_heading`` radians,
``forward`` (3,) unit vector. No pose prior and no ground truth: metrics that need them report
"unavailable".
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api import (
    Camera,
    CanonicalObject,
    DatasetError,
    DatasetMissingError,
    Masks,
    Sample,
    Scene,
    ValidationError,
)
from arthoi_bench.api.method import suggest

NAME = "zerohsi"
FORMAT = "arthoi-bench/zerohsi-manifest"
FORMAT_VERSION = 1
SCENE_LABEL, OBJECT_LABEL = 2, 1


@dataclass(frozen=True)
class ZeroHSIConfig:
    """Rendering of the still observation when the manifest gives no camera."""

    width: int = 192
    """Image width W, pixels."""
    height: int = 144
    """Image height H, pixels."""
    fov_x_deg: float = 60.0
    """Horizontal field of view of the automatic camera, degrees."""
    n_points: int = 20000
    """Surface samples P of the canonical object."""


@dataclass(frozen=True)
class Task:
    """One manifest entry, checked (world z-up, metres).

    Attributes:
        id: sample id.
        prompt: the text prompt.
        scene_vertices: (Vs, 3) float64 scene mesh, world.
        scene_faces: (Fs, 3) int scene faces.
        scene_colors: (Vs, 3) float RGB in [0, 1] (the file's vertex colours, else grey).
        floor_height: z of the floor, metres.
        object_mesh: the placed object (trimesh), world.
        position: (3,) initial human position on the floor, world.
        heading: initial heading, radians counter-clockwise from +x about +z.
        n_frames: output length T.
        fps: frames per second.
        camera: the manifest's camera, or None for the automatic one.
    """

    id: str
    prompt: str
    scene_vertices: np.ndarray
    scene_faces: np.ndarray
    scene_colors: np.ndarray
    floor_height: float
    object_mesh: Any
    position: np.ndarray
    heading: float
    n_frames: int
    fps: float
    camera: Camera | None


def _field(where: str, entry: dict, key: str, kind: type | tuple[type, ...]) -> Any:
    value = entry.get(key)
    if not isinstance(value, kind) or isinstance(value, bool):
        name = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise DatasetError(f"{where}: field '{key}' must be a {name}, got {value!r}")
    return value


def _array(where: str, key: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        out = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        out = np.zeros(0)
    if out.shape != shape or not np.isfinite(out).all():
        raise DatasetError(f"{where}: field '{key}' must be finite numbers of shape {shape}, got {value!r}")
    return out


def _read_mesh(base: Path, where: str, key: str, entry: dict) -> tuple[Any, np.ndarray | None]:
    """A mesh entry (``mesh``, ``up``) → (z-up trimesh, its (V, 3) RGB in [0, 1] or None)."""
    import trimesh

    from arthoi_bench.body.conversion import y_up_to_z_up

    path = base / _field(where, entry, "mesh", str)
    if not path.is_file():
        raise DatasetError(f"{where}: field '{key}.mesh' names a missing file {path}")
    try:
        loaded = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types on corrupt files
        raise DatasetError(f"{path}: unreadable mesh ({exc})") from None
    vertices = np.asarray(loaded.vertices, np.float64)
    faces = np.asarray(loaded.faces)
    if len(faces) == 0 or not np.isfinite(vertices).all():
        raise DatasetError(f"{path}: the mesh is empty or not finite")
    up = entry.get("up", "z")
    if up not in ("z", "y"):
        raise DatasetError(f"{where}: field '{key}.up' must be 'z' or 'y', got {up!r}")
    if up == "y":
        vertices = y_up_to_z_up(vertices)
    colors = None
    visual = getattr(loaded, "visual", None)
    if getattr(visual, "kind", None) == "vertex":
        colors = np.asarray(visual.vertex_colors, np.float64)[:, :3] / 255.0
    return trimesh.Trimesh(vertices, faces, process=False), colors


def read_task(base: Path, manifest_path: Path, index: int, entry: Any) -> Task:
    """Check and load one manifest entry; errors name the manifest and ``samples[index].<field>``."""
    where = f"{manifest_path}: samples[{index}]"
    if not isinstance(entry, dict):
        raise DatasetError(f"{where} must be a dict")
    sample_id = _field(where, entry, "id", str)
    prompt = _field(where, entry, "prompt", str)
    scene_entry = _field(where, entry, "scene", dict)
    object_entry = _field(where, entry, "object", dict)
    human = _field(where, entry, "human", dict)
    scene_mesh, scene_colors = _read_mesh(base, f"{where}.scene", "scene", scene_entry)
    floor = float(_array(f"{where}.scene", "floor_height", scene_entry.get("floor_height", 0.0), ()))
    object_mesh, _ = _read_mesh(base, f"{where}.object", "object", object_entry)
    placement = object_entry.get("object2world", np.eye(4).tolist())
    object2world = _array(f"{where}.object", "object2world", placement, (4, 4))
    rot = object2world[:3, :3]
    if (
        np.abs(rot @ rot.T - np.eye(3)).max() > 1e-4
        or np.linalg.det(rot) < 0
        or (object2world[3] != [0, 0, 0, 1]).any()
    ):
        raise DatasetError(f"{where}.object: field 'object2world' is not a rigid transform")
    object_mesh.apply_transform(object2world)
    raw_position = human.get("position")
    size = len(raw_position) if isinstance(raw_position, list) else -1
    if size not in (2, 3):
        raise DatasetError(
            f"{where}.human: field 'position' must be [x, y] or [x, y, z], got {raw_position!r}"
        )
    position = _array(f"{where}.human", "position", raw_position, (size,))
    position = np.append(position, floor) if size == 2 else position
    heading = math.radians(float(_array(f"{where}.human", "heading_deg", human.get("heading_deg"), ())))
    n_frames = _field(where, entry, "n_frames", int)
    if not 2 <= n_frames <= 10000:
        raise DatasetError(f"{where}: field 'n_frames' must be in 2..10000, got {n_frames}")
    fps = float(_array(where, "fps", entry.get("fps", 30.0), ()))
    if fps <= 0:
        raise DatasetError(f"{where}: field 'fps' must be positive, got {fps}")
    camera = None
    if entry.get("camera") is not None:
        cam = _field(where, entry, "camera", dict)
        width, height = (
            _field(f"{where}.camera", cam, "width", int),
            _field(f"{where}.camera", cam, "height", int),
        )
        K = _array(f"{where}.camera", "K", cam.get("K"), (3, 3))
        world2cam = _array(f"{where}.camera", "world2cam", cam.get("world2cam"), (4, 4))
        camera = Camera(K, world2cam, width, height)
        try:
            camera.validate(f"{where}.camera")
        except ValidationError as exc:
            raise DatasetError(str(exc)) from None
    colors = scene_colors if scene_colors is not None else np.full((len(scene_mesh.vertices), 3), 0.7)
    return Task(
        id=sample_id,
        prompt=prompt,
        scene_vertices=np.asarray(scene_mesh.vertices),
        scene_faces=np.asarray(scene_mesh.faces),
        scene_colors=colors,
        floor_height=floor,
        object_mesh=object_mesh,
        position=position,
        heading=heading,
        n_frames=n_frames,
        fps=fps,
        camera=camera,
    )


def _renderer(task: Task, camera: Any, texture: Any, supersample: int = 2) -> Any:
    from arthoi_bench.render.raycast import RenderPart, SceneRenderer

    return SceneRenderer(
        [RenderPart(task.object_mesh, texture, OBJECT_LABEL)], camera, supersample=supersample
    )


def _scene_mesh(task: Task) -> Any:
    from arthoi_bench.render.raycast import WorldMesh

    return WorldMesh(task.scene_vertices, task.scene_faces, task.scene_colors, SCENE_LABEL)


def automatic_camera(task: Task, config: ZeroHSIConfig, texture: Any) -> Any:
    """A camera that sees the object and the person's start, chosen among 8 azimuths (elevation 25°).

    Each looks at the midpoint of the object's centre and a point 0.9 m above the initial position, from
    ``max(2.5, 1.2 d + 2)`` metres (``d`` = their distance). Score: the start position projects into the
    image, then the object's visible pixel count (a low-resolution render through the scene mesh).
    """
    from arthoi_bench.datasets.artgs.video import resize_intrinsics
    from arthoi_bench.render.raycast import PinholeCamera, intrinsics_from_fov, look_at

    person = task.position + [0.0, 0.0, 0.9]
    centre = np.asarray(task.object_mesh.bounds, np.float64).mean(axis=0)
    target = 0.5 * (person + centre)
    distance = max(2.5, 1.2 * float(np.linalg.norm(person - centre)) + 2.0)
    K = intrinsics_from_fov(config.width, config.height, math.radians(config.fov_x_deg))
    best, best_camera = None, None
    for azimuth in np.radians(np.arange(0.0, 360.0, 45.0)):
        elevation = math.radians(25.0)
        horizontal = math.cos(elevation)
        direction = np.array(
            [math.cos(azimuth) * horizontal, math.sin(azimuth) * horizontal, math.sin(elevation)]
        )
        camera = PinholeCamera(K, look_at(target + distance * direction, target), config.width, config.height)
        small_K, small_w, small_h = resize_intrinsics(
            K, config.width, config.height, max(config.width, config.height) // 4
        )
        small = PinholeCamera(small_K, camera.world2cam, small_w, small_h)
        labels = (
            _renderer(task, small, texture, supersample=1).render([np.eye(4)], [_scene_mesh(task)]).labels
        )
        uv, z = camera.project(task.position[None])
        inside = bool(z[0] > 0 and 0 <= uv[0, 0] <= config.width - 1 and 0 <= uv[0, 1] <= config.height - 1)
        score = (inside, int((labels == OBJECT_LABEL).sum()))
        if best is None or score > best:
            best, best_camera = score, camera
    return best_camera


def load_task(task: Task, config: ZeroHSIConfig = ZeroHSIConfig(), where: str = "") -> Sample:
    """Render the task's still observation and build its :class:`Sample` (module docstring)."""
    from arthoi_bench.datasets.artgs.video import sample_rng
    from arthoi_bench.render.raycast import PinholeCamera
    from arthoi_bench.render.texture import ProceduralTexture

    rng = sample_rng(task.id)
    texture = ProceduralTexture(seed=int(rng.integers(2**31)), base_color=rng.uniform(0.3, 0.7, 3))
    if task.camera is not None:
        camera = PinholeCamera(task.camera.K, task.camera.world2cam, task.camera.width, task.camera.height)
    else:
        camera = automatic_camera(task, config, texture)
    frame = _renderer(task, camera, texture).render([np.eye(4)], [_scene_mesh(task)])
    video = np.broadcast_to(frame.rgb, (task.n_frames,) + frame.rgb.shape)
    mask = np.broadcast_to(frame.labels == OBJECT_LABEL, (task.n_frames,) + frame.labels.shape)
    mesh = task.object_mesh
    points, face_index = mesh.sample(config.n_points, return_index=True, seed=int(rng.integers(2**31)))
    to_uint8 = lambda c: np.round(np.clip(c, 0, 1) * 255).astype(np.uint8)  # noqa: E731
    canonical = CanonicalObject(
        vertices=np.asarray(mesh.vertices, np.float32),
        faces=np.asarray(mesh.faces, np.int32),
        vertex_colors=to_uint8(texture(mesh.vertices)),
        points=np.asarray(points, np.float32),
        point_colors=to_uint8(texture(points)),
        point_normals=np.asarray(mesh.face_normals[face_index], np.float32),
    )
    forward = np.array([math.cos(task.heading), math.sin(task.heading), 0.0])
    provenance = {
        "dataset": NAME,
        "format_version": FORMAT_VERSION,
        "task": {
            "initial_position": task.position.tolist(),
            "initial_heading": task.heading,
            "forward": forward.tolist(),
            "n_frames": task.n_frames,
            "fps": task.fps,
        },
        "camera": "manifest" if task.camera is not None else "automatic",
    }
    try:
        return Sample(
            id=task.id,
            video=video,
            fps=task.fps,
            camera=Camera(np.asarray(camera.K), np.asarray(camera.world2cam), camera.width, camera.height),
            masks=Masks(object=mask),
            canonical_object=canonical,
            prompt=task.prompt,
            scene=Scene(
                floor_height=task.floor_height,
                mesh_vertices=task.scene_vertices.astype(np.float32),
                mesh_faces=task.scene_faces.astype(np.int32),
            ),
            provenance=provenance,
        )
    except ValidationError as exc:
        raise DatasetError(f"{where or task.id}: {exc} (is the object hidden from the camera?)") from None


class ZeroHSIDataset:
    """The tasks of ``<root>/zerohsi/manifest.json`` (format: module docstring and docs/datasets.md)."""

    def __init__(self, root: Path, config: ZeroHSIConfig = ZeroHSIConfig()) -> None:
        self.name = NAME
        self.root = Path(root) / NAME
        self.config = config
        self.manifest_path = self.root / "manifest.json"
        if not self.manifest_path.is_file():
            raise DatasetMissingError(
                f"no ZeroHSI manifest at {self.manifest_path}: write one (docs/datasets.md, zerohsi), point "
                f"--data-root / ARTHOI_DATA at {Path(root)}"
            )
        self._bytes = self.manifest_path.read_bytes()
        try:
            document = json.loads(self._bytes)
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise DatasetError(f"{self.manifest_path}: not valid JSON ({exc})") from None
        if not isinstance(document, dict) or document.get("format") != FORMAT:
            raise DatasetError(f"{self.manifest_path}: field 'format' must be '{FORMAT}'")
        if document.get("format_version") != FORMAT_VERSION:
            raise DatasetError(
                f"{self.manifest_path}: field 'format_version' is {document.get('format_version')!r}, "
                f"this toolkit reads {FORMAT_VERSION}"
            )
        samples = document.get("samples")
        if not isinstance(samples, list) or not samples:
            raise DatasetError(f"{self.manifest_path}: field 'samples' must be a non-empty list")
        self._entries: dict[str, tuple[int, Any]] = {}
        for index, entry in enumerate(samples):
            sample_id = entry.get("id") if isinstance(entry, dict) else None
            if not isinstance(sample_id, str) or not sample_id:
                raise DatasetError(
                    f"{self.manifest_path}: field 'samples[{index}].id' must be a non-empty string"
                )
            if sample_id in self._entries:
                raise DatasetError(f"{self.manifest_path}: field 'samples[{index}].id' repeats '{sample_id}'")
            self._entries[sample_id] = (index, entry)

    def ids(self) -> list[str]:
        """Sample ids in manifest order."""
        return list(self._entries)

    def task(self, sample_id: str) -> Task:
        """The checked task of one sample (meshes loaded, world z-up)."""
        if sample_id not in self._entries:
            raise DatasetError(f"{NAME}: unknown sample '{sample_id}'{suggest(sample_id, self.ids())}")
        index, entry = self._entries[sample_id]
        return read_task(self.root, self.manifest_path, index, entry)

    def get(self, sample_id: str) -> Sample:
        """Load and render one task's sample; errors name the manifest and the field."""
        index = self._entries[sample_id][0] if sample_id in self._entries else 0
        return load_task(self.task(sample_id), self.config, f"{self.manifest_path}: samples[{index}]")

    def fingerprint(self) -> dict[str, Any]:
        """Name, format version and the manifest's digest."""
        return {
            "name": NAME,
            "version": str(FORMAT_VERSION),
            "digest": hashlib.sha256(self._bytes).hexdigest()[:16],
        }
