"""On-disk format of synth-rigid sets (normative description: docs/datasets.md, synth-rigid).

A synth-rigid sample folder **is** a synth-hoi sample folder (same ``format``, version, files and
arrays; :func:`~arthoi_bench.datasets.synth_hoi.storage.read_hoi_sample` loads it), plus:

```
<sample-id>/
  scene_mesh.npz       the static table a lifted box stands on (lift samples only): vertices (Vs, 3)
                       float32 metres, faces (Fs, 3) int32                                     (input)
  ground_truth.npz     + hand_grasp_points, hand_middle1_targets, hand_wrist_targets (T, 2, 3)
                       (left, right; NaN for a hand that does not hold), hand_contact_frames (T, 2) bool
  meta.json            + scene.mesh ("scene_mesh.npz" or null), human.hands (the holding hands)
```

**Parts.** The object is one rigid body that only translates. It is stored as synth-hoi stores an
articulated object with one moving part: part 0 an *empty* static base (joint ``fixed``, no points, no
vertices, no pixels), part 1 the whole object with a ``prismatic`` joint along its motion (axis +y for
a push, +z for a lift; pivot the object's centre; joint state = displacement, metres); label 2 in the
label images. The GroundTruth contract (part 0 static) and every articulation metric and baseline then
apply unchanged (docs/datasets.md says why).

``meta.json`` is written last (after the scene mesh). :func:`read_rigid_sample` checks every file and
array and names the file and field in its errors.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api import DatasetError, Sample, Scene, ValidationError
from arthoi_bench.api.validation import check_array
from arthoi_bench.datasets.synth_artic.storage import read_npz
from arthoi_bench.datasets.synth_hoi.storage import FORMAT, FORMAT_VERSION, read_hoi_sample, write_hoi_sample
from arthoi_bench.fileio import atomic_save_npz, read_json

__all__ = ["FORMAT", "FORMAT_VERSION", "SCENE_MESH_FILE", "read_rigid_sample", "write_rigid_sample"]

SCENE_MESH_FILE = "scene_mesh.npz"
#: Per-hand arrays of ``ground_truth.npz`` beyond synth-hoi's: (T, 2, 3) float with NaN for a free hand.
HAND_TARGET_KEYS = ("hand_grasp_points", "hand_middle1_targets", "hand_wrist_targets")


def write_rigid_sample(
    folder: Path,
    meta: dict[str, Any],
    human_motion: dict[str, np.ndarray],
    pose_prior: dict[str, np.ndarray],
    scene_mesh: dict[str, np.ndarray] | None = None,
    **arrays: Any,
) -> None:
    """Write one sample folder: the scene mesh (if any), then synth-hoi's files with ``meta.json`` last.

    Args:
        folder: the sample folder.
        meta: JSON-able metadata (``scene.mesh`` names the scene mesh file or is None).
        human_motion: GT Anny parameters.
        pose_prior: the prior's parameters and ``foot_contacts``.
        scene_mesh: ``vertices`` (Vs, 3) and ``faces`` (Fs, 3) of the static table, or None.
        **arrays: the arguments of :func:`~arthoi_bench.datasets.synth_artic.storage.write_sample`.
    """
    folder.mkdir(parents=True, exist_ok=True)
    if scene_mesh is not None:
        atomic_save_npz(
            folder / SCENE_MESH_FILE,
            {
                "vertices": np.asarray(scene_mesh["vertices"], np.float32),
                "faces": np.asarray(scene_mesh["faces"], np.int32),
            },
        )
    write_hoi_sample(folder, meta, human_motion, pose_prior, **arrays)


def _scene_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    if not path.is_file():
        raise DatasetError(f"{path}: missing (meta.json's scene.mesh names it)")
    data = read_npz(path, ("vertices", "faces"))
    try:
        vertices = check_array(str(path), "vertices", data["vertices"], (None, 3), "f")
        faces = check_array(str(path), "faces", data["faces"], (None, 3), "iu")
    except ValidationError as exc:
        raise DatasetError(str(exc)) from None
    if len(faces) == 0 or faces.min() < 0 or faces.max() >= len(vertices):
        raise DatasetError(f"{path}: field 'faces' is empty or indexes outside the {len(vertices)} vertices")
    return vertices.astype(np.float64), faces.astype(np.int64)


def read_rigid_sample(folder: Path) -> Sample:
    """Load one synth-rigid sample folder, checking every file; errors name the file and field.

    synth-hoi's loader reads what the formats share; this adds the scene mesh (the table) to the
    sample's :class:`Scene` and checks the per-hand arrays.
    """
    sample = read_hoi_sample(folder)
    meta = read_json(folder / "meta.json")
    sizes = {"T": sample.n_frames}
    gt_path = folder / "ground_truth.npz"
    gt = read_npz(gt_path, (*HAND_TARGET_KEYS, "hand_contact_frames"))
    try:
        mesh_name = meta["scene"].get("mesh")
        hands = [str(h) for h in meta["human"]["hands"]]
    except (KeyError, TypeError, AttributeError) as exc:
        raise DatasetError(f"{folder / 'meta.json'}: missing or malformed field {exc}") from None
    if not hands or any(h not in ("left", "right") for h in hands):
        raise DatasetError(
            f"{folder / 'meta.json'}: field 'human.hands' must name left and/or right, got {hands}"
        )
    holding = np.array([h in hands for h in ("left", "right")])
    try:
        check_array(str(gt_path), "hand_contact_frames", gt["hand_contact_frames"], ("T", 2), "b", sizes)
        for key in HAND_TARGET_KEYS:
            check_array(str(gt_path), key, gt[key], ("T", 2, 3), "f", sizes, finite=False)
        if not np.isfinite(gt["hand_grasp_points"][:, holding]).all():
            raise ValidationError(f"{gt_path}: field 'hand_grasp_points' is not finite for a holding hand")
    except ValidationError as exc:
        raise DatasetError(str(exc)) from None
    if mesh_name is None:
        return sample
    vertices, faces = _scene_mesh(folder / str(mesh_name))
    scene = Scene(floor_height=sample.scene.floor_height, mesh_vertices=vertices, mesh_faces=faces)
    try:
        return dataclasses.replace(sample, scene=scene)
    except ValidationError as exc:
        raise DatasetError(f"{folder}: {exc}") from None
