"""The ``joint_opt`` ablation: object articulation and human motion optimised together in one stage.

The paper's Table 6 compares its decoupled pipeline (Stage I per frame, then Stage II over all frames) with
"joint optimisation (optimising object articulation and human motion simultaneously)". The paper gives no
more detail; this is the natural reading, built from the same pieces and losses as the two stages:

- **Parameters**: every moving part's pose at every frame t ≥ 1 (an axis-angle ω and a translation v
  about the part's canonical centroid, ``T_k(t) = Tr(c_k) [R(ω) | v] Tr(−c_k)``, starting at the
  identity; ``T_k(0) = I``), each part's per-frame colour gain (with ``colour_gain``), and the body
  parameters (starting at the prior). One Adam over all of them, with Stage I's learning rates for the
  object and Stage II's for the body; the object's gradient is clipped to ``grad_clip`` as in Stage I.
- **Loss** per iteration, on a window of ``human_batch_frames`` consecutive frames (as Stage II):
  Stage II's loss on the window (:func:`~arthoi_bench.methods.arthoi.stage2.human_window_loss`), with
  L_c's object points posed by the *current* object estimate (so L_c moves the object as well as the
  hand), plus Stage I's per-frame object loss (L_r^o + λ_a L_a + λ_tr L_tr,
  :func:`~arthoi_bench.methods.arthoi.stage1.object_frame_loss`) summed over ``joint_render_frames``
  frames drawn from the window (the CPU cannot render every frame of every window), plus λ_s times
  Stage I's constant-velocity L_s summed over the window's consecutive pose triples.
- **Contact targets** depend on the object (contact frames come from T^d changes, lifting from its
  Gaussians): they are derived again from the current estimate every ``joint_target_every`` iterations
  (none at the start, when the object has not moved yet).

There is no warm start from the previous frame and no track re-seeding: those belong to Stage I's
frame-by-frame schedule, which is what this ablation removes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from arthoi_bench.api.result import HumanMotion

if TYPE_CHECKING:
    from torch import Tensor

    from arthoi_bench.api.method import RunContext
    from arthoi_bench.api.sample import Sample
    from arthoi_bench.methods.arthoi.method import ArthoiConfig, TrackBinding
    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud
    from arthoi_bench.methods.arthoi.stage2 import ContactTargets

__all__ = ["JointStageOutput", "part_poses", "run_joint_stage"]


@dataclass(frozen=True)
class JointStageOutput:
    """What the joint stage returns.

    Attributes:
        part_transforms: (K + 1, T, 4, 4) float64, part 0 the static base (identity).
        motion: the body parameters (the prior's body model), or None without a pose prior / human mask.
        targets: the last contact targets, or None without a human.
        loss_curve: (iterations,) total loss per iteration.
    """

    part_transforms: np.ndarray
    motion: HumanMotion | None
    targets: ContactTargets | None
    loss_curve: np.ndarray


def part_poses(omega: Tensor, v: Tensor, centroid: Tensor) -> Tensor:
    """Per-frame poses ``Tr(c) [R(ω_t) | v_t] Tr(−c)`` of one part.

    Args:
        omega: (T, 3) axis-angle rotations, radians.
        v: (T, 3) translations, metres.
        centroid: (3,) the part's canonical centroid, metres.

    Returns:
        (T, 4, 4) canonical → world transforms (differentiable in ``omega`` and ``v``).
    """
    import torch

    from arthoi_bench.methods.arthoi.stage1 import pose_from_increment

    to_c = torch.eye(4, dtype=omega.dtype)
    to_c[:3, 3] = centroid
    from_c = torch.eye(4, dtype=omega.dtype)
    from_c[:3, 3] = -centroid
    return torch.stack([to_c @ pose_from_increment(omega[t], v[t]) @ from_c for t in range(len(omega))])


def _smoothness(poses: Tensor, length_m: float) -> Tensor:
    """Stage I's L_s summed over consecutive triples: ``Σ ‖Δ_t − Δ_{t−1}‖²``, ``Δ_t = T_t T_{t−1}⁻¹``."""
    from arthoi_bench.methods.arthoi.stage1 import _invert

    if len(poses) < 3:
        return poses.sum() * 0.0
    deltas = [poses[t] @ _invert(poses[t - 1]) for t in range(1, len(poses))]
    total = poses.sum() * 0.0
    for t in range(1, len(deltas)):
        diff = deltas[t] - deltas[t - 1]
        total = total + (diff[:3, :3] ** 2).sum() + ((diff[:3, 3] / length_m) ** 2).sum()
    return total


def _posed_points(points: Tensor, labels: np.ndarray, poses: Tensor, directions: bool = False) -> Tensor:
    """Object points posed per frame, differentiable in the poses.

    Args:
        points: (Q, 3) canonical points, metres (or unit directions, with ``directions``).
        labels: (Q,) their parts, 0 (static: unmoved) … K.
        poses: (K, B, 4, 4) the moving parts' transforms at B frames.
        directions: rotate only (normals), no translation.

    Returns:
        (B, Q, 3) world points (or directions).
    """
    import torch

    out = points[None].expand(poses.shape[1], -1, -1)
    for k in range(poses.shape[0]):
        on_part = torch.as_tensor(labels == k + 1)
        moved = torch.einsum("bij,qj->bqi", poses[k, :, :3, :3], points)
        if not directions:
            moved = moved + poses[k, :, None, :3, 3]
        out = torch.where(on_part[None, :, None], moved, out)
    return out


def run_joint_stage(
    sample: Sample,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    binding: TrackBinding,
    pairs: np.ndarray | None,
    config: ArthoiConfig,
    ctx: RunContext,
) -> JointStageOutput:
    """Optimise the moving parts' poses and (with a pose prior and human masks) the body together.

    Args:
        sample: the sample's inputs (video, masks, camera, pose prior).
        cloud: canonical object Gaussians.
        part_of_gaussian: (N,) int part of each Gaussian, 0 static, 1 … K moving (K ≥ 1).
        binding: the L_tr tracks (frame-0 points through the video) and their Gaussians.
        pairs: (E, 2) (dynamic, static) binding pairs over Gaussians, or None.
        config: the method's options (Stage I and Stage II weights, ``joint_*`` settings).
        ctx: run context (``rng`` draws the windows, L_c's points and the human Gaussians).

    Returns:
        The object's transforms, the body parameters and the loss curve.
    """
    import torch

    from arthoi_bench.methods.arthoi.human_stage import human_contact_targets, prepare_human
    from arthoi_bench.methods.arthoi.method import stage1_config, stage2_config
    from arthoi_bench.methods.arthoi.object_gaussians import gaussian_normals
    from arthoi_bench.methods.arthoi.stage1 import CloudTensors, _project, frame_terms, object_frame_loss
    from arthoi_bench.methods.arthoi.stage2 import (
        HumanLossTensors,
        Stage2Problem,
        frame_windows,
        human_window_loss,
    )
    from arthoi_bench.render.gaussians import transform_gaussians

    s1 = stage1_config(config)  # its loss weights and rates: no joint prior, slide or hinge here
    s2 = stage2_config(config, int(ctx.rng.integers(2**31)))
    rng = np.random.default_rng(s2.seed)
    part = np.asarray(part_of_gaussian, dtype=np.int64)
    n_parts, n_frames = int(part.max()), sample.n_frames
    camera = sample.camera
    tensors = CloudTensors.from_cloud(cloud)
    means64 = tensors.means.to(torch.float64)
    masks = [torch.as_tensor(part == k) for k in range(1, n_parts + 1)]
    centroids = [means64[m].mean(dim=0) for m in masks]
    world2cam = torch.as_tensor(np.asarray(camera.world2cam), dtype=torch.float64)
    k_full = torch.as_tensor(np.asarray(camera.K), dtype=torch.float64)

    human = normals64 = None
    if config.human_stage and sample.pose_prior is not None and sample.masks.human is not None:
        human = prepare_human(sample, part, s2, ctx.rng, config.human_gaussians, backend=config.backend)
        normals64 = torch.as_tensor(gaussian_normals(sample, cloud), dtype=torch.float64)
    occluders = None
    if s1.occluder_aware and sample.masks.human is not None:
        from arthoi_bench.methods.common.point_tracking import dilate_masks

        occluders = dilate_masks(sample.masks.human, 1.0)

    # Per (part, frame) targets; the crop box is the frame's object mask ∪ the canonical projection.
    uv_canonical = _project(means64, world2cam, k_full).numpy()
    pairs_of: list[np.ndarray | None] = [None] * n_parts
    if pairs is not None and len(pairs):
        pairs_of = [pairs[part[pairs[:, 0]] == k] for k in range(1, n_parts + 1)]
    terms = [
        [
            frame_terms(
                tensors, masks[k], sample.video[t], sample.masks.object[t], binding.tracks[t],
                binding.gaussians, None, pairs_of[k], camera, s1, uv_canonical, None,
                None if occluders is None else occluders[t],
            )  # fmt: skip
            for t in range(n_frames)
        ]
        for k in range(n_parts)
    ]

    omega = torch.zeros((n_parts, n_frames - 1, 3), dtype=torch.float64, requires_grad=True)
    trans = torch.zeros((n_parts, n_frames - 1, 3), dtype=torch.float64, requires_grad=True)
    object_params = [omega, trans]
    groups: list[dict[str, Any]] = [
        {"params": [omega], "lr": s1.lr_rotation}, {"params": [trans], "lr": s1.lr_translation}
    ]  # fmt: skip
    gain = None
    if s1.colour_gain:
        gain = torch.ones((n_parts, n_frames, 3), dtype=torch.float64, requires_grad=True)
        groups.append({"params": [gain], "lr": s1.lr_gain})
    prior_params = body_params = None
    if human is not None:
        prior_params = {
            n: torch.as_tensor(np.asarray(v), dtype=torch.float64)
            for n, v in sample.pose_prior.params.items()
        }
        body_params = {n: p.clone().requires_grad_(True) for n, p in prior_params.items()}
        for n, p in body_params.items():
            groups.append({"params": [p], "lr": s2.lr_root if n in human.root_names else s2.lr_pose})
    optimiser = torch.optim.Adam(groups)

    def all_poses() -> Tensor:
        """(K, T, 4, 4) current poses, frame 0 the identity."""
        eye = torch.eye(4, dtype=torch.float64)[None]
        return torch.stack([
            torch.cat([eye, part_poses(omega[k], trans[k], centroids[k])]) for k in range(n_parts)
        ])  # fmt: skip

    def current_transforms() -> np.ndarray:
        with torch.no_grad():
            moving = all_poses().numpy()
        return np.concatenate([np.broadcast_to(np.eye(4), (1, n_frames, 4, 4)), moving])

    window = n_frames if config.human_batch_frames <= 0 else min(config.human_batch_frames, n_frames)
    n_render = max(1, min(config.joint_render_frames, window))
    targets = problem = loss_tensors = None
    collision = None
    if human is not None and len(human.collision_gaussians):
        collision = torch.as_tensor(human.collision_gaussians)
    history: list[float] = []
    windows = frame_windows(n_frames, window, config.joint_iterations, rng, config.human_window_schedule)
    for iteration, frames in ctx.track(
        enumerate(windows), "arthoi joint stage", total=config.joint_iterations
    ):
        if human is not None and iteration % config.joint_target_every == 0:
            targets = human_contact_targets(
                sample, human, cloud, part, current_transforms(), config.backend,
                max_lift_m=config.contact_max_lift_m, lift_from_hand=config.kinematic_surface,
                hand_margin_m=config.contact_hand_margin_m, hold=config.contact_hold,
                hold_weight_m=config.contact_hold_weight_m,
            )
            problem = Stage2Problem(
                body=human.body, prior=sample.pose_prior.params, root_names=human.root_names, targets=targets,
                foot_vertices=human.feet, foot_contacts=human.foot_contacts, hand_vertices=human.hands,
                render_loss=human.render_loss, joint_vertices=human.joint_vertices,
            )  # fmt: skip
            loss_tensors = HumanLossTensors.of(problem)
        start, stop = int(frames[0]), int(frames[-1]) + 1
        optimiser.zero_grad()
        poses = all_poses()  # (K, T, 4, 4)
        loss = poses.sum() * 0.0
        for t in np.sort(rng.choice(frames, size=min(n_render, len(frames)), replace=False)):
            for k in range(n_parts):
                means, quats = tensors.means, tensors.quats
                for j in range(n_parts):  # the other moving parts where they are now
                    if j != k:
                        pose_j = poses[j, t].to(means.dtype)
                        means, quats = transform_gaussians(means, quats, pose_j, masks[j])
                view = CloudTensors(means, quats, tensors.scales, tensors.opacities, tensors.colors)
                colours = tensors.colors
                if gain is not None:
                    on_part = masks[k][:, None].to(colours.dtype)
                    colours = colours * (1 + on_part * (gain[k, t].to(colours.dtype) - 1))
                loss = loss + object_frame_loss(
                    poses[k, t], view, masks[k], colours, terms[k][t], world2cam, k_full, s1
                )
        if s1.use_Ls:
            for k in range(n_parts):
                loss = loss + s1.lambda_s * _smoothness(poses[k, frames], s1.smooth_length_m)
        if human is not None:
            batch = {n: p[start:stop] for n, p in body_params.items()}
            vertices, joints = human.body(batch)
            object_points = object_normals = None
            if collision is not None:
                labels = part[collision.numpy()]
                object_points = _posed_points(means64[collision], labels, poses[:, frames])
                if s2.collision_signed:
                    object_normals = _posed_points(normals64[collision], labels, poses[:, frames], True)
            loss = loss + human_window_loss(
                problem, batch, {n: p[start:stop] for n, p in prior_params.items()}, frames,
                vertices, joints, s2, loss_tensors, object_points, object_normals,
            )  # fmt: skip
        value = float(loss.detach())
        if not math.isfinite(value):
            ctx.log(f"arthoi joint stage: sample '{sample.id}': loss not finite at iteration {iteration}")
            break
        loss.backward()
        torch.nn.utils.clip_grad_norm_(object_params, s1.grad_clip)
        optimiser.step()
        history.append(value)

    motion = None
    if human is not None:
        refined = {n: p.detach().numpy().copy() for n, p in body_params.items()}
        motion = HumanMotion(sample.pose_prior.body_model, refined, dict(sample.pose_prior.constants))
    return JointStageOutput(current_transforms(), motion, targets, np.asarray(history))
