"""On-disk format of synth-hoi sets (normative description: docs/datasets.md, synth-hoi).

synth-artic's sample folder (:mod:`arthoi_bench.datasets.synth_artic.storage`), with a human:

```
<sample-id>/
  meta.json            + "human": {body_model "anny", label 255, hand, phases}
  rgb/ depth/ …        as synth-artic (depth includes the human)
  labels/00000.png …   0 background and floor, 1 + k part k, 255 the human        (ground truth)
  canonical_object.ply, canonical_points.npz                                      (input)
  ground_truth.npz     synth-artic's arrays + contact_frames (T,) bool, grasp_points (T, 3),
                       foot_contacts (T, 4) bool, prior_depth_error (), prior_hand_offset (3,)
  human_motion.npz     GT Anny parameters: transl (T, 3), global_orient (T, 3), pose (T, 21, 3),
                       phenotype (6,)                                               (ground truth)
  pose_prior.npz       the prior: transl, global_orient, pose, phenotype, foot_contacts (T, 4) bool (input)
```

``meta.json`` is written last. The loader (:func:`read_hoi_sample`) checks every file and array (shapes,
dtypes, finiteness, frame counts) and names the file and field in its errors.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api import DatasetError, Masks, PosePrior, Sample, Scene, ValidationError
from arthoi_bench.api.validation import check_array
from arthoi_bench.body.anny_model import PHENOTYPE_LABELS, POSE_JOINTS
from arthoi_bench.datasets.synth_artic.storage import (
    articulation_ground_truth,
    read_npz,
    read_sample_files,
    write_sample,
)
from arthoi_bench.fileio import atomic_save_npz

FORMAT = "arthoi-bench/synthetic-hoi-set"
FORMAT_VERSION = 1
HUMAN_LABEL = 255
_GT_KEYS = (
    "part_transforms",
    "joint_states",
    "point_part_labels",
    "vertex_part_labels",
    "contact_frames",
    "grasp_points",
    "foot_contacts",
)
_BODY_KEYS = ("transl", "global_orient", "pose", "phenotype")


def write_hoi_sample(
    folder: Path,
    meta: dict[str, Any],
    human_motion: dict[str, np.ndarray],
    pose_prior: dict[str, np.ndarray],
    **arrays: Any,
) -> None:
    """Write one sample folder: the body files first, then synth-artic's files with ``meta.json`` last.

    Args:
        folder: the sample folder.
        meta: JSON-able metadata (``format`` is set here).
        human_motion: GT Anny parameters (``transl``, ``global_orient``, ``pose``, ``phenotype``).
        pose_prior: the prior's parameters and ``foot_contacts``.
        **arrays: the arguments of :func:`~arthoi_bench.datasets.synth_artic.storage.write_sample`.
    """
    folder.mkdir(parents=True, exist_ok=True)
    atomic_save_npz(folder / "human_motion.npz", {k: np.asarray(human_motion[k]) for k in _BODY_KEYS})
    atomic_save_npz(
        folder / "pose_prior.npz", {k: np.asarray(pose_prior[k]) for k in (*_BODY_KEYS, "foot_contacts")}
    )
    write_sample(folder, {**meta, "format": FORMAT, "format_version": FORMAT_VERSION}, **arrays)


def _body_arrays(path: Path, keys: tuple[str, ...], sizes: dict[str, int]) -> dict[str, np.ndarray]:
    """The Anny arrays of one npz, checked against the sample's frame count (errors name file and field)."""
    data = read_npz(path, keys)
    shapes = {
        "transl": ("T", 3),
        "global_orient": ("T", 3),
        "pose": ("T", len(POSE_JOINTS), 3),
        "phenotype": (len(PHENOTYPE_LABELS),),
        "foot_contacts": ("T", 4),
    }
    try:
        for key in keys:
            check_array(str(path), key, data[key], shapes[key], "b" if key == "foot_contacts" else "f", sizes)
    except ValidationError as exc:
        raise DatasetError(str(exc)) from None
    phenotype = data["phenotype"]
    if (phenotype < 0).any() or (phenotype > 1).any():
        raise DatasetError(f"{path}: field 'phenotype' must lie in [0, 1], got {phenotype.tolist()}")
    return data


def read_hoi_sample(folder: Path) -> Sample:
    """Load one synth-hoi sample folder, checking every file; errors name the file and field."""
    files = read_sample_files(folder, _GT_KEYS, FORMAT, FORMAT_VERSION)
    meta, gt, labels = files.meta, files.ground_truth, files.labels
    meta_path = folder / "meta.json"
    try:
        parts = meta["parts"]
        fps, prompt, sample_id = float(meta["fps"]), str(meta["prompt"]), str(meta["id"])
        floor = float(meta["scene"]["floor_height"])
        body_model = str(meta["human"]["body_model"])
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{meta_path}: missing or malformed field {exc}") from None
    sizes = {"T": int(meta["n_frames"])}
    gt_path = folder / "ground_truth.npz"
    try:
        check_array(str(gt_path), "contact_frames", gt["contact_frames"], ("T",), "b", sizes)
        check_array(str(gt_path), "grasp_points", gt["grasp_points"], ("T", 3), "f", sizes)
        check_array(str(gt_path), "foot_contacts", gt["foot_contacts"], ("T", 4), "b", sizes)
    except ValidationError as exc:
        raise DatasetError(str(exc)) from None
    motion = _body_arrays(folder / "human_motion.npz", _BODY_KEYS, sizes)
    prior = _body_arrays(folder / "pose_prior.npz", (*_BODY_KEYS, "foot_contacts"), sizes)
    human = labels == HUMAN_LABEL
    part_masks = np.where(human, 0, labels).astype(np.uint8)
    ground_truth = articulation_ground_truth(
        gt, parts, files.depth, part_masks,
        human_motion={
            "body_model": body_model,
            **{k: motion[k].astype(np.float64) for k in ("transl", "global_orient", "pose")},
            "constants": {"phenotype": motion["phenotype"].astype(np.float64)},
        },
        contact_frames=gt["contact_frames"],
    )
    pose_prior = PosePrior(
        body_model=body_model,
        params={k: prior[k].astype(np.float64) for k in ("transl", "global_orient", "pose")},
        foot_contacts=prior["foot_contacts"],
        constants={"phenotype": prior["phenotype"].astype(np.float64)},
    )
    try:
        return Sample(
            id=sample_id,
            video=files.rgb,
            fps=fps,
            camera=files.camera,
            masks=Masks(object=part_masks > 0, human=human),
            canonical_object=files.canonical,
            prompt=prompt,
            scene=Scene(floor_height=floor),
            pose_prior=pose_prior,
            ground_truth=ground_truth,
            provenance=dict(meta.get("provenance", {})),
        )
    except ValidationError as exc:
        raise DatasetError(f"{folder}: {exc}") from None
