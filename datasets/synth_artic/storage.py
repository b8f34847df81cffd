"""On-disk format of synthetic sets (normative description: docs/datasets.md).

```
<root>/<dataset>/seed-<S>/
  manifest.json                      dataset, format/generator versions, seed, sample list
  <sample-id>/
    meta.json                        camera, fps, frame count, prompt, scene, provenance, GT joints
    rgb/00000.png …                  (H, W, 3) uint8 RGB video frames
    labels/00000.png …               (H, W) uint8: 0 background, 1 + k = part k (GT); object mask = labels > 0
    depth/00000.png …                (H, W) uint16 camera-z depth in millimetres, 0 = no surface (GT)
    canonical_object.ply             coloured mesh, frame-0 state, world frame
    canonical_points.npz             points (P, 3), colors (P, 3) uint8, normals (P, 3)
    ground_truth.npz                 part_transforms (K, T, 4, 4), joint_states (K, T),
                                     point_part_labels (P,), vertex_part_labels (V,)
```

``meta.json`` is written last: a sample folder without it is incomplete. Inputs and ground truth are
separated by the loader (:func:`read_sample`), never by the files.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api import (
    Camera,
    CanonicalObject,
    DatasetError,
    GroundTruth,
    Masks,
    Sample,
    Scene,
    ValidationError,
)
from arthoi_bench.fileio import atomic_save_npz, atomic_write_json, load_npz, read_json

FORMAT = "arthoi-bench/synthetic-set"
FORMAT_VERSION = 1
DEPTH_SCALE = 1000.0  # depth PNGs hold millimetres


def frame_name(index: int) -> str:
    """File name of frame ``index`` (``00042.png``)."""
    return f"{index:05d}.png"


def _imwrite(path: Path, image: np.ndarray) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    if image.ndim == 3:
        image = image[..., ::-1]  # OpenCV writes BGR
    if not cv2.imwrite(str(path), np.ascontiguousarray(image)):
        raise OSError(f"{path}: could not write image")


def _imread(path: Path, channels: int, dtype: type, expected_shape: tuple[int, int]) -> np.ndarray:
    import cv2

    if not path.is_file():
        raise DatasetError(f"{path}: missing frame")
    flag = cv2.IMREAD_COLOR if channels == 3 else cv2.IMREAD_UNCHANGED
    image = cv2.imread(str(path), flag)
    if image is None:
        raise DatasetError(f"{path}: unreadable or corrupt image")
    if channels == 3:
        image = image[..., ::-1]
    if image.shape[:2] != expected_shape or image.dtype != dtype or (channels == 1 and image.ndim != 2):
        raise DatasetError(
            f"{path}: image is {image.shape} {image.dtype}, expected {expected_shape} {np.dtype(dtype).name}"
        )
    return image


def write_sample(
    folder: Path,
    meta: dict[str, Any],
    rgb: np.ndarray,
    labels: np.ndarray,
    depth: np.ndarray,
    mesh_vertices: np.ndarray,
    mesh_faces: np.ndarray,
    mesh_colors: np.ndarray,
    points: np.ndarray,
    point_colors: np.ndarray,
    point_normals: np.ndarray,
    ground_truth: dict[str, np.ndarray],
) -> None:
    """Write one sample folder (``meta.json`` last).

    Args:
        folder: the sample folder.
        meta: JSON-able metadata (see module docstring); ``n_frames`` etc. are added here.
        rgb: (T, H, W, 3) uint8 frames.
        labels: (T, H, W) uint8 part labels.
        depth: (T, H, W) float camera-z depth, metres.
        mesh_vertices: (V, 3) canonical mesh vertices, metres.
        mesh_faces: (F, 3) vertex indices.
        mesh_colors: (V, 3) uint8.
        points: (P, 3) canonical surface samples, metres.
        point_colors: (P, 3) uint8.
        point_normals: (P, 3) unit normals.
        ground_truth: arrays for ``ground_truth.npz``.
    """
    import trimesh

    n_frames, height, width = labels.shape
    for t in range(n_frames):
        _imwrite(folder / "rgb" / frame_name(t), rgb[t])
        _imwrite(folder / "labels" / frame_name(t), labels[t])
        _imwrite(folder / "depth" / frame_name(t), np.round(depth[t] * DEPTH_SCALE).astype(np.uint16))
    mesh = trimesh.Trimesh(mesh_vertices, mesh_faces, vertex_colors=mesh_colors, process=False)
    (folder / "canonical_object.ply").write_bytes(mesh.export(file_type="ply"))
    atomic_save_npz(
        folder / "canonical_points.npz",
        {
            "points": points.astype(np.float32),
            "colors": point_colors.astype(np.uint8),
            "normals": point_normals.astype(np.float32),
        },
    )
    atomic_save_npz(folder / "ground_truth.npz", ground_truth)
    atomic_write_json(
        folder / "meta.json",
        {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            **meta,
            "n_frames": int(n_frames),
            "width": int(width),
            "height": int(height),
        },
    )


@dataclass(frozen=True)
class SampleFiles:
    """The checked contents of a sample folder, before they become a :class:`Sample`.

    Attributes:
        meta: ``meta.json``.
        camera: the camera of ``meta.json``.
        rgb: (T, H, W, 3) uint8 frames.
        labels: (T, H, W) uint8 label images.
        depth: (T, H, W) float32 camera-z depth, metres (0 = no surface).
        canonical: the canonical object (mesh and surface samples).
        ground_truth: the arrays of ``ground_truth.npz``.
    """

    meta: dict[str, Any]
    camera: Camera
    rgb: np.ndarray
    labels: np.ndarray
    depth: np.ndarray
    canonical: CanonicalObject
    ground_truth: dict[str, np.ndarray]


def read_sample_files(
    folder: Path,
    gt_keys: tuple[str, ...] = ("part_transforms", "joint_states", "point_part_labels", "vertex_part_labels"),
    format_name: str = FORMAT,
    format_version: int = FORMAT_VERSION,
) -> SampleFiles:
    """Read and check the files every synthetic sample folder has (module docstring).

    Args:
        folder: the sample folder.
        gt_keys: arrays ``ground_truth.npz`` must hold.
        format_name: the ``format`` ``meta.json`` must declare.
        format_version: the ``format_version`` it must declare.

    Raises:
        DatasetError: a missing, unreadable or inconsistent file, naming the file (and field).
    """
    meta_path = folder / "meta.json"
    if not meta_path.is_file():
        raise DatasetError(f"{meta_path}: missing (the sample folder is incomplete; regenerate with --force)")
    meta = read_json(meta_path)
    try:
        if meta["format"] != format_name or meta["format_version"] != format_version:
            raise DatasetError(
                f"{meta_path}: format {meta['format']} v{meta['format_version']} "
                f"is not {format_name} v{format_version}"
            )
        n_frames, width, height = int(meta["n_frames"]), int(meta["width"]), int(meta["height"])
        camera = Camera(
            np.asarray(meta["camera"]["K"], float),
            np.asarray(meta["camera"]["world2cam"], float),
            width,
            height,
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{meta_path}: missing or malformed field {exc}") from None
    # More frames on disk than meta.json says is as wrong as fewer: a mismatched frame count.
    for sub in ("rgb", "labels", "depth"):
        extra = sorted((folder / sub).glob("*.png"))[n_frames:]
        if extra:
            raise DatasetError(
                f"{folder / sub}: {len(extra) + n_frames} frames, meta.json says n_frames={n_frames}"
            )
    shape = (height, width)
    rgb = np.stack([_imread(folder / "rgb" / frame_name(t), 3, np.uint8, shape) for t in range(n_frames)])
    labels = np.stack(
        [_imread(folder / "labels" / frame_name(t), 1, np.uint8, shape) for t in range(n_frames)]
    )
    depth_mm = np.stack(
        [_imread(folder / "depth" / frame_name(t), 1, np.uint16, shape) for t in range(n_frames)]
    )
    mesh = _read_mesh(folder / "canonical_object.ply")
    pts = _npz(folder / "canonical_points.npz", ("points", "colors", "normals"))
    canonical = CanonicalObject(
        vertices=mesh[0],
        faces=mesh[1],
        vertex_colors=mesh[2],
        points=pts["points"],
        point_colors=pts["colors"],
        point_normals=pts["normals"],
    )
    return SampleFiles(
        meta=meta,
        camera=camera,
        rgb=rgb,
        labels=labels,
        depth=depth_mm.astype(np.float32) / DEPTH_SCALE,
        canonical=canonical,
        ground_truth=_npz(folder / "ground_truth.npz", gt_keys),
    )


def articulation_ground_truth(
    gt: Mapping[str, np.ndarray],
    parts: Sequence[Mapping[str, Any]],
    depth: np.ndarray,
    part_masks: np.ndarray,
    **extra: Any,
) -> GroundTruth:
    """The object's ground truth from ``ground_truth.npz`` arrays and ``meta.json``'s ``parts``.

    Args:
        gt: the checked ``ground_truth.npz`` arrays.
        parts: ``meta["parts"]`` (name, joint_type, axis, pivot per part).
        depth: (T, H, W) depth, metres.
        part_masks: (T, H, W) uint8 part labels (0 background, 1 + k part k).
        extra: further :class:`GroundTruth` fields (a human's motion and contacts).
    """
    return GroundTruth(
        depth=depth,
        part_masks=part_masks,
        part_transforms=gt["part_transforms"].astype(np.float64),
        joint_types=tuple(p["joint_type"] for p in parts),
        joint_axes=np.asarray([p["axis"] for p in parts], float),
        joint_pivots=np.asarray([p["pivot"] for p in parts], float),
        joint_states=gt["joint_states"].astype(np.float64),
        point_part_labels=gt["point_part_labels"],
        vertex_part_labels=gt["vertex_part_labels"],
        part_names=tuple(p["name"] for p in parts),
        **extra,
    )


def read_sample(folder: Path) -> Sample:
    """Load one sample folder, checking every file; errors name the file and field."""
    files = read_sample_files(folder)
    meta, gt, labels = files.meta, files.ground_truth, files.labels
    try:
        parts = meta["parts"]
        fps, prompt, sample_id = float(meta["fps"]), str(meta["prompt"]), str(meta["id"])
        floor = float(meta["scene"]["floor_height"])
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{folder / 'meta.json'}: missing or malformed field {exc}") from None
    ground_truth = articulation_ground_truth(gt, parts, files.depth, labels)
    try:
        return Sample(
            id=sample_id,
            video=files.rgb,
            fps=fps,
            camera=files.camera,
            masks=Masks(object=labels > 0),
            canonical_object=files.canonical,
            prompt=prompt,
            scene=Scene(floor_height=floor),
            ground_truth=ground_truth,
            provenance=dict(meta.get("provenance", {})),
        )
    except ValidationError as exc:
        raise DatasetError(f"{folder}: {exc}") from None


def _read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import trimesh

    if not path.is_file():
        raise DatasetError(f"{path}: missing")
    try:
        mesh = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types on corrupt files
        raise DatasetError(f"{path}: unreadable mesh ({exc})") from None
    colors = np.asarray(mesh.visual.vertex_colors)[:, :3].astype(np.uint8)
    return np.asarray(mesh.vertices, np.float32), np.asarray(mesh.faces, np.int32), colors


def read_npz(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The arrays of an npz file that must hold ``keys``; a missing or corrupt file raises DatasetError."""
    return _npz(path, keys)


def _npz(path: Path, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    try:
        data = load_npz(path)
    except ValidationError as exc:
        raise DatasetError(str(exc)) from None
    missing = [k for k in keys if k not in data]
    if missing:
        raise DatasetError(f"{path}: missing arrays {missing}")
    return data


def set_folder(root: Path, name: str, seed: int) -> Path:
    """``<root>/<name>/seed-<seed>``: where a synthetic dataset's set of one seed lives."""
    return Path(root) / name / f"seed-{seed}"


def manifest_digest(manifest: dict[str, Any]) -> str:
    """Hash of a manifest's sample list and versions (identifies the data in run configs)."""
    core = {
        k: manifest[k]
        for k in ("dataset", "format_version", "generator_version", "seed", "config", "samples")
    }
    return hashlib.sha256(json.dumps(core, sort_keys=True).encode()).hexdigest()[:12]


def write_set(
    folder: Path,
    make_jobs: Callable[[Path, int | None], list[Any]],
    write_one: Callable[[Any], Any],
    workers: int,
    manifest: Callable[[list[Any], float], dict[str, Any]],
    description: str,
    show_progress: bool = True,
) -> Path:
    """Write a generated set into ``folder`` all at once: samples in parallel, manifest last, then a rename.

    The samples go into a sibling ``<folder>.partial``; when every sample and the manifest (with its
    ``digest``, :func:`manifest_digest`) are written, it replaces ``folder`` (an old set is moved aside
    first and removed after), so an interrupted generation never leaves a half set that looks valid.

    Args:
        folder: the set folder, ``<root>/<dataset>/seed-<seed>``.
        make_jobs: ``make_jobs(partial, render_threads)`` → the jobs, one per sample, written into
            ``partial``; ``render_threads`` is 1 with several workers (processes scale where the
            renderer's threads do not), None with one (let the renderer use the cores).
        write_one: writes one job's sample and returns what the manifest needs (picklable).
        workers: processes (1: in this process).
        manifest: ``manifest(results, seconds)`` → the manifest without its digest.
        description: progress-bar text.
        show_progress: progress bar on stderr.

    Returns:
        ``folder``.
    """
    import multiprocessing
    import shutil
    import time
    from concurrent.futures import ProcessPoolExecutor

    from arthoi_bench.runner import progress_bar

    partial = folder.with_name(folder.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    start = time.perf_counter()
    jobs = make_jobs(partial, 1 if workers > 1 else None)
    if workers == 1:
        results = [write_one(job) for job in progress_bar(jobs, description, len(jobs), show_progress)]
    else:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            results = list(progress_bar(pool.map(write_one, jobs), description, len(jobs), show_progress))
    document = manifest(results, round(time.perf_counter() - start, 1))
    document["digest"] = manifest_digest(document)
    atomic_write_json(partial / "manifest.json", document)
    if folder.exists():
        old = folder.with_name(folder.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        folder.rename(old)
        partial.rename(folder)
        shutil.rmtree(old, ignore_errors=True)
    else:
        partial.rename(folder)
    return folder
