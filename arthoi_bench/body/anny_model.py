"""The ``"anny"`` body model: Anny (PyPI ``anny`` ≥ 0.6.2, Apache-2.0; ships its assets, runs offline).

Parameters (``HumanMotion.params``; float, per frame):
    transl: (T, 3) metres, world z-up: where the pelvis (the head of Anny's ``root`` bone) is.
    global_orient: (T, 3) axis-angle, radians, world: rotation of the whole body about the pelvis.
    pose: (T, 21, 3) axis-angle, radians: one rotation per :data:`POSE_JOINTS` entry (the SMPL-X body
        joints 1–21, in SMPL-X ``body_pose`` order), applied to the Anny bones of :data:`POSE_BONES`.

Constants (``HumanMotion.constants``):
    phenotype: optional (6,) in [0, 1], :data:`PHENOTYPE_LABELS` order (gender, age, muscle, weight, height,
        proportions); 0.5 each when absent.

Frames: Anny's own frame is the toolkit's: z-up, forward −y, the body's left at +x, metres. With all
parameters zero the body stands in Anny's rest A-pose with the pelvis at the origin (the soles about
0.87 m below it for the default phenotype).

Rotations follow anny's ``"local-ref"`` parametrisation, which is SMPL-X's convention: a rotation turns its
bone and everything below it about the bone's head, in axes aligned with the world axes of the rest pose
and carried along by the rotations of the parents. Bones outside :data:`POSE_BONES` (twist bones, the
two lowest spine bones, the fingers) stay at rest. The ``left_foot``/``right_foot`` rotation turns each of
the five toe-base bones about its own head.

Joints (:data:`~arthoi_bench.body.CANONICAL_JOINTS` order): heads of the Anny bones in
:data:`JOINT_BONES` (the mean of the five toe-base heads for ``left_foot``/``right_foot``); heels and big
toes (:data:`KEYPOINT_JOINTS`) come from anny's shipped COCO-WholeBody keypoint regressor (linear blends
of surface vertices: the same OpenPose-style foot keypoints SMPL-X takes from single vertices).

Vertex sets (:meth:`AnnyBody.vertex_sets`): vertices whose largest skinning weight belongs to a bone of
the ``wrist.L/R`` subtree (hand: 1,602 vertices per side) or the ``foot.L/R`` subtree (foot and toes:
1,068 per side).

Cache: the first build of the model takes about a minute (two cores) and writes about 830 MB of
safetensors into the cache folder (:func:`anny_cache_dir`); later builds load it in about 2 s. The built
model is kept per process (:func:`load_anny`) and computes in float64.
"""

from __future__ import annotations

import functools
import importlib.util
import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from arthoi_bench.api.errors import BodyModelError, ValidationError
from arthoi_bench.api.validation import check_array
from arthoi_bench.body import CANONICAL_JOINTS, JOINT_INDEX

if TYPE_CHECKING:
    import torch

_log = logging.getLogger(__name__)

INSTALL_HINT = "pip install 'anny>=0.6.2' (or pip install -e '.[body]'; install torch==2.13.0 first)"
#: Anny's default topology.
N_VERTICES = 13718
PHENOTYPE_LABELS: tuple[str, ...] = ("gender", "age", "muscle", "weight", "height", "proportions")
#: Canonical joints with a pose rotation: the SMPL-X body joints 1–21 (``body_pose`` order).
POSE_JOINTS: tuple[str, ...] = CANONICAL_JOINTS[1:22]
_TOE_BASES = ("toe1-1", "toe2-1", "toe3-1", "toe4-1", "toe5-1")
#: Anny bones turned by each :data:`POSE_JOINTS` rotation.
POSE_BONES: tuple[tuple[str, ...], ...] = (
    ("upperleg01.L",), ("upperleg01.R",), ("spine03",), ("lowerleg01.L",), ("lowerleg01.R",), ("spine02",),
    ("foot.L",), ("foot.R",), ("spine01",), tuple(f"{toe}.L" for toe in _TOE_BASES),
    tuple(f"{toe}.R" for toe in _TOE_BASES), ("neck01",), ("clavicle.L",), ("clavicle.R",), ("head",),
    ("upperarm01.L",), ("upperarm01.R",), ("lowerarm01.L",), ("lowerarm01.R",), ("wrist.L",), ("wrist.R",),
)  # fmt: skip
#: Canonical joint → the Anny bones whose head (the mean of the heads) is the joint.
JOINT_BONES: dict[str, tuple[str, ...]] = {
    "pelvis": ("root",),
    **dict(zip(POSE_JOINTS, POSE_BONES, strict=True)),
    "left_middle1": ("finger3-1.L",),
    "right_middle1": ("finger3-1.R",),
}
#: Canonical joints taken from anny's COCO-WholeBody keypoint regressor (labels of the same name).
KEYPOINT_JOINTS: tuple[str, ...] = ("left_heel", "right_heel", "left_big_toe", "right_big_toe")
#: Vertex set → the bone whose subtree claims it (by each vertex's largest skinning weight).
VERTEX_SET_BONES: dict[str, str] = {
    "left_hand": "wrist.L", "right_hand": "wrist.R", "left_foot": "foot.L", "right_foot": "foot.R",
}  # fmt: skip
_CHUNK_FRAMES = 256


def anny_cache_dir(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """The Anny cache folder: ``cache_dir``, else ``$ANNY_CACHE_DIR``, else ``~/.cache/arthoi-bench/anny``.

    Resolved at call time, so setting the variable after ``import anny`` still works (anny itself reads it
    only once, at import; :func:`load_anny` passes the folder to anny explicitly).
    """
    if cache_dir is not None:
        return Path(cache_dir).expanduser()
    env = os.environ.get("ANNY_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "arthoi-bench" / "anny"


@dataclass(frozen=True, eq=False)
class AnnyAssets:
    """The built Anny model and the index data of the toolkit's mapping (read-only, shared in the process).

    Attributes:
        model: the ``anny.Anny`` module (default rig and topology, float64, "local-ref" pose parameters).
        pose_bones: (N,) long: Anny bone index of every bone in :data:`POSE_BONES`, flattened.
        pose_slots: (N,) long: the :data:`POSE_JOINTS` slot that turns each of ``pose_bones``.
        head_weights: (28, B) float64: canonical joint = ``head_weights @ bone heads`` (keypoint rows zero).
        keypoint_weights: (4, V) float64: :data:`KEYPOINT_JOINTS` = ``keypoint_weights @ vertices``.
        keypoint_scatter: (28, 4) float64 one-hot: places the keypoints at their canonical rows.
        faces: (F, 3) int64 triangles.
        vertex_sets: name → sorted (n,) int64 vertex indices (:data:`VERTEX_SET_BONES`).
    """

    model: Any
    pose_bones: torch.Tensor
    pose_slots: torch.Tensor
    head_weights: torch.Tensor
    keypoint_weights: torch.Tensor
    keypoint_scatter: torch.Tensor
    faces: np.ndarray
    vertex_sets: dict[str, np.ndarray]


def _subtree(parents: list[int], root: int) -> set[int]:
    """Indices of ``root`` and all its descendants in a parent list."""
    members, grown = {root}, True
    while grown:
        new = {bone for bone, parent in enumerate(parents) if parent in members} - members
        members |= new
        grown = bool(new)
    return members


@functools.lru_cache(maxsize=2)
def load_anny(cache_dir: str) -> AnnyAssets:
    """Build (first time: ~1 min, ~830 MB written to ``cache_dir``) or load the Anny model, once per process.

    Args:
        cache_dir: the anny cache folder (:func:`anny_cache_dir`).

    Raises:
        BodyModelError: anny (or torch) is not installed.
    """
    try:
        import anny
        import anny.paths
        import torch
    except ImportError as error:
        raise BodyModelError(f"body model 'anny' needs the anny package ({error}); {INSTALL_HINT}") from error
    path = Path(cache_dir)
    if not any(path.glob("v*/*.safetensors")):
        _log.warning("building the Anny model into %s once (about a minute, ~830 MB)", path)
    anny.paths.set_anny_cache_path(path)
    model = anny.Anny(pose_parameterization="local-ref")
    labels: list[str] = list(model.bone_labels)
    parents = [int(p) for p in model.bone_parents]
    dtype = model.dtype

    pose_bones, pose_slots = [], []
    for slot, bones in enumerate(POSE_BONES):
        pose_bones += [labels.index(bone) for bone in bones]
        pose_slots += [slot] * len(bones)
    head_weights = torch.zeros(len(CANONICAL_JOINTS), len(labels), dtype=dtype)
    for joint, bones in JOINT_BONES.items():
        for bone in bones:
            head_weights[JOINT_INDEX[joint], labels.index(bone)] = 1.0 / len(bones)
    regressor = anny.KeypointsRegressor.coco(model, labels=list(KEYPOINT_JOINTS))
    # The shipped weights sum to 1 only to float32 precision: renormalised, keypoints follow translations.
    keypoint_weights = regressor.regression_weights.to(dtype)
    keypoint_weights = keypoint_weights / keypoint_weights.sum(dim=1, keepdim=True)
    keypoint_scatter = torch.zeros(len(CANONICAL_JOINTS), len(KEYPOINT_JOINTS), dtype=dtype)
    for k, joint in enumerate(KEYPOINT_JOINTS):
        keypoint_scatter[JOINT_INDEX[joint], k] = 1.0

    weights, indices = model.vertex_bone_weights, model.vertex_bone_indices
    dominant = indices.gather(1, weights.argmax(dim=1, keepdim=True))[:, 0].cpu().numpy()
    vertex_sets = {}
    for name, bone in VERTEX_SET_BONES.items():
        members = sorted(_subtree(parents, labels.index(bone)))
        vertex_sets[name] = np.flatnonzero(np.isin(dominant, members)).astype(np.int64)
    faces = model.faces if model.faces.shape[-1] == 3 else model.get_triangular_faces()
    return AnnyAssets(
        model=model,
        pose_bones=torch.tensor(pose_bones, dtype=torch.long),
        pose_slots=torch.tensor(pose_slots, dtype=torch.long),
        head_weights=head_weights,
        keypoint_weights=keypoint_weights,
        keypoint_scatter=keypoint_scatter,
        faces=faces.detach().cpu().numpy().astype(np.int64),
        vertex_sets=vertex_sets,
    )


class AnnyBody:
    """The ``"anny"`` body model (module docstring: parameters, frames, joints, vertex sets, cache).

    Args:
        cache_dir: anny cache folder; default :func:`anny_cache_dir` (``$ANNY_CACHE_DIR`` or
            ``~/.cache/arthoi-bench/anny``). The model is built on first use, not here.

    Raises:
        BodyModelError: anny, roma or torch is not installed (with the ``pip install`` to run).
    """

    name = "anny"

    def __init__(self, cache_dir: str | os.PathLike[str] | None = None) -> None:
        missing = [pkg for pkg in ("torch", "anny", "roma") if importlib.util.find_spec(pkg) is None]
        if missing:
            raise BodyModelError(f"body model 'anny' needs {', '.join(missing)}: {INSTALL_HINT}")
        self.cache_dir = anny_cache_dir(cache_dir)

    @property
    def assets(self) -> AnnyAssets:
        """The built model and index data (built or loaded on first access, then shared)."""
        return load_anny(str(self.cache_dir))

    def faces(self, constants: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """(27420, 3) int64 triangles (the same for every phenotype)."""
        return self.assets.faces

    def vertex_sets(self) -> dict[str, np.ndarray]:
        """``left_hand``, ``right_hand``, ``left_foot``, ``right_foot`` → sorted int64 vertex indices."""
        return dict(self.assets.vertex_sets)

    def forward_torch(
        self,
        transl: torch.Tensor,
        global_orient: torch.Tensor,
        pose: torch.Tensor,
        phenotype: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Differentiable forward pass (inputs are cast to float64; gradients flow to every input).

        Args:
            transl: (T, 3) pelvis position, metres, world z-up.
            global_orient: (T, 3) axis-angle root rotation about the pelvis, radians.
            pose: (T, 21, 3) axis-angle rotations of :data:`POSE_JOINTS`, radians.
            phenotype: (6,) or (T, 6) in [0, 1], :data:`PHENOTYPE_LABELS` order; None = 0.5 each.

        Returns:
            vertices (T, 13718, 3) and joints (T, 28, 3) in :data:`~arthoi_bench.body.CANONICAL_JOINTS`
            order, float64 tensors, world z-up metres.

        Raises:
            ValidationError: inputs of the wrong shapes.
        """
        import roma
        import torch

        n_frames = transl.shape[0]
        expected = {"transl": (n_frames, 3), "global_orient": (n_frames, 3)}
        expected["pose"] = (n_frames, len(POSE_JOINTS), 3)
        for name, value in (("transl", transl), ("global_orient", global_orient), ("pose", pose)):
            if tuple(value.shape) != expected[name]:
                raise ValidationError(
                    f"body model 'anny': '{name}' has shape {tuple(value.shape)}, expected {expected[name]}"
                )
        assets = self.assets
        model = assets.model
        dtype, device = model.dtype, model.device
        transl, global_orient, pose = (
            x.to(dtype=dtype, device=device) for x in (transl, global_orient, pose)
        )
        if phenotype is None:
            phenotype = torch.full((1, len(PHENOTYPE_LABELS)), 0.5, dtype=dtype, device=device)
        phenotype = phenotype.to(dtype=dtype, device=device).reshape(-1, len(PHENOTYPE_LABELS))

        # Homogeneous per-bone deltas: identity except the root ([R | transl]) and the posed bones.
        deltas = torch.eye(4, dtype=dtype, device=device).expand(n_frames, model.bone_count, 4, 4).clone()
        deltas[:, 0, :3, :3] = roma.rotvec_to_rotmat(global_orient)
        deltas[:, 0, :3, 3] = transl
        deltas[:, assets.pose_bones, :3, :3] = roma.rotvec_to_rotmat(pose)[:, assets.pose_slots]
        out = model(pose_parameters=deltas, phenotype_kwargs=phenotype)
        vertices = out["vertices"]
        heads = out["bone_poses"][..., :3, 3]
        keypoints = torch.einsum("kv,tvd->tkd", assets.keypoint_weights, vertices)
        joints = torch.einsum("jb,tbd->tjd", assets.head_weights, heads) + torch.einsum(
            "jk,tkd->tjd", assets.keypoint_scatter, keypoints
        )
        return vertices, joints

    def forward(
        self, params: Mapping[str, np.ndarray], constants: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """The protocol's numpy forward: vertices (T, 13718, 3) and joints (T, 28, 3), float64, world z-up.

        Raises:
            ValidationError: a missing parameter, a bad shape or a phenotype outside [0, 1].
        """
        import torch

        where = "body model 'anny'"
        for key in ("transl", "global_orient", "pose"):
            if key not in params:
                raise ValidationError(f"{where}: human_motion.params needs '{key}'")
        sizes: dict[str, int] = {}
        transl = check_array(where, "params.transl", params["transl"], ("T", 3), "f", sizes)
        orient = check_array(where, "params.global_orient", params["global_orient"], ("T", 3), "f", sizes)
        pose = check_array(where, "params.pose", params["pose"], ("T", len(POSE_JOINTS), 3), "f", sizes)
        phenotype = None
        if "phenotype" in constants:
            value = np.asarray(constants["phenotype"])
            phenotype = check_array(where, "constants.phenotype", value, (len(PHENOTYPE_LABELS),), "fiu")
            phenotype = phenotype.astype(np.float64)
            if (phenotype < 0).any() or (phenotype > 1).any():
                raise ValidationError(
                    f"{where}: field 'constants.phenotype' must lie in [0, 1], got {phenotype.tolist()}"
                )
        vertices, joints = [], []
        with torch.no_grad():
            pheno = None if phenotype is None else torch.from_numpy(phenotype)
            for start in range(0, len(transl), _CHUNK_FRAMES):
                part = slice(start, start + _CHUNK_FRAMES)
                v, j = self.forward_torch(
                    torch.from_numpy(np.asarray(transl[part], np.float64)),
                    torch.from_numpy(np.asarray(orient[part], np.float64)),
                    torch.from_numpy(np.asarray(pose[part], np.float64)),
                    pheno,
                )
                vertices.append(v.cpu().numpy())
                joints.append(j.cpu().numpy())
        return np.concatenate(vertices), np.concatenate(joints)


__all__ = [
    "INSTALL_HINT",
    "JOINT_BONES",
    "KEYPOINT_JOINTS",
    "N_VERTICES",
    "PHENOTYPE_LABELS",
    "POSE_BONES",
    "POSE_JOINTS",
    "VERTEX_SET_BONES",
    "AnnyAssets",
    "AnnyBody",
    "anny_cache_dir",
    "load_anny",
]
