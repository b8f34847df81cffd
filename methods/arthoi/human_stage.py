"""Stage II on a sample: from the pose prior and the Stage I object to refined body parameters.

Glue between a :class:`~arthoi_bench.api.sample.Sample` (video, masks, camera, pose prior), the object
Stage I recovered (Gaussians, their parts, the parts' transforms) and the pieces of
:mod:`~arthoi_bench.methods.arthoi.stage2` and :mod:`~arthoi_bench.methods.arthoi.human_gaussians`:

1. the prior's vertices and joints through its body model (the toolkit's, as for every method);
2. the reconstructed object's silhouette per frame (a render of its Gaussians at their Stage I poses);
3. the contact targets (:func:`~arthoi_bench.methods.arthoi.stage2.derive_contact_targets`) for the hand
   joints (wrists and middle-finger bases);
4. human Gaussians fitted to frame 0 for L_r^h;
5. with ``collision_mesh`` (default), the canonical mesh posed by Stage I for L_c
   (:class:`~arthoi_bench.methods.arthoi.mesh_collision.MeshCollider`, :func:`object_collider`);
6. :func:`~arthoi_bench.methods.arthoi.stage2.run_stage2` over the body model's differentiable path.

Body models with a differentiable path: ``anny`` (``transl``, ``global_orient``, ``pose``; constant
``phenotype``), ``smplx`` (``transl``, ``global_orient``, ``body_pose``; constant ``betas``), and any
registered body model with a ``forward_params_torch(params, constants) → (vertices, joints)`` method (and
optionally ``root_params``, the names of its root parameters). The prior's
per-joint confidence is not known for a synthetic or GVHMR prior: every projected hand joint counts as
confident.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.result import HumanMotion
from arthoi_bench.body import CANONICAL_JOINTS, JOINT_INDEX, get_body_model
from arthoi_bench.methods.arthoi.object_gaussians import gaussian_normals
from arthoi_bench.methods.arthoi.stage2 import ContactTargets, Stage2Config, Stage2Problem, run_stage2

if TYPE_CHECKING:
    from torch import Tensor

    from arthoi_bench.api.sample import Sample
    from arthoi_bench.methods.arthoi.mesh_collision import MeshCollider
    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud

__all__ = [
    "HAND_JOINTS", "HAND_OF_JOINT", "HumanSetup", "HumanStageOutput", "differentiable_body",
    "human_contact_targets", "object_collider", "prepare_human", "run_human_stage",
]  # fmt: skip

#: Joints that may touch the object (canonical indices).
HAND_JOINTS: tuple[int, ...] = tuple(
    JOINT_INDEX[name] for name in ("left_wrist", "right_wrist", "left_middle1", "right_middle1")
)
#: Each of :data:`HAND_JOINTS` → its hand: 0 left, 1 right.
HAND_OF_JOINT: dict[int, int] = {j: int(CANONICAL_JOINTS[j].startswith("right_")) for j in HAND_JOINTS}


@dataclass(frozen=True)
class HumanStageOutput:
    """What Stage II returns for a sample.

    Attributes:
        motion: the refined body parameters (the prior's body model and constants).
        targets: the contact targets it pulled the hands to.
        loss_curve: (iterations,) total loss per iteration.
        n_human_gaussians: Gaussians on the body (0 without L_r^h).
    """

    motion: HumanMotion
    targets: ContactTargets
    loss_curve: np.ndarray
    n_human_gaussians: int


def differentiable_body(
    name: str, constants: Mapping[str, np.ndarray]
) -> tuple[Callable[[dict[str, Tensor]], tuple[Tensor, Tensor]], tuple[str, ...], Any]:
    """The differentiable forward of a registered body model on a dict of parameters.

    Returns:
        ``(body, root_names, model)``: ``body(params) → (vertices, joints)`` float64 tensors; the names of
        the root parameters; the body model (for its faces and vertex sets).

    Raises:
        ValidationError: the body model has no differentiable path.
    """
    import torch

    model = get_body_model(name)
    if hasattr(model, "forward_params_torch"):  # a plugin's body model

        def generic(params: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
            return model.forward_params_torch(params, constants)

        return generic, tuple(getattr(model, "root_params", ("transl", "global_orient"))), model
    if name == "anny":
        phenotype = constants.get("phenotype")
        pheno = None if phenotype is None else torch.as_tensor(np.asarray(phenotype), dtype=torch.float64)

        def anny(params: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
            return model.forward_torch(params["transl"], params["global_orient"], params["pose"], pheno)

        return anny, ("transl", "global_orient"), model
    if name.startswith("smplx"):
        betas = constants.get("betas")
        betas_t = None if betas is None else torch.as_tensor(np.asarray(betas), dtype=torch.float64)

        def smplx(params: dict[str, Tensor]) -> tuple[Tensor, Tensor]:
            return model.forward_torch(
                params["transl"], params["global_orient"], params["body_pose"], betas=betas_t
            )

        return smplx, ("transl", "global_orient"), model
    raise ValidationError(
        f"Stage II: body model '{name}' has no differentiable path (anny and smplx have; a plugin body model "
        "needs forward_params_torch(params, constants)); run with -o human_stage=false to skip Stage II"
    )


def _object_views(
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    part_transforms: np.ndarray,
    sample: Sample,
    backend: str,
) -> tuple[np.ndarray, Callable[[int], np.ndarray], np.ndarray]:
    """The reconstructed object per frame, as Stage II's contact targets read it.

    Returns:
        Silhouettes (T, H, W) bool; t ↦ the moving Gaussians' centres (G, 3), world metres; and (G,) the
        index into the moving parts' transforms (part − 1) of each of those Gaussians, in the same order.
    """
    import torch

    from arthoi_bench.methods.arthoi.object_gaussians import posed_means
    from arthoi_bench.render.gaussians import rasterize, transform_gaussians

    camera = sample.camera
    moving = part_transforms[1:]  # part 0 is the static base

    def f32(array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array), dtype=torch.float32)

    silhouettes = np.zeros((sample.n_frames, camera.height, camera.width), dtype=bool)
    masks = [torch.as_tensor(part_of_gaussian == k) for k in range(1, len(moving) + 1)]
    with torch.no_grad():
        for t in range(sample.n_frames):
            means, quats = f32(cloud.means), f32(cloud.quats)
            for k, mask in enumerate(masks):
                means, quats = transform_gaussians(means, quats, f32(moving[k, t]), mask)
            appearance = (f32(cloud.scales), f32(cloud.opacities), f32(cloud.colors))
            out = rasterize(
                means, quats, *appearance, f32(camera.world2cam), f32(camera.K), camera.width, camera.height,
                backend=backend,
            )  # fmt: skip
            silhouettes[t] = out.alpha.numpy() > 0.5

    moving_gaussians = part_of_gaussian > 0

    def dynamic_points(t: int) -> np.ndarray:
        return posed_means(cloud.means, part_of_gaussian, moving[:, t])[moving_gaussians]

    return silhouettes, dynamic_points, part_of_gaussian[moving_gaussians] - 1


@dataclass(frozen=True)
class HumanSetup:
    """What Stage II needs of a sample that does not depend on the object's poses (:func:`prepare_human`).

    Attributes:
        body: differentiable ``body(params) → (vertices (T, V, 3), joints (T, J, 3))``.
        root_names: the body model's root parameters.
        prior_joints: (T, J, 3) the prior's joints, world metres.
        prior_vertices: (T, V, 3) the prior's vertices, world metres.
        hands: (V_h,) hand vertex indices; feet: ``left_foot`` / ``right_foot`` vertex indices.
        others: (V − V_h,) every other vertex (``collision_body``).
        foot_contacts: (T, 2) bool per foot (left, right), or None.
        collision_gaussians: (Q,) indices of the Gaussians L_c uses: all of them for the signed L_c
            (``collision_signed``; none when nothing moves), else a subsample of the moving parts'.
        render_loss: L_r^h as ``render_loss(vertices (B, V, 3), frames (B,))``, or None.
        n_human_gaussians: Gaussians on the body (0 without L_r^h).
        joint_vertices: each of :data:`HAND_JOINTS` → the vertices of its hand (``kinematic_surface``).
    """

    body: Callable[[dict[str, Tensor]], tuple[Tensor, Tensor]]
    root_names: tuple[str, ...]
    prior_joints: np.ndarray
    prior_vertices: np.ndarray
    hands: np.ndarray
    others: np.ndarray
    feet: Mapping[str, np.ndarray]
    foot_contacts: np.ndarray | None
    collision_gaussians: np.ndarray
    render_loss: Callable[[Tensor, Tensor], Tensor] | None
    n_human_gaussians: int
    joint_vertices: Mapping[int, np.ndarray]


def prepare_human(
    sample: Sample,
    part_of_gaussian: np.ndarray,
    config: Stage2Config,
    rng: np.random.Generator,
    human_gaussians: int = 3000,
    collision_points: int = 400,
    backend: str = "auto",
) -> HumanSetup:
    """The body model, vertex sets, foot contacts, L_c's Gaussians and L_r^h of a sample.

    Args: as :func:`run_human_stage` (``rng`` draws L_c's Gaussians, then the human Gaussians).

    Raises:
        ValidationError: the sample has no pose prior or no human masks.
    """
    from arthoi_bench.methods.arthoi.human_gaussians import fit_human_gaussians, human_render_loss

    prior = sample.pose_prior
    if prior is None or sample.masks.human is None:
        raise ValidationError(f"sample '{sample.id}': Stage II needs a pose prior and human masks")
    body, root_names, model = differentiable_body(prior.body_model, prior.constants)
    vertices, joints = model.forward(prior.params, prior.constants)
    camera = sample.camera
    sets = model.vertex_sets()
    hands = np.concatenate([sets["left_hand"], sets["right_hand"]])
    joint_vertices = {j: sets[("left_hand", "right_hand")[HAND_OF_JOINT[j]]] for j in HAND_JOINTS}
    others = np.setdiff1d(np.arange(np.asarray(vertices).shape[1]), hands)
    feet = {"left_foot": sets["left_foot"], "right_foot": sets["right_foot"]}
    foot_contacts = None
    if prior.foot_contacts is not None:
        contacts = np.asarray(
            prior.foot_contacts, dtype=bool
        )  # (left ankle, left toe, right ankle, right toe)
        foot_contacts = np.stack([contacts[:, 0] | contacts[:, 1], contacts[:, 2] | contacts[:, 3]], axis=1)
    dynamic = np.flatnonzero(np.asarray(part_of_gaussian) > 0)
    if config.collision_signed:  # every Gaussian of every part: a k-d tree finds the few near the hands
        collision_gaussians = np.arange(len(part_of_gaussian)) if len(dynamic) else dynamic
    else:  # the paper's hinge on the moving parts' points (subsampled: it is differentiated pairwise)
        chosen = np.sort(rng.choice(len(dynamic), size=min(collision_points, len(dynamic)), replace=False))
        collision_gaussians = dynamic[chosen]
    render_loss = None
    n_gaussians = 0
    if human_gaussians > 0 and config.use_Lr:
        gaussians = fit_human_gaussians(
            vertices[0], sample.video[0], sample.masks.human[0], camera.K, camera.world2cam, human_gaussians,
            rng=rng, backend=backend,
        )  # fmt: skip
        n_gaussians = len(gaussians.vertex_index)
        render_loss = human_render_loss(
            gaussians, sample.video, sample.masks.human, sample.masks.object, camera.K, camera.world2cam,
            beta=config.beta_silhouette, backend=backend,
        )  # fmt: skip
    return HumanSetup(
        body, root_names, joints, np.asarray(vertices), hands, others, feet, foot_contacts,
        collision_gaussians, render_loss, n_gaussians, joint_vertices,
    )  # fmt: skip


def posed_surface(
    sample: Sample,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    part_transforms: np.ndarray,
    indices: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The chosen object Gaussians' centres and outward normals in every frame, world metres.

    Args:
        sample: its canonical object gives the normals (:func:`gaussian_normals`).
        cloud: the canonical Gaussians.
        part_of_gaussian: (N,) int part of each Gaussian (0 static).
        part_transforms: (K + 1, T, 4, 4) Stage I transforms, part 0 the identity.
        indices: (Q,) the Gaussians wanted.

    Returns:
        points (T, Q, 3) and unit normals (T, Q, 3).
    """
    from arthoi_bench.methods.arthoi.object_gaussians import posed_means

    part = np.asarray(part_of_gaussian, dtype=np.int64)
    transforms = np.asarray(part_transforms)
    n_frames = transforms.shape[1]
    points = np.stack([posed_means(cloud.means, part, transforms[1:, t])[indices] for t in range(n_frames)])
    canonical = gaussian_normals(sample, cloud)[indices]
    labels = part[indices]
    normals = np.repeat(canonical[None], n_frames, axis=0)
    for k in range(1, transforms.shape[0]):
        on_part = labels == k
        normals[:, on_part] = np.einsum("tij,qj->tqi", transforms[k, :, :3, :3], canonical[on_part])
    return points, normals


def human_contact_targets(
    sample: Sample,
    setup: HumanSetup,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    part_transforms: np.ndarray,
    backend: str = "auto",
    max_lift_m: float = 0.0,
    lift_from_hand: bool = False,
    hand_margin_m: float = 0.0,
    hold: bool = False,
    hold_weight_m: float = 0.0,
) -> ContactTargets:
    """Stage II's contact targets against the object at ``part_transforms`` ((K + 1, T, 4, 4), part 0 I).

    ``max_lift_m``: largest distance from a prior joint (with ``lift_from_hand``: from the nearest vertex
    of its hand) to its target, metres (≤ 0: no limit); ``hand_margin_m``: per contact interval, a hand
    whose median such distance exceeds the other hand's by more than this loses its targets, metres (≤ 0:
    off; :func:`~arthoi_bench.methods.arthoi.stage2.derive_contact_targets`); ``hold``: each joint's
    targets of a contact interval become one grasp point held in its part's frame
    (:func:`~arthoi_bench.methods.arthoi.stage2.hold_grasps`), each weighing 1 / max(lift,
    ``hold_weight_m``) in its median (≤ 0: equal weights).
    """
    from arthoi_bench.methods.arthoi.stage2 import derive_contact_targets

    part = np.asarray(part_of_gaussian, dtype=np.int64)
    silhouettes, dynamic_points, dynamic_parts = _object_views(
        cloud, part, np.asarray(part_transforms), sample, backend
    )
    camera = sample.camera
    return derive_contact_targets(
        setup.prior_joints, sample.masks.human, sample.masks.object, silhouettes, dynamic_points,
        np.asarray(part_transforms)[1:], camera.K, camera.world2cam, np.asarray(HAND_JOINTS),
        max_lift_m=max_lift_m,
        lift_from=(setup.prior_vertices, setup.joint_vertices) if lift_from_hand else None,
        hand_of=HAND_OF_JOINT, hand_margin_m=hand_margin_m,
        dynamic_parts=dynamic_parts, hold=hold, hold_weight_m=hold_weight_m,
    )  # fmt: skip


def object_collider(
    sample: Sample,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    part_transforms: np.ndarray,
    point_labels: np.ndarray | None = None,
    seed: int = 0,
) -> MeshCollider:
    """The sample's canonical mesh, its vertices labelled as the metrics label them, posed by Stage I.

    Args: as :func:`run_human_stage` (``seed`` places the collider's surface samples).

    Raises:
        ValidationError: the canonical object has no faces.
    """
    from scipy.spatial import cKDTree

    from arthoi_bench.methods.arthoi.mesh_collision import MeshCollider

    canonical = sample.canonical_object
    if len(canonical.faces) == 0:
        raise ValidationError(
            f"sample '{sample.id}': field 'canonical_object.faces' is empty, and Stage II's collision_mesh "
            "needs the object's mesh; run with -o collision_mesh=false (the paper's L_c on Gaussians)"
        )
    if point_labels is None:
        _, nearest = cKDTree(cloud.means).query(canonical.points)
        point_labels = np.asarray(part_of_gaussian, dtype=np.int64)[nearest]
    return MeshCollider(
        canonical.vertices, canonical.faces, canonical.vertex_parts(point_labels), part_transforms, seed=seed
    )


def run_human_stage(
    sample: Sample,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    part_transforms: np.ndarray,
    config: Stage2Config,
    rng: np.random.Generator,
    human_gaussians: int = 3000,
    collision_points: int = 400,
    backend: str = "auto",
    point_labels: np.ndarray | None = None,
) -> HumanStageOutput:
    """Stage II for one sample (see the module docstring).

    Args:
        sample: reads ``video``, ``masks`` (object and human), ``camera``, ``pose_prior``.
        cloud: the object's canonical Gaussians.
        part_of_gaussian: (N,) int part of each Gaussian (0 static).
        part_transforms: (K + 1, T, 4, 4) Stage I transforms, part 0 the identity.
        config: Stage II settings.
        rng: draws the human Gaussians' vertices and the collision points.
        human_gaussians: Gaussians on the body for L_r^h (0: no L_r^h).
        collision_points: object points per frame for L_c (moving parts' Gaussians, subsampled).
        backend: rasterizer backend.
        point_labels: (P,) int part of each canonical point, as the result reports them (the mesh of
            ``collision_mesh`` is posed with them, as the metrics pose it); None: each point takes the
            part of its nearest Gaussian.

    Raises:
        ValidationError: the sample has no pose prior or no human masks, or ``collision_mesh`` is on and
            the canonical object has no faces.
    """
    setup = prepare_human(sample, part_of_gaussian, config, rng, human_gaussians, collision_points, backend)
    part = np.asarray(part_of_gaussian, dtype=np.int64)
    transforms = np.asarray(part_transforms)
    targets = human_contact_targets(
        sample, setup, cloud, part, transforms, backend, max_lift_m=config.contact_max_lift_m,
        lift_from_hand=config.kinematic_surface, hand_margin_m=config.contact_hand_margin_m,
        hold=config.contact_hold, hold_weight_m=config.contact_hold_weight_m,
    )
    collision = normals = surface = surface_normals = collider = None
    if config.collision_mesh:  # L_c against the mesh; the Gaussian forms below are not used
        collider = object_collider(sample, cloud, part, transforms, point_labels, config.seed)
    elif len(setup.collision_gaussians):  # L_c's points (and normals) per frame, posed once
        collision, normals = posed_surface(sample, cloud, part, transforms, setup.collision_gaussians)
        normals = normals if config.collision_signed else None
    if config.collision_body and not config.collision_mesh:  # every Gaussian, whether or not anything moves
        if config.collision_signed and len(setup.collision_gaussians):
            surface, surface_normals = collision, normals  # the same points
        else:
            surface, surface_normals = posed_surface(sample, cloud, part, transforms, np.arange(len(part)))

    prior = sample.pose_prior
    problem = Stage2Problem(
        body=setup.body, prior={k: np.asarray(v, dtype=np.float64) for k, v in prior.params.items()},
        root_names=setup.root_names, targets=targets, foot_vertices=setup.feet,
        foot_contacts=setup.foot_contacts, hand_vertices=setup.hands,
        object_points=None if collision is None else collision.__getitem__,
        object_normals=None if normals is None else normals.__getitem__, render_loss=setup.render_loss,
        body_vertices=setup.others if surface is not None else None,
        surface_points=None if surface is None else surface.__getitem__,
        surface_normals=None if surface_normals is None else surface_normals.__getitem__,
        collider=collider, joint_vertices=setup.joint_vertices,
    )  # fmt: skip
    refined, curve = run_stage2(problem, config)
    motion = HumanMotion(body_model=prior.body_model, params=refined, constants=dict(prior.constants))
    return HumanStageOutput(motion, targets, curve, setup.n_human_gaussians)
