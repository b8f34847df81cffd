"""The ``artgs`` loader: an ArtGS scene folder → a monocular :class:`Sample` rendered from its GT meshes.

ArtGS scenes are multi-view captures of an object in two joint states. The benchmark wants a monocular
video: the part meshes of the ``start`` state are moved by each joint of ``gt/trans.json`` from its start
to its end state over ``n_frames`` and ray cast from one of the scene's own training cameras
(``transforms_train_start.json``): by default the one from which every moving part stays most visible
(:func:`~arthoi_bench.datasets.artgs.video.choose_view`). Canonical object = the ``start`` meshes.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api import DatasetError, DatasetMissingError, Sample
from arthoi_bench.api.method import suggest
from arthoi_bench.datasets.artgs.storage import (
    MOTION_TOLERANCE,
    Joint,
    motion_residual,
    part_mesh_paths,
    read_joints,
    read_mesh,
    read_views,
)
from arthoi_bench.datasets.artgs.video import (
    ArticulatedObject,
    VideoConfig,
    choose_view,
    opening_fraction,
    render_articulated_sample,
    resize_intrinsics,
)

NAME = "artgs"
FORMAT_VERSION = 1
MAX_VIEW_CANDIDATES = 48  # training views tried by the automatic view choice (evenly spaced)


@dataclass(frozen=True)
class ArtGSConfig:
    """How ArtGS scenes become videos."""

    video: VideoConfig = field(default_factory=VideoConfig)
    """Frames, fps, output size, profile."""
    view: int | None = None
    """Index into ``transforms_train_start.json``'s frames; None: the automatic choice."""


def find_scenes(folder: Path) -> dict[str, Path]:
    """Scene folders (holding ``gt/trans.json``) at depth 1 or 2 below ``folder``, by sample id.

    A scene at ``<folder>/<scene>`` has id ``<scene>``; one at ``<folder>/<group>/<scene>`` (e.g.
    ``sapien/storage_47254``) has id ``<group>-<scene>``.
    """
    scenes: dict[str, Path] = {}
    for trans in sorted(folder.glob("*/gt/trans.json")) + sorted(folder.glob("*/*/gt/trans.json")):
        scene = trans.parent.parent
        sample_id = "-".join(scene.relative_to(folder).parts)
        if sample_id in scenes:
            raise DatasetError(f"{folder}: two scenes map to the sample id '{sample_id}'")
        scenes[sample_id] = scene
    return scenes


def checked_motion(joint: Joint, start_mesh: Any, end_mesh: Any, where: Path) -> tuple[Joint, float]:
    """The joint oriented so that it moves the start mesh onto the end mesh, and its residual.

    ArtGS's evaluation moves a part by ``+ (r − l)`` about ``d``; a file whose sign convention differs is
    recognised by the end-state meshes and its axis flipped (the axis error metric ignores the sign).

    Raises:
        DatasetError: neither direction brings the start mesh within 2 % of its size of the end mesh.
    """
    forward = motion_residual(joint, start_mesh, end_mesh)
    backward = motion_residual(joint.flipped(), start_mesh, end_mesh) if forward > 1e-6 else forward
    chosen, residual = (joint, forward) if forward <= backward else (joint.flipped(), backward)
    if residual > MOTION_TOLERANCE:
        raise DatasetError(
            f"{where}: field 'trans_info' does not move the start-state part mesh onto the end-state one "
            f"(mean distance {100 * residual:.1f} % of the part's size; tolerance "
            f"{100 * MOTION_TOLERANCE:.0f} %): axis or limits do not match the gt meshes"
        )
    return chosen, residual


def load_object(scene: Path, config: VideoConfig) -> tuple[ArticulatedObject, dict[str, Any]]:
    """The scene's start-state parts and their motion, checked against the end-state meshes.

    Returns:
        The object (T = ``config.n_frames``) and provenance entries (files, residuals).
    """
    trans_path = scene / "gt" / "trans.json"
    joints = read_joints(trans_path)
    start_paths = part_mesh_paths(scene, "start", len(joints))
    meshes = [read_mesh(p) for p in start_paths]
    residuals: list[float | None] = [None] * len(joints)
    if (scene / "gt" / "end").is_dir():
        end_paths = part_mesh_paths(scene, "end", len(joints))
        for i, joint in enumerate(joints):
            joints[i], residuals[i] = checked_motion(joint, meshes[i + 1], read_mesh(end_paths[i + 1]),
                                                     trans_path)  # fmt: skip
    fraction = opening_fraction(config.n_frames, config.profile)
    n_parts = len(joints) + 1
    transforms = np.broadcast_to(np.eye(4), (n_parts, config.n_frames, 4, 4)).copy()
    states = np.zeros((n_parts, config.n_frames))
    axes, pivots = np.zeros((n_parts, 3)), np.zeros((n_parts, 3))
    for k, joint in enumerate(joints, start=1):
        transforms[k] = np.stack([joint.transform(s) for s in fraction])
        states[k] = joint.start + fraction * (joint.end - joint.start)
        axes[k], pivots[k] = joint.direction, joint.origin
    names = ("static",) + (
        ("dynamic",) if len(joints) == 1 else tuple(f"dynamic_{i}" for i in range(len(joints)))
    )
    obj = ArticulatedObject(
        meshes=meshes,
        names=names,
        joint_types=("fixed",) + tuple(j.joint_type for j in joints),
        axes=axes,
        pivots=pivots,
        transforms=transforms,
        states=states,
    )
    provenance = {
        "meshes": [str(p.relative_to(scene)) for p in start_paths],
        "motion_residual": residuals,
        "joint_limits": [[j.start, j.end] for j in joints],
    }
    return obj, provenance


def load_scene(scene: Path, sample_id: str, config: ArtGSConfig = ArtGSConfig()) -> Sample:
    """Load one ArtGS scene folder as a rendered monocular sample (inputs and ground truth).

    Raises:
        DatasetError: a missing or malformed file, naming the file and the field.
    """
    from arthoi_bench.render.raycast import PinholeCamera

    obj, provenance = load_object(scene, config.video)
    views = read_views(scene, "train", "start")

    def pinhole(index: int, max_size: int) -> PinholeCamera:
        cam = views[index].camera
        K, width, height = resize_intrinsics(cam.K, cam.width, cam.height, max_size)
        return PinholeCamera(K, cam.world2cam, width, height)

    if config.view is not None:
        if not 0 <= config.view < len(views):
            raise DatasetError(
                f"{scene / 'transforms_train_start.json'}: view {config.view} requested, field 'frames' has "
                f"{len(views)}"
            )
        index = config.view
    else:
        candidates = np.unique(
            np.linspace(0, len(views) - 1, min(len(views), MAX_VIEW_CANDIDATES)).astype(int)
        )
        index = int(candidates[choose_view(obj, [pinhole(int(i), 48) for i in candidates])])
    provenance = {
        "dataset": NAME,
        "format_version": FORMAT_VERSION,
        "scene": scene.name,
        "view": {"file": "transforms_train_start.json", "index": index,
                 "image": str(views[index].rgba_path.relative_to(scene.resolve()))},
        "video": asdict(config.video),
        **provenance,
    }  # fmt: skip
    return render_articulated_sample(
        sample_id, obj, pinhole(index, config.video.max_size), config.video, str(scene), provenance=provenance
    )


class ArtGSDataset:
    """ArtGS scenes under ``<root>/artgs/``: ``<scene>/`` or ``<group>/<scene>/`` with ``gt/trans.json``."""

    def __init__(self, root: Path, config: ArtGSConfig = ArtGSConfig()) -> None:
        self.name = NAME
        self.root = Path(root) / NAME
        self.config = config
        if not self.root.is_dir():
            raise DatasetMissingError(
                f"no ArtGS data at {self.root}: put the ArtGS scene folders there (each with gt/trans.json, "
                f"transforms_train_start.json, …; docs/datasets.md) and point --data-root / ARTHOI_DATA at "
                f"{Path(root)}"
            )
        self.scenes = find_scenes(self.root)
        if not self.scenes:
            raise DatasetError(f"{self.root}: no scene folder with gt/trans.json (docs/datasets.md, artgs)")

    def ids(self) -> list[str]:
        """Sample ids (scene folder names), sorted."""
        return sorted(self.scenes)

    def get(self, sample_id: str) -> Sample:
        """Render one scene's sample; errors name the file and field."""
        if sample_id not in self.scenes:
            raise DatasetError(f"{NAME}: unknown sample '{sample_id}'{suggest(sample_id, self.ids())}")
        return load_scene(self.scenes[sample_id], sample_id, self.config)

    def fingerprint(self) -> dict[str, Any]:
        """Name, version, rendering config and a digest of every scene's joint and camera files."""
        digest = hashlib.sha256()
        for sample_id in self.ids():
            digest.update(sample_id.encode())
            for name in ("gt/trans.json", "transforms_train_start.json"):
                path = self.scenes[sample_id] / name
                digest.update(path.read_bytes() if path.is_file() else b"-")
        return {
            "name": NAME,
            "version": str(FORMAT_VERSION),
            "config": asdict(self.config),
            "digest": digest.hexdigest()[:16],
        }


def alignment_iou(scene: Path, view_index: int = 0, state: str = "start", max_size: int = 256) -> float:
    """How well the GT meshes, seen through the loaded camera, cover the view's alpha mask (IoU).

    A check of the layout's conventions on real data (camera axes, focal length, mesh frame): the part
    meshes of ``state`` are ray cast from ``transforms_train_<state>.json`` frame ``view_index`` (scaled to
    ``max_size``) and compared with that view's alpha mask, resized the same way (area average ≥ 0.5).

    Returns:
        Intersection over union in [0, 1].
    """
    import cv2

    from arthoi_bench.datasets.artgs.storage import read_view_images
    from arthoi_bench.render.raycast import PinholeCamera, RenderPart, SceneRenderer
    from arthoi_bench.render.texture import ProceduralTexture

    joints = read_joints(scene / "gt" / "trans.json")
    meshes = [read_mesh(p) for p in part_mesh_paths(scene, state, len(joints))]
    view = read_views(scene, "train", state)[view_index]
    _, mask, _ = read_view_images(view)
    K, width, height = resize_intrinsics(view.camera.K, view.camera.width, view.camera.height, max_size)
    camera = PinholeCamera(K, view.camera.world2cam, width, height)
    texture = ProceduralTexture(seed=0)
    renderer = SceneRenderer(
        [RenderPart(m, texture, k + 1) for k, m in enumerate(meshes)], camera, supersample=1
    )
    rendered = renderer.render([np.eye(4)] * len(meshes)).labels > 0
    observed = cv2.resize(mask.astype(np.float32), (width, height), interpolation=cv2.INTER_AREA) >= 0.5
    union = np.logical_or(rendered, observed).sum()
    return float(np.logical_and(rendered, observed).sum() / union) if union else 0.0
