"""The ``arthoi`` method plugin: part segmentation, Stage I articulation, Stage II human (paper §3).

Pipeline of :func:`run` for one sample (inputs only):

1. canonical object Gaussians (:func:`gaussians_from_canonical`, at most ``max_gaussians``), optionally
   an appearance fit (colours and opacities) to frame 0;
2. :func:`segment_parts` → the part of each canonical point (0 static, 1 … K moving) → of the
   Gaussians, and the quasi-static binding pairs mapped to Gaussian indices;
3. Lucas–Kanade tracks of points on the frame-0 object mask through the whole video, each bound to the
   nearest projected visible Gaussian at frame 0 (within ``match_px``);
4. :func:`run_stage1_parts` → T^d_k(t) for each moving part k;
5. an :class:`ObjectMotion` with K + 1 parts (0: static base at identity, 1 … K: the moving parts, K
   the number of rigid motion groups the segmentation found, usually 1) and a joint fitted to each
   T^d_k(t) (:func:`fit_joint`);
6. with a pose prior and human masks, Stage II (:func:`~arthoi_bench.methods.arthoi.human_stage.
   run_human_stage`) → the result's :class:`HumanMotion`.

The helpers :func:`build_cloud`, :func:`track_object` and :func:`stage1_config` are shared with the
``rigid`` baseline. Only numpy and the toolkit's light modules are imported at module level; torch,
OpenCV and SciPy are imported inside the functions that use them, so listing methods stays cheap.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from arthoi_bench.api.errors import UserError
from arthoi_bench.api.method import Ablation, MethodSpec, RunContext
from arthoi_bench.api.result import HOIResult, HumanMotion, JointEstimate, ObjectMotion
from arthoi_bench.api.sample import Sample
from arthoi_bench.geometry.camera import project_points

if TYPE_CHECKING:
    from arthoi_bench.methods.arthoi.flow_segmentation import CanonicalRender
    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud
    from arthoi_bench.methods.arthoi.stage1 import Stage1Config, Stage1Result
    from arthoi_bench.methods.arthoi.stage2 import Stage2Config
    from arthoi_bench.methods.common.point_tracking import PointTracker

__all__ = [
    "SPEC",
    "ArthoiConfig",
    "StageOptions",
    "TrackBinding",
    "build_cloud",
    "fit_part_joint",
    "pixel_stride",
    "run",
    "run_stage1_logged",
    "stage1_config",
    "track_object",
]


@dataclass(frozen=True)
class StageOptions:
    """Options shared by ``arthoi`` and the ``rigid`` baseline (Gaussians, tracks, Stage I)."""

    max_gaussians: int = field(
        default=3000, metadata={"help": "at most this many Gaussians from the canonical surface points"}
    )
    pixel_gaussians: bool = field(
        default=True,
        metadata={"help": "replace the Gaussians seen at frame 0 by one per object pixel of frame 0"},
    )
    max_pixel_gaussians: int = field(
        default=4000,
        metadata={"help": "pixel Gaussians: every s-th pixel per axis, s the smallest keeping at most this"},
    )
    appearance_iterations: int = field(
        default=60, metadata={"help": "Adam steps of the frame-0 appearance fit (0: skip it)"}
    )
    n_track_points: int = field(
        default=400, metadata={"help": "points tracked on the frame-0 object mask for L_tr"}
    )
    match_px: float = field(
        default=1.5, metadata={"help": "a track binds to the nearest visible Gaussian within this, pixels"}
    )
    track_window_px: int = field(
        default=9, metadata={"help": "Lucas-Kanade window of the L_tr tracks, pixels (smaller drifts less)"}
    )
    track_normalise_px: float = field(
        default=2.0,
        metadata={"help": "L_tr tracks on contrast-normalised frames of this σ, pixels (0: raw grey)"},
    )
    track_keyframe_stride: int = field(
        default=10, metadata={"help": "L_tr tracks step this many frames at a time (1: frame to frame)"}
    )
    track_refresh: bool = field(
        default=True,
        metadata={"help": "Stage I: re-seed a part's dying L_tr tracks, bound through its estimated pose"},
    )
    track_refresh_fraction: float = field(
        default=0.5, metadata={"help": "re-seed when a part keeps fewer than this fraction of its tracks"}
    )
    track_refresh_gap: int = field(default=5, metadata={"help": "frames between two re-seedings of a part"})
    track_cull_px: float = field(
        default=3.0,
        metadata={
            "help": "Stage I: after each frame, end a moving part's L_tr tracks lying further than this "
            "from their Gaussian at the solved pose, pixels (0: keep them; needs track_refresh, whose "
            "re-seeding replaces them; default: track_robust_px's scale, beyond which L_tr treats a "
            "track as an outlier)"
        },
    )
    track_grazing_deg: float = field(
        default=15.0,
        metadata={
            "help": "Stage I: a moving part's L_tr track ends once its Gaussian at the solved pose faces "
            "away from the camera or is seen within this many degrees of edge-on, and re-seeding binds "
            "no track to such a Gaussian (0: off; needs track_refresh)"
        },
    )
    track_refresh_stride: int = field(
        default=1, metadata={"help": "keyframe stride of re-seeded tracks (they die where a part turns fast)"}
    )
    track_anchor: bool = field(
        default=True,
        metadata={
            "help": "Stage I: per frame, L_tr targets from one Lucas-Kanade step from a render of the "
            "warm start into the frame (no drift; beyond the paper)"
        },
    )
    occluder_aware: bool = field(
        default=True,
        metadata={
            "help": "with a human mask: tracks end where they come near the human, and the segmentation's "
            "change veto and Stage I's silhouette ignore the pixels it covers"
        },
    )
    occluder_margin_px: float = field(
        default=3.0, metadata={"help": "tracks end within this many pixels of the human's mask"}
    )
    region_veto: bool = field(
        default=True,
        metadata={
            "help": "segmentation: a part's mask loses the smooth faces of the canonical render whose "
            "tracks do not move rigidly with it (beyond the paper)"
        },
    )
    region_pixel_k: int = field(
        default=5,
        metadata={
            "help": "segmentation: with region_veto, each mask pixel on a crease or in a face with too few "
            "tracks leaves the part's mask when more of its this-many nearest voting tracks (within 8 px) "
            "say static than say the part (0: such pixels stay; beyond the paper)"
        },
    )
    fill_through: bool = field(
        default=True,
        metadata={
            "help": "segmentation: a point hidden at frame 0 takes the label of the seen surface its inward "
            "normal runs into within 10 cm (the back of a door; beyond the paper)"
        },
    )
    min_part_tracks: int = field(
        default=6,
        metadata={
            "help": "Stage I: a part with fewer usable L_tr tracks (anchors included) than this at a frame "
            "keeps its last pose there (a 6-DoF pose from fewer points is not determined; 0: off)"
        },
    )
    iterations: int = field(default=200, metadata={"help": "Stage I: most Adam iterations per frame"})
    presolve_iterations: int = field(
        default=200,
        metadata={"help": "Stage I: Adam steps per frame on the terms without a render, first (0: none)"},
    )
    lambda_tr: float = field(default=2.0, metadata={"help": "Stage I: weight λ_tr of the tracking loss"})
    lambda_s: float = field(default=1.0, metadata={"help": "Stage I: weight λ_s of the smoothness loss"})
    beta_silhouette: float = field(
        default=0.1, metadata={"help": "Stage I: weight β of the silhouette term of L_r^o"}
    )
    image_sums: bool = field(
        default=False,
        metadata={"help": "Stage I: L_r^o as the paper's sums over (video) pixels, not box means"},
    )
    track_robust_px: float = field(
        default=3.0, metadata={"help": "Stage I: Cauchy scale of L_tr, pixels (0: the paper's L2)"}
    )
    track_norm_px: float = field(
        default=1.0, metadata={"help": "Stage I: L_tr divides squared pixel errors by this squared, pixels"}
    )
    colour_gain: bool = field(
        default=True, metadata={"help": "Stage I: fit a per-frame RGB gain of the dynamic Gaussians"}
    )
    use_Ls: bool = field(default=True, metadata={"help": "Stage I: use the smoothness loss L_s"})
    use_Ltr: bool = field(default=True, metadata={"help": "Stage I: use the tracking loss L_tr"})
    resolution_scale: float = field(
        default=1.0, metadata={"help": "Stage I: render at this fraction of the video size"}
    )
    backend: str = field(default="auto", metadata={"help": "rasterizer backend: auto, torch, numba, gsplat"})
    min_rotation_deg: float = field(
        default=5.0, metadata={"help": "joint fit: revolute above this largest rotation, degrees"}
    )
    write_outputs: bool = field(
        default=True,
        metadata={"help": "write gaussians.ply, overlay.mp4 and stage1_loss.png into the run's artifacts/"},
    )


@dataclass(frozen=True)
class ArthoiConfig(StageOptions):
    """Options of the ``arthoi`` method (Stage I loss weights: the paper's §4 values)."""

    lambda_a: float = field(default=0.05, metadata={"help": "Stage I: weight λ_a of the binding-pair loss"})
    use_La: bool = field(default=True, metadata={"help": "Stage I: use the binding-pair loss L_a"})
    joint_prior: bool = field(
        default=True,
        metadata={
            "help": "Stage I: once a part has turned joint_prior_min_deg, keep its pose near a revolute "
            "joint fitted to its poses so far (L_j; beyond the paper; docs/arthoi.md)"
        },
    )
    lambda_j: float = field(default=1.0, metadata={"help": "Stage I: weight λ_j of the joint prior L_j"})
    joint_prior_m: float = field(
        default=0.01,
        metadata={"help": "Stage I: L_j divides squared distances off the joint by this squared, metres"},
    )
    joint_prior_margin_m: float = field(
        default=0.02,
        metadata={
            "help": "Stage I: L_j ignores the first this-many metres of each point's distance off the joint "
            "(the error of a hinge fitted to the first joint_prior_min_deg of motion)"
        },
    )
    joint_prior_min_deg: float = field(
        default=8.0, metadata={"help": "Stage I: L_j starts once a part has turned this far, degrees"}
    )
    hinge_snap_deg: float = field(
        default=20.0,
        metadata={
            "help": "Stage I: a joint prior's fitted hinge axis within this many degrees of an edge of the "
            "part's oriented bounding box is turned onto that edge's direction (0: off; beyond the paper)"
        },
    )
    hinge_edge_search: bool = field(
        default=True,
        metadata={
            "help": "Stage I: the hinge search also tries the edge of the part's oriented bounding box its "
            "poses so far turn about most nearly; once that edge's best silhouette IoU beats the fitted "
            "hinge's by relocalise_min_gain, the edge is the part's hinge from then on (beyond the paper)"
        },
    )
    hinge_edge_trim_percent: float = field(
        default=1.0,
        metadata={
            "help": "Stage I: hinge_edge_search's box spans these percentiles of the part's points, per end"
        },
    )
    slide_search: bool = field(
        default=False,
        metadata={
            "help": "Stage I: the hinge search also tries slides of the part along its box axes "
            "(±slide_range_m); once a slide's silhouette IoU beats the hinges' by relocalise_min_gain, the "
            "part slides from then on (its poses so far put onto that slide, later ones solved for "
            "translation and put onto it; beyond the paper)"
        },
    )
    joint_type: str = field(
        default="prompt",
        metadata={
            "help": "Stage I: the moving parts' joint: 'prompt' (read from the sample's text prompt: a "
            "drawer or a slide is prismatic, a door or lid revolute, else auto), 'auto' (the poses decide, "
            "as the paper), 'prismatic' (every part solved for translation along the slide axis the slide "
            "search finds; no hinge) or 'revolute' (no slide offered); beyond the paper, docs/arthoi.md"
        },
    )
    slide_commit_m: float = field(
        default=0.05,
        metadata={
            "help": "Stage I, prismatic parts: the search for the slide axis runs once the solved pose has "
            "moved the part this many metres, and a frame's best axis counts only with a slide as long"
        },
    )
    slide_commit_frames: int = field(
        default=3,
        metadata={
            "help": "Stage I, prismatic parts: the slide axis is taken once the search's best axis has been "
            "the same on this many frames in a row"
        },
    )
    slide_range_m: float = field(
        default=0.15, metadata={"help": "Stage I: the slide search covers this many metres either side"}
    )
    slide_step_m: float = field(
        default=0.02, metadata={"help": "Stage I: coarse step of the slide search (then a quarter), metres"}
    )
    slide_max_turn_deg: float = field(
        default=30.0,
        metadata={
            "help": "Stage I: a part whose solved pose has turned further about its hinge is not offered the "
            "slide (the hinge search's own reach, relocalise_range_deg)"
        },
    )
    hinge_relocalise: bool = field(
        default=True,
        metadata={
            "help": "Stage I: once a part has a joint prior, on frames where it is held or keeps under "
            "relocalise_track_share of its frame-0 tracks, search its hinge angle (±relocalise_range_deg) "
            "for the silhouette that best matches the observed mask and take that pose when its IoU is "
            "relocalise_min_gain higher and the part's live frame-0 tracks agree (median within 3 px) "
            "(beyond the paper; docs/arthoi.md)"
        },
    )
    relocalise_range_deg: float = field(
        default=30.0, metadata={"help": "Stage I: the hinge search covers this many degrees either side"}
    )
    relocalise_min_gain: float = field(
        default=0.02,
        metadata={"help": "Stage I: silhouette IoU gain over the solved pose that the searched pose needs"},
    )
    translation_only: bool = field(
        default=False,
        metadata={
            "help": "Stage I: optimise every part's translation only, its rotation frozen (a slide; measured "
            "and left off, docs/arthoi.md)"
        },
    )
    hinge_project_deg: float = field(
        default=0.0,
        metadata={
            "help": "Stage I: once a part with a joint prior has turned this far, its solved poses are put "
            "onto the hinge, keeping their twist angle (0: off; measured and left off, docs/arthoi.md)"
        },
    )
    relocalise_part_pixels: bool = field(
        default=False,
        metadata={
            "help": "Stage I: the hinge search scores its IoU only over pixels the rest of the object does "
            "not cover (measured and left off, docs/arthoi.md)"
        },
    )
    relocalise_track_share: float = field(
        default=0.5,
        metadata={
            "help": "Stage I: the hinge search runs where a part is held or keeps fewer than this share of "
            "its frame-1 count of frame-0 tracks (above 1: every frame)"
        },
    )
    human_stage: bool = field(
        default=True, metadata={"help": "Stage II: refine the human when the sample has a pose prior"}
    )
    human_iterations: int = field(default=300, metadata={"help": "Stage II: Adam iterations"})
    human_batch_frames: int = field(
        default=16, metadata={"help": "Stage II: consecutive frames per iteration (0: all)"}
    )
    human_window_schedule: str = field(
        default="sweep",
        metadata={"help": "Stage II (and joint_opt): sweep (passes at a random phase, every frame once per "
                  "pass) or random (a window start drawn per iteration: the video's ends in few windows)"},
    )  # fmt: skip
    human_gaussians: int = field(default=3000, metadata={"help": "Stage II: Gaussians on the body for L_r^h"})
    human_lr_pose: float = field(
        default=1e-3, metadata={"help": "Stage II: Adam lr of the joint rotations, radians"}
    )
    human_lr_root: float = field(
        default=1e-3, metadata={"help": "Stage II: Adam lr of the root rotation (rad) and translation (m)"}
    )
    lambda_k: float = field(default=1e4, metadata={"help": "Stage II: weight λ_k of the kinematic loss"})
    contact_max_lift_m: float = field(
        default=0.0,
        metadata={"help": "Stage II: a contact target farther than this from its prior joint (with "
                  "kinematic_surface: from the nearest vertex of its hand) is dropped, metres (≤ 0: none; "
                  "docs/arthoi.md)"},
    )  # fmt: skip
    contact_hand_margin_m: float = field(
        default=0.2,
        metadata={"help": "Stage II: per contact interval, the targets of a hand whose median distance to "
                  "its targets exceeds the other hand's by more than this are dropped (the free hand), "
                  "metres (≤ 0: none, as the paper; docs/arthoi.md)"},
    )  # fmt: skip
    kinematic_surface: bool = field(
        default=True,
        metadata={"help": "Stage II: L_k pulls the nearest vertex of the joint's hand to each contact "
                  "target, not the joint itself (beyond the paper; docs/arthoi.md)"},
    )  # fmt: skip
    contact_hold: bool = field(
        default=True,
        metadata={"help": "Stage II: per contact interval, each hand joint's targets become one grasp point "
                  "held in its part's frame, a target on every frame of the interval (beyond the paper; "
                  "docs/arthoi.md)"},
    )  # fmt: skip
    contact_hold_weight_m: float = field(
        default=0.02,
        metadata={"help": "Stage II, contact_hold: each target weighs 1 / max(its lift, this) in the grasp "
                  "point's median, metres (≤ 0: equal weights)"},
    )  # fmt: skip
    lambda_p: float = field(default=1.0, metadata={"help": "Stage II: weight λ_p of the prior loss"})
    lambda_fs: float = field(default=10.0, metadata={"help": "Stage II: weight λ_fs of the foot-slide loss"})
    lambda_c: float = field(default=1e5, metadata={"help": "Stage II: weight λ_c of the collision loss"})
    lambda_s_human: float = field(default=1e4, metadata={"help": "Stage II: weight λ_s of the smoothness"})
    lambda_r_human: float = field(
        default=1e5,
        metadata={"help": "Stage II: weight of L_r^h, a per-frame mean over the human's box (the paper's "
                  "sum over pixels, made independent of the resolution: a box of 1e5 pixels)"},
    )  # fmt: skip
    use_Lk: bool = field(default=True, metadata={"help": "Stage II: use the kinematic loss L_k"})
    collision_signed: bool = field(
        default=False,
        metadata={"help": "Stage II: L_c pushes hand vertices behind any object Gaussian back out along its "
                  "normal, instead of the paper's unsigned hinge on moving-part points (needs "
                  "collision_mesh=false; docs/arthoi.md)"},
    )  # fmt: skip
    collision_body: bool = field(
        default=False,
        metadata={"help": "Stage II: L_c also keeps the rest of the body out of the object (with "
                  "collision_mesh the mesh term on every vertex, else the signed form on Gaussians; beyond "
                  "the paper; docs/arthoi.md)"},
    )  # fmt: skip
    collision_mesh: bool = field(
        default=True,
        metadata={"help": "Stage II: L_c keeps the hands (with collision_body every vertex) out of the "
                  "object's mesh posed by Stage I, instead of the paper's hinge on Gaussians (beyond the "
                  "paper; not in joint_opt; docs/arthoi.md)"},
    )  # fmt: skip
    joint_opt: bool = field(
        default=False,
        metadata={"help": "optimise object and human together in one stage (the paper's joint_opt ablation)"},
    )
    joint_iterations: int = field(default=600, metadata={"help": "joint_opt: Adam iterations"})
    joint_render_frames: int = field(
        default=4, metadata={"help": "joint_opt: object frames rendered per iteration (from the window)"}
    )
    joint_target_every: int = field(
        default=50, metadata={"help": "joint_opt: derive the contact targets anew every this many iterations"}
    )


@dataclass(frozen=True)
class TrackBinding:
    """Tracks of the whole video and the Gaussians they follow.

    Attributes:
        tracks: (T, M, 2) pixel positions (u, v), NaN where lost.
        gaussians: (M,) Gaussian index each track follows, −1 for none.
        n_tracked: M.
        n_bound: tracks bound to a Gaussian.
    """

    tracks: np.ndarray
    gaussians: np.ndarray
    n_tracked: int
    n_bound: int


def stage1_config(config: StageOptions, prompt: str = "") -> Stage1Config:
    """The :class:`Stage1Config` of a method config: every field both define; ``use_La`` off if absent.

    Args:
        config: the method's options.
        prompt: the sample's text prompt; ``joint_type`` ``"prompt"`` becomes the joint it names
            (:func:`~arthoi_bench.methods.arthoi.stage1.joint_type_of_prompt`).
    """
    from arthoi_bench.methods.arthoi.stage1 import JOINT_TYPES, Stage1Config, joint_type_of_prompt

    names = {f.name for f in dataclasses.fields(Stage1Config)}
    values: dict[str, Any] = {
        f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.name in names
    }
    values.setdefault("use_La", False)
    if values.get("joint_type") == "prompt":
        values["joint_type"] = joint_type_of_prompt(prompt)
    elif values.get("joint_type", "auto") not in JOINT_TYPES:
        raise ValueError(
            f"option joint_type: {values['joint_type']!r} is not one of {('prompt', *JOINT_TYPES)}"
        )
    return Stage1Config(**values)


def stage2_config(config: ArthoiConfig, seed: int) -> Stage2Config:
    """The :class:`Stage2Config` of a method config (``use_Ls`` switches L_s off in both stages)."""
    from arthoi_bench.methods.arthoi.stage2 import Stage2Config

    return Stage2Config(
        iterations=config.human_iterations, batch_frames=config.human_batch_frames,
        window_schedule=config.human_window_schedule,
        lr_pose=config.human_lr_pose, lr_root=config.human_lr_root, lambda_k=config.lambda_k,
        lambda_p=config.lambda_p, lambda_fs=config.lambda_fs, lambda_s=config.lambda_s_human,
        lambda_c=config.lambda_c, lambda_r=config.lambda_r_human, use_Lk=config.use_Lk, use_Ls=config.use_Ls,
        collision_signed=config.collision_signed, collision_body=config.collision_body,
        collision_mesh=config.collision_mesh, contact_max_lift_m=config.contact_max_lift_m,
        contact_hand_margin_m=config.contact_hand_margin_m, kinematic_surface=config.kinematic_surface,
        contact_hold=config.contact_hold, contact_hold_weight_m=config.contact_hold_weight_m,
        seed=seed,
    )  # fmt: skip


def pixel_stride(n_pixels: int, max_gaussians: int) -> int:
    """Smallest stride s ≥ 1 with ``n_pixels / s²`` at most ``max_gaussians``.

    Stage I's cost grows with the Gaussian count; a large object in a 60-frame video must fit the
    2-minute budget. On the metaworld door (4409 object pixels, 60 frames) stride 2 gave 2.16° / 3.98°
    mean / max rotation error against 2.42° / 4.70° with stride 1, in about half the Stage I time.

    Args:
        n_pixels: object pixels of frame 0.
        max_gaussians: the cap (≤ 0: no cap).
    """
    if max_gaussians <= 0 or n_pixels <= max_gaussians:
        return 1
    return int(np.ceil(np.sqrt(n_pixels / max_gaussians)))


def build_cloud(
    sample: Sample, config: StageOptions, ctx: RunContext, render: CanonicalRender | None = None
) -> tuple[GaussianCloud, np.ndarray]:
    """Canonical Gaussians (subsampled surface points, plus pixel Gaussians) fitted to frame 0.

    Args:
        sample: the sample (canonical object, frame 0, its object mask and the camera are read).
        config: options (``max_gaussians``, ``pixel_gaussians``, ``max_pixel_gaussians``,
            ``appearance_iterations``, ``backend``).
        ctx: run context (its ``rng`` draws the subsample).
        render: the canonical render (:func:`render_canonical`); needed for ``pixel_gaussians``.

    Returns:
        The cloud (``point_index`` maps Gaussians to canonical points) and the appearance loss curve
        (empty when skipped).
    """
    from arthoi_bench.methods.arthoi.object_gaussians import (
        concatenate_clouds,
        fit_appearance,
        gaussians_from_canonical,
        pixel_gaussians,
    )

    cloud = gaussians_from_canonical(sample.canonical_object, max_gaussians=config.max_gaussians, rng=ctx.rng)
    if config.pixel_gaussians:
        if render is None:
            raise ValueError("build_cloud: pixel_gaussians needs the canonical render")
        camera = sample.camera
        object_pixels = int((np.asarray(sample.masks.object[0], dtype=bool) & (render.depth > 0)).sum())
        stride = pixel_stride(object_pixels, config.max_pixel_gaussians)
        pixels = pixel_gaussians(
            sample.canonical_object, render.depth, sample.video[0], sample.masks.object[0], camera.K,
            camera.world2cam, stride=stride,
        )  # fmt: skip
        # The pixel Gaussians stand for the surface seen at frame 0; keep the others (back, inside).
        hidden = ~np.asarray(render.point_visible, dtype=bool)[cloud.point_index]
        cloud = concatenate_clouds(cloud.select(hidden), pixels)
    curve = np.zeros(0)
    if config.appearance_iterations > 0:
        cloud, curve = fit_appearance(
            cloud, sample.video[0], sample.masks.object[0], sample.camera.K, sample.camera.world2cam,
            iterations=config.appearance_iterations, backend=config.backend,
        )  # fmt: skip
    return cloud, curve


def loss_tracker(
    config: StageOptions, keyframe_stride: int | None = None, occluders: np.ndarray | None = None
) -> PointTracker:
    """The tracker of the L_tr tracks (``track_window_px``, ``_normalise_px``, ``_keyframe_stride``).

    Args:
        config: options.
        keyframe_stride: overrides ``track_keyframe_stride`` (re-seeded tracks use their own).
        occluders: (T, H, W) bool human masks, or None; with ``occluder_aware`` a track ends where it
            comes within ``occluder_margin_px`` of them (:class:`OccluderAwareTracker`).
    """
    from arthoi_bench.methods.common.point_tracking import LucasKanadeTracker, OccluderAwareTracker

    tracker = LucasKanadeTracker(
        win_size=config.track_window_px,
        normalise_sigma_px=config.track_normalise_px if config.track_normalise_px > 0 else None,
        keyframe_stride=config.track_keyframe_stride if keyframe_stride is None else keyframe_stride,
    )
    if occluders is None or not config.occluder_aware:
        return tracker
    return OccluderAwareTracker(tracker, occluders, config.occluder_margin_px)


def track_object(
    sample: Sample, cloud: GaussianCloud, point_visible: np.ndarray, config: StageOptions
) -> TrackBinding:
    """Track points on the frame-0 object mask to the last frame and bind each to a visible Gaussian.

    Args:
        sample: the sample (video, object masks, camera; the human masks, if any, end tracks near them).
        cloud: the canonical Gaussians.
        point_visible: (P,) bool canonical points visible at frame 0 (e.g. ``render_canonical``).
        config: options (``n_track_points``, ``match_px``, ``occluder_aware``, ``occluder_margin_px``).

    Returns:
        The tracks (NaN where lost) and their Gaussians.
    """
    from arthoi_bench.methods.arthoi.flow_segmentation import map_tracks_to_gaussians
    from arthoi_bench.methods.common.point_tracking import sample_track_points

    video = sample.video
    points = sample_track_points(sample.masks.object[0], video[0], config.n_track_points, min_distance=2.0)
    if len(points) == 0:
        empty = np.zeros((len(video), 0, 2))
        return TrackBinding(empty, np.zeros(0, dtype=np.int64), 0, 0)
    tracker = loss_tracker(config, occluders=sample.masks.human)
    tracks, visible = tracker.track(video, points, 0, len(video) - 1)
    tracks = np.where(visible[..., None], tracks, np.nan)
    uv, _ = project_points(cloud.means, sample.camera.K, sample.camera.world2cam)
    candidates = np.flatnonzero(np.asarray(point_visible, dtype=bool)[cloud.point_index])
    gaussians = map_tracks_to_gaussians(points, uv, candidates, config.match_px)
    return TrackBinding(tracks, gaussians, len(points), int((gaussians >= 0).sum()))


def run_stage1_logged(
    sample: Sample,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    binding: TrackBinding,
    pairs: np.ndarray | None,
    config: StageOptions,
    ctx: RunContext,
    label: str,
) -> list[Stage1Result]:
    """:func:`run_stage1_parts` with the context's progress bar advanced once per frame.

    Args:
        sample: the sample.
        cloud: canonical Gaussians.
        part_of_gaussian: (N,) int part per Gaussian (0 static, 1 … K moving); a bool array is one part.
        binding: tracks and their Gaussians.
        pairs: (E, 2) Gaussian binding pairs or None.
        config: options.
        ctx: run context.
        label: progress-bar description.

    Returns:
        One Stage I result per moving part.
    """
    from arthoi_bench.methods.arthoi.object_gaussians import gaussian_normals
    from arthoi_bench.methods.arthoi.stage1 import run_stage1_parts
    from arthoi_bench.methods.arthoi.track_refresh import TrackRefresher

    bar = ctx.track(range(1, sample.n_frames), label, total=sample.n_frames - 1)

    def progress(t: int, n_frames: int, seconds: float) -> None:
        next(bar, None)

    refresher = None
    if config.track_refresh and config.use_Ltr and binding.n_tracked:
        refresher = TrackRefresher(
            sample.video, sample.masks.object, sample.camera.K, sample.camera.world2cam, cloud,
            np.asarray(part_of_gaussian, dtype=np.int64),
            loss_tracker(config, config.track_refresh_stride, sample.masks.human),
            binding.tracks, binding.gaussians, n_points=config.n_track_points, match_px=config.match_px,
            fraction=config.track_refresh_fraction, min_gap=config.track_refresh_gap, backend=config.backend,
            cull_px=config.track_cull_px, normals=gaussian_normals(sample, cloud),
            grazing_deg=config.track_grazing_deg,
        )  # fmt: skip
    anchor = None
    if config.track_anchor and config.use_Ltr and binding.n_tracked:
        from arthoi_bench.methods.arthoi.anchor_tracks import RenderAnchor
        from arthoi_bench.methods.common.point_tracking import dilate_masks

        human = sample.masks.human
        occluders = None
        if config.occluder_aware and human is not None:
            occluders = dilate_masks(human, config.occluder_margin_px)
        anchor = RenderAnchor(
            sample.video, sample.masks.object, sample.camera.K, sample.camera.world2cam, cloud,
            np.asarray(part_of_gaussian, dtype=np.int64), loss_tracker(config, 1), occluders,
            n_points=config.n_track_points // 2, match_px=config.match_px, backend=config.backend,
        )  # fmt: skip
    results = run_stage1_parts(
        sample, cloud, part_of_gaussian, binding.tracks if binding.n_tracked else None,
        binding.gaussians if binding.n_tracked else None, pairs, stage1_config(config, sample.prompt),
        progress, refresh=refresher, anchor=anchor,
    )  # fmt: skip
    for _ in bar:  # close the bar
        pass
    for k, result in enumerate(results):
        result.timings["tracks_refreshed"] = 0 if refresher is None else int(refresher.n_refreshed[k])
        result.timings["tracks_added"] = 0 if refresher is None else int(refresher.n_added[k])
        result.timings["tracks_culled"] = 0 if refresher is None else int(refresher.n_culled[k])
        result.timings["anchor_targets"] = 0 if anchor is None else int(anchor.n_targets.sum())
    return results


def write_outputs(
    sample: Sample,
    cloud: GaussianCloud,
    is_dynamic: np.ndarray,
    part_of_gaussian: np.ndarray,
    part_transforms: np.ndarray,
    stage1: Sequence[Stage1Result],
    config: StageOptions,
    ctx: RunContext,
) -> dict[str, str]:
    """Write the files of :mod:`~arthoi_bench.methods.arthoi.outputs` to ``ctx.artifacts``.

    Args:
        sample: the sample (video, camera, fps).
        cloud: canonical Gaussians.
        is_dynamic: (N,) bool or int part of each Gaussian (the PLY's ``part``).
        part_of_gaussian: (N,) index into ``part_transforms`` of each Gaussian.
        part_transforms: (K, T, 4, 4) the result's transforms.
        stage1: Stage I results, one per moving part (the plot shows their summed losses).
        config: options (``write_outputs``, ``backend``).
        ctx: run context; without an ``artifacts`` folder nothing is written.

    Returns:
        ``{name: file name}`` of the files written in ``ctx.artifacts`` (empty when none).
    """
    from arthoi_bench.methods.arthoi.outputs import write_gaussians_ply, write_loss_plot, write_overlay_mp4

    folder = getattr(ctx, "artifacts", None)
    if not config.write_outputs or folder is None:
        return {}
    folder.mkdir(parents=True, exist_ok=True)
    written = {
        "gaussians_ply": write_gaussians_ply(folder / "gaussians.ply", cloud, is_dynamic),
        "overlay_mp4": write_overlay_mp4(
            folder / "overlay.mp4", sample.video, cloud, part_of_gaussian, part_transforms, sample.camera,
            sample.fps, backend=config.backend,
        ),  # fmt: skip
        "stage1_loss_png": write_loss_plot(
            folder / "stage1_loss.png", summed_loss_curves(stage1),
            np.max([np.asarray(r.timings["iterations"]) for r in stage1], axis=0),
            f"Stage I losses, {sample.id}",
        ),  # fmt: skip
    }
    return {name: path.name for name, path in written.items()}


def summed_loss_curves(results: Sequence[Stage1Result]) -> np.ndarray:
    """(T, iterations) loss per frame and iteration summed over the parts (NaN where none ran)."""
    stacked = np.stack([r.loss_curves for r in results])
    total = np.nansum(stacked, axis=0)
    return np.where(np.isnan(stacked).all(axis=0), np.nan, total)


def fit_part_joint(transforms: np.ndarray, points: np.ndarray, config: StageOptions) -> JointEstimate | None:
    """:func:`fit_joint` about the centroid of ``points``; None when it cannot be fitted."""
    from arthoi_bench.methods.common.joint_fit import fit_joint

    reference = points.mean(axis=0) if len(points) else None
    try:
        return fit_joint(transforms, np.deg2rad(config.min_rotation_deg), reference_point=reference)
    except (ValueError, np.linalg.LinAlgError):
        return None


def _gaussian_pairs(
    point_pairs: np.ndarray, points: np.ndarray, cloud: GaussianCloud, is_dynamic: np.ndarray
) -> np.ndarray:
    """Binding pairs over canonical points → over Gaussians.

    Each point maps to its nearest Gaussian (itself when it was kept by the subsampling); pairs whose
    ends land on the wrong side (a static first or dynamic second Gaussian) are dropped, duplicates merged.
    """
    from scipy.spatial import cKDTree

    if len(point_pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    _, nearest = cKDTree(cloud.means).query(points[point_pairs.reshape(-1)])
    pairs = np.asarray(nearest, dtype=np.int64).reshape(-1, 2)
    pairs = pairs[is_dynamic[pairs[:, 0]] & ~is_dynamic[pairs[:, 1]]]
    return np.unique(pairs, axis=0).astype(np.int64)


def _static_result(
    sample: Sample, n_parts: int, timings: dict[str, float], diagnostics: dict[str, Any]
) -> HOIResult:
    """Identity transforms, all points on part 0, no joints."""
    transforms = np.broadcast_to(np.eye(4), (n_parts, sample.n_frames, 4, 4)).copy()
    labels = np.zeros(len(sample.canonical_object.points), dtype=np.int64)
    return HOIResult(
        sample_id=sample.id, method=SPEC.name, ablation="full", n_frames=sample.n_frames, fps=sample.fps,
        object_motion=ObjectMotion(transforms, labels, joints=(None,) * n_parts),
        timings=timings, diagnostics=diagnostics,
    )  # fmt: skip


def _human_stage(
    sample: Sample,
    cloud: GaussianCloud,
    part_of_gaussian: np.ndarray,
    transforms: np.ndarray,
    config: ArthoiConfig,
    ctx: RunContext,
    timings: dict[str, float],
    diagnostics: dict[str, Any],
    point_labels: np.ndarray | None,
) -> HumanMotion | None:
    """Stage II when the sample has a pose prior and human masks (and ``human_stage``); None otherwise.

    ``point_labels`` (P,): the result's part of each canonical point (``collision_mesh`` poses the mesh
    with them). Fills ``timings["stage2"]`` and the Stage II diagnostics in place.
    """
    if sample.pose_prior is None or sample.masks.human is None:
        return None
    if not config.human_stage:
        ctx.log(f"arthoi: sample '{sample.id}': Stage II off (human_stage=false); no human motion")
        return None
    from arthoi_bench.methods.arthoi.human_stage import run_human_stage

    tic = time.perf_counter()
    human = run_human_stage(
        sample, cloud, part_of_gaussian, transforms, stage2_config(config, int(ctx.rng.integers(2**31))),
        ctx.rng, human_gaussians=config.human_gaussians, backend=config.backend, point_labels=point_labels,
    )  # fmt: skip
    timings["stage2"] = time.perf_counter() - tic
    n_targets, n_contact = len(human.targets.targets), int(human.targets.contact_frames.sum())
    diagnostics["stage2_loss_curve"] = human.loss_curve
    diagnostics["n_contact_targets"] = n_targets
    diagnostics["n_contact_frames"] = n_contact
    ctx.log(
        f"arthoi: sample '{sample.id}': stage II {timings['stage2']:.1f} s, {n_targets} contact targets "
        f"on {n_contact} frames"
    )
    return human.motion


def _joint_result(
    sample: Sample,
    cloud: GaussianCloud,
    point_part: np.ndarray,
    part_of_gaussian: np.ndarray,
    binding: TrackBinding,
    pairs: np.ndarray,
    config: ArthoiConfig,
    ctx: RunContext,
    start: float,
    timings: dict[str, float],
    diagnostics: dict[str, Any],
) -> HOIResult:
    """The ``joint_opt`` ablation's result: :func:`run_joint_stage` instead of Stage I then Stage II."""
    from arthoi_bench.methods.arthoi.joint_stage import run_joint_stage

    tic = time.perf_counter()
    joint = run_joint_stage(
        sample, cloud, part_of_gaussian, binding, pairs if len(pairs) else None, config, ctx
    )
    timings["joint_stage"] = time.perf_counter() - tic
    diagnostics["joint_loss_curve"] = joint.loss_curve
    if joint.targets is not None:
        diagnostics["n_contact_targets"] = len(joint.targets.targets)
        diagnostics["n_contact_frames"] = int(joint.targets.contact_frames.sum())
    n_parts = joint.part_transforms.shape[0] - 1
    points = sample.canonical_object.points
    joints = [
        fit_part_joint(joint.part_transforms[k], points[point_part == k], config)
        for k in range(1, n_parts + 1)
    ]
    ctx.log(
        f"arthoi: sample '{sample.id}': joint stage {timings['joint_stage']:.1f} s, {n_parts} moving "
        f"part(s), {len(pairs)} binding pairs"
    )
    timings["total"] = time.perf_counter() - start
    return HOIResult(
        sample_id=sample.id, method=SPEC.name, ablation="full", n_frames=sample.n_frames, fps=sample.fps,
        object_motion=ObjectMotion(joint.part_transforms, point_part, joints=(None, *joints)),
        human_motion=joint.motion, timings=timings, diagnostics=diagnostics,
    )  # fmt: skip


def run(sample: Sample, config: ArthoiConfig, ctx: RunContext) -> HOIResult:
    """ArtHOI object reconstruction: segmentation + Stage I (see the module docstring).

    Args:
        sample: the sample's inputs (video, object masks, camera, canonical object).
        config: options.
        ctx: run context (``rng``, ``log``, ``track``).

    Returns:
        An :class:`HOIResult` with K + 1 parts: part 0 the static base (identity), parts 1 … K the moving
        parts with their Stage I transforms; ``point_labels`` over all canonical points; joints (None,
        one fitted joint per moving part).
        Diagnostics: ``stage1_loss_curves`` (T, iterations), ``appearance_loss`` (iterations,),
        ``n_binding_pairs``, ``pos_prompts`` / ``neg_prompts``, ``t_src`` / ``t_tgt``, track counts.
        A sample where no point moves gives identity transforms (K = 1) and a log line; one whose whole
        object moves as one rigid body (the segmentation's whole-body check) gives two parts, every point
        on part 1 and part 0 empty, as the rigid-object datasets lay it out.
    """
    from arthoi_bench.methods.arthoi.flow_segmentation import FlowSegmentationConfig, segment_parts

    if config.joint_opt and config.collision_body:
        raise UserError(
            "arthoi: option collision_body is not available with joint_opt (its L_c surfaces move with the "
            "object being optimised); use one or the other"
        )
    if config.collision_signed and config.collision_mesh:
        raise UserError(
            "arthoi: option collision_signed replaces the paper's L_c, which collision_mesh (on by default) "
            "already replaces; add -o collision_mesh=false to use it"
        )
    from arthoi_bench.methods.arthoi.stage2 import WINDOW_SCHEDULES

    if config.human_window_schedule not in WINDOW_SCHEDULES:
        raise UserError(
            f"arthoi: option human_window_schedule={config.human_window_schedule!r} is not one of "
            f"{', '.join(WINDOW_SCHEDULES)}"
        )
    from arthoi_bench.methods.arthoi.stage1 import JOINT_TYPES

    joint_types = ("prompt", *JOINT_TYPES)
    if config.joint_type not in joint_types:
        raise UserError(
            f"arthoi: option joint_type={config.joint_type!r} is not one of {', '.join(joint_types)}"
        )
    start = time.perf_counter()
    timings: dict[str, float] = {}

    tic = time.perf_counter()
    segmentation = segment_parts(
        sample,
        config=FlowSegmentationConfig(
            occluder_aware=config.occluder_aware, occluder_margin_px=config.occluder_margin_px,
            region_veto=config.region_veto, region_pixel_k=config.region_pixel_k,
            fill_through=config.fill_through,
        ),
    )
    timings["segmentation"] = time.perf_counter() - tic
    render = segmentation.diagnostics["render"]

    tic = time.perf_counter()
    cloud, appearance_loss = build_cloud(sample, config, ctx, render)
    timings["gaussians"] = time.perf_counter() - tic
    point_part = np.asarray(segmentation.parts, dtype=np.int64)
    part_of_gaussian = point_part[cloud.point_index]
    is_dynamic = part_of_gaussian > 0
    n_parts = int(part_of_gaussian.max()) if len(part_of_gaussian) else 0
    diagnostics: dict[str, Any] = {
        "appearance_loss": appearance_loss,
        "pos_prompts": np.asarray(segmentation.pos_prompts, dtype=np.float64),
        "neg_prompts": np.asarray(segmentation.neg_prompts, dtype=np.float64),
        "t_src": int(segmentation.t_src),
        "t_tgt": int(segmentation.t_tgt),
        "n_gaussians": len(cloud),
        "n_dynamic_gaussians": int(is_dynamic.sum()),
        "n_dynamic_tracks": int(segmentation.diagnostics.get("n_dynamic_tracks", 0)),
        "n_moving_parts": n_parts,
    }
    if is_dynamic.all():  # a rigid object moved as a whole: one moving part, an empty static base
        ctx.log(f"arthoi: sample '{sample.id}': the whole object moves as one rigid body (one moving part)")
    if not is_dynamic.any():
        ctx.log(f"arthoi: sample '{sample.id}': segmentation found no Gaussian moving; static result")
        static = _static_result(sample, 1, timings, diagnostics)
        still = np.zeros(len(cloud), dtype=np.int64)  # one static part: no contact frames, no targets
        human_motion = _human_stage(
            sample, cloud, still, static.object_motion.part_transforms, config, ctx, timings, diagnostics,
            static.object_motion.point_labels,
        )  # fmt: skip
        timings["total"] = time.perf_counter() - start
        return dataclasses.replace(static, human_motion=human_motion)

    pairs = _gaussian_pairs(
        np.asarray(segmentation.binding_pairs, dtype=np.int64), sample.canonical_object.points, cloud,
        is_dynamic,
    )  # fmt: skip
    diagnostics["n_binding_pairs"] = len(pairs)

    tic = time.perf_counter()
    binding = track_object(sample, cloud, render.point_visible, config)
    timings["tracking"] = time.perf_counter() - tic
    diagnostics["n_tracks"] = binding.n_tracked
    diagnostics["n_bound_tracks"] = binding.n_bound

    if config.joint_opt:
        if config.collision_mesh and sample.pose_prior is not None:
            ctx.log(
                f"arthoi: sample '{sample.id}': joint_opt keeps the paper's L_c (collision_mesh is for "
                "the decoupled Stage II: the object moves in the joint optimisation)"
            )
        return _joint_result(
            sample, cloud, point_part, part_of_gaussian, binding, pairs, config, ctx, start, timings,
            diagnostics,
        )  # fmt: skip
    tic = time.perf_counter()
    stage1 = run_stage1_logged(
        sample, cloud, part_of_gaussian, binding, pairs if len(pairs) else None, config, ctx, "arthoi stage I"
    )
    timings["stage1"] = time.perf_counter() - tic
    diagnostics["stage1_loss_curves"] = summed_loss_curves(stage1)
    diagnostics["stage1_iterations"] = np.sum([np.asarray(r.timings["iterations"]) for r in stage1], axis=0)
    # Per moving part: frames whose pose the hinge (or slide) search replaced, where the hinge became a box
    # edge and where the part began to slide.
    diagnostics["stage1_relocalised"] = np.stack([np.asarray(r.timings["relocalised"]) for r in stage1])
    diagnostics["stage1_edge_hinge_from"] = np.array([r.timings["edge_hinge_from"] for r in stage1])
    diagnostics["stage1_slide_from"] = np.array([r.timings["slide_from"] for r in stage1])

    moving = [r.part_transforms for r in stage1]
    transforms = np.stack([np.broadcast_to(np.eye(4), moving[0].shape), *moving])
    points = sample.canonical_object.points
    joints = [fit_part_joint(moving[k - 1], points[point_part == k], config) for k in range(1, n_parts + 1)]
    tic = time.perf_counter()
    outputs = write_outputs(
        sample, cloud, part_of_gaussian, part_of_gaussian, transforms, stage1, config, ctx
    )
    if outputs:
        timings["outputs"] = time.perf_counter() - tic
        diagnostics["outputs"] = outputs
    human_motion = _human_stage(
        sample, cloud, part_of_gaussian, transforms, config, ctx, timings, diagnostics, point_part
    )
    joint_names = ", ".join(j.joint_type if j is not None else "none" for j in joints)
    ctx.log(
        f"arthoi: sample '{sample.id}': {n_parts} moving part(s), {int(is_dynamic.sum())}/{len(cloud)} "
        f"dynamic Gaussians, {len(pairs)} binding pairs, {binding.n_bound}/{binding.n_tracked} bound "
        f"tracks, joint(s) {joint_names}, stage I {timings['stage1']:.1f} s; hinge search taken on "
        f"{diagnostics['stage1_relocalised'].sum(axis=1).tolist()} frame(s) per part, box-edge hinge from "
        f"frame {diagnostics['stage1_edge_hinge_from'].tolist()}, sliding from frame "
        f"{diagnostics['stage1_slide_from'].tolist()} (−1: never)"
    )
    timings["total"] = time.perf_counter() - start
    return HOIResult(
        sample_id=sample.id, method=SPEC.name, ablation="full", n_frames=sample.n_frames, fps=sample.fps,
        object_motion=ObjectMotion(
            part_transforms=transforms, point_labels=point_part, joints=(None, *joints)
        ),
        human_motion=human_motion, timings=timings, diagnostics=diagnostics,
    )  # fmt: skip


SPEC = MethodSpec(
    name="arthoi",
    description=(
        "ArtHOI: flow-based part segmentation (one part per rigid motion group) + per-frame SE(3) of each "
        "moving part (Stage I, L_r^o + L_a + L_s + L_tr), then, on samples with a pose prior, the human "
        "refined over all frames (Stage II, L_r^h + L_p + L_fs + L_s + L_k + L_c)"
    ),
    config_cls=ArthoiConfig,
    run=run,
    ablations={
        "full": Ablation("all Stage I losses (the paper's weights)"),
        "joint_opt": Ablation(
            "object and human optimised together in one stage over all frames, all losses",
            {"joint_opt": True},
        ),
        "no_La": Ablation("without the articulation-preserving binding loss", {"use_La": False}),
        "no_Lk": Ablation("without the kinematic (contact) loss of Stage II", {"use_Lk": False}),
        "no_Ls": Ablation("without the smoothness loss (both stages)", {"use_Ls": False}),
        "no_Ltr": Ablation("without the tracking loss", {"use_Ltr": False}),
        "prior_human": Ablation(
            "Stage I as in full; the human is the pose prior unchanged (no Stage II step): the row "
            "Stage II is compared with (not in the paper's table)",
            {"human_iterations": 0},
        ),
    },
    capabilities=frozenset({"HOI", "RGB", "Art", "Phy", "ZS"}),
    kind="method",
    reference="ArtHOI (paper/arthoi-paper.tex)",
)
