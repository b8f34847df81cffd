"""Skeleton-only forward kinematics of the Anny body (bone heads, no skinning), differentiable in torch.

The inverse kinematics of synth-hoi needs joint positions hundreds of times per frame; the full body
model (:meth:`arthoi_bench.body.anny_model.AnnyBody.forward_torch`) skins 13,718 vertices each time
(about 14 ms per frame on one thread). The skeleton keeps only the bones on the chains from the root to
the canonical joints and the extra bones (58 of anny's 104: of the fingers only the index, middle and
little-finger bases, of the toes only the bases, no eyes) and runs anny's own forward kinematics on them:
about 3 ms per frame with the backward pass, 15 ms for 60 frames at once (39 ms with all bones). It uses
the same rest skeleton and parameter layout (``transl``, ``global_orient``, ``pose`` (T, 21, 3),
``"local-ref"`` rotations), so its joints equal the first :data:`N_BONE_JOINTS` canonical joints of the
full model (tested): everything up to the middle-finger bases, not the vertex-regressed heels and toes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from arthoi_bench.body import CANONICAL_JOINTS
from arthoi_bench.body.anny_model import JOINT_BONES, PHENOTYPE_LABELS, POSE_BONES, AnnyBody

if TYPE_CHECKING:
    import torch

#: Canonical joints that are bone heads (pelvis … right_middle1): the skeleton returns these.
N_BONE_JOINTS = CANONICAL_JOINTS.index("right_middle1") + 1
#: Default extra bones: the index and little-finger bases of both hands (their line spans the palm).
EXTRA_BONES: tuple[str, ...] = ("finger2-1.L", "finger5-1.L", "finger2-1.R", "finger5-1.R")


class AnnySkeleton:
    """Bone-head joints of one Anny phenotype as a differentiable function of the body parameters.

    Args:
        body: the Anny body model (its built model is shared in the process).
        phenotype: (6,) in [0, 1], :data:`~arthoi_bench.body.anny_model.PHENOTYPE_LABELS` order.
        extra_bones: anny bone labels whose heads :meth:`joints` returns after the canonical joints
            (default :data:`EXTRA_BONES`, the index and little-finger bases that orient the palm).
    """

    def __init__(self, body: AnnyBody, phenotype: np.ndarray, extra_bones: tuple[str, ...] = ()) -> None:
        import torch
        from anny.utils import kinematics

        self.assets = body.assets
        model = self.assets.model
        self.dtype = model.dtype
        pheno = torch.as_tensor(np.asarray(phenotype, np.float64), dtype=self.dtype)
        pheno = pheno.reshape(1, len(PHENOTYPE_LABELS))
        identity = torch.eye(4, dtype=self.dtype).expand(1, model.bone_count, 4, 4).clone()
        with torch.no_grad():
            _, phenotype_in, local_changes, facial = model.get_tensor_inputs(identity, pheno, None, None)
            coefficients = model._get_phenotype_blendshape_coefficients(phenotype_in, local_changes, facial)
            rest = model.get_rest_model(coefficients)["rest_bone_poses"]
        # The bones the canonical joints need, with all their ancestors, in anny's order (parents first).
        labels = list(model.bone_labels)
        parents = [int(p) for p in model.bone_parents]
        extra_bones = extra_bones or EXTRA_BONES
        needed = {labels.index(b) for bones in (*POSE_BONES, *JOINT_BONES.values()) for b in bones}
        needed |= {labels.index(b) for b in extra_bones}
        for bone in list(needed):
            while parents[bone] >= 0:
                bone = parents[bone]
                needed.add(bone)
        keep = sorted(needed)
        position = {bone: i for i, bone in enumerate(keep)}
        self._chain = kinematics.get_kinematic_chain([-1] + [position[parents[b]] for b in keep[1:]])
        self._keep = torch.as_tensor(keep, dtype=torch.long)
        self.rest_bone_poses = rest[:, self._keep]
        reference = model.reference_bone_orientations
        self._reference = None if reference is None else reference[self._keep]
        self._pose_bones = torch.as_tensor(
            [position[int(b)] for b in self.assets.pose_bones], dtype=torch.long
        )
        extra = torch.zeros(len(extra_bones), len(keep), dtype=self.dtype)
        for row, bone in enumerate(extra_bones):
            extra[row, position[labels.index(bone)]] = 1.0
        self.head_weights = torch.cat([self.assets.head_weights[:N_BONE_JOINTS][:, self._keep], extra])
        self.extra_index = {bone: N_BONE_JOINTS + row for row, bone in enumerate(extra_bones)}
        self.n_bones = len(keep)

    def joints(self, transl: torch.Tensor, global_orient: torch.Tensor, pose: torch.Tensor) -> torch.Tensor:
        """Joint positions of the posed skeleton.

        Args:
            transl: (T, 3) pelvis, metres, world z-up.
            global_orient: (T, 3) axis-angle of the body about the pelvis, radians.
            pose: (T, 21, 3) axis-angle of :data:`~arthoi_bench.body.anny_model.POSE_JOINTS`, radians.

        Returns:
            (T, N_BONE_JOINTS + E, 3) float64 world positions of ``CANONICAL_JOINTS[:N_BONE_JOINTS]``, then
            the heads of the E extra bones (row :attr:`extra_index` [label]).
        """
        import roma
        import torch
        from anny.utils import kinematics

        n_frames = transl.shape[0]
        deltas = torch.eye(4, dtype=self.dtype).expand(n_frames, self.n_bones, 4, 4).clone()
        deltas[:, 0, :3, :3] = roma.rotvec_to_rotmat(global_orient.to(self.dtype))
        deltas[:, 0, :3, 3] = transl.to(self.dtype)
        deltas[:, self._pose_bones, :3, :3] = roma.rotvec_to_rotmat(pose.to(self.dtype))[
            :, self.assets.pose_slots
        ]
        rest = self.rest_bone_poses.expand(n_frames, -1, 4, 4)
        _, bone_poses = kinematics.forward_kinematic(self._chain, rest, deltas, "local-ref", self._reference)
        return torch.einsum("jb,tbd->tjd", self.head_weights, bone_poses[..., :3, 3])
