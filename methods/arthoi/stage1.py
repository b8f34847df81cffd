"""ArtHOI Stage I: per-frame SE(3) articulation of the dynamic part (paper §3.3, DESIGN.md §5).

Object Gaussians follow ``μ_i(t) = w_i^d T^d(t) μ_i(0) + w_i^s μ_i(0)`` with hard weights from the
flow-based segmentation (``is_dynamic``). For each frame ``t = 1 … T−1`` in turn, ``T^d(t)`` (canonical →
world, canonical = world at frame 0) minimises

    L = L_r^o + λ_a L_a + λ_s L_s + λ_tr L_tr

with Adam, gradient-norm clipping and early stopping; ``T^d(0) = I``.

Parametrisation (our choice; the paper's lr 1e-4 was for its own): each frame optimises a 6-vector
increment ``ξ = (ω, v)`` — ω an axis-angle rotation in radians, v a translation in metres — applied on
the left of the warm start ``W`` *about the dynamic part's centroid c in W* (detached):
``T = Tr(c) · [R(ω) | v] · Tr(−c) · W``. Rotating about the part's own centroid rather than the world
origin decouples rotation from translation (a rotation about a far-away origin would also translate the
part by metres), so one learning rate per block fits any scene. Defaults: lr_rotation = 1e-2 rad and
lr_translation = 1e-3 m (Adam's step is about lr per iteration).

Losses (all differentiable in ξ):

- ``L_r^o`` (paper Eq. "reconstruction"): mean over the object's box of ``M(t)·‖R(G(t)) − I(t)‖²``
  (RGB in [0, 1], rendered over black; only pixels inside the observed object mask, so the background
  and occluders do not pull) plus ``β · mean (S(α) − M(t))²``. The paper's silhouette is "alpha
  thresholding", which has no gradient; ``S(α) = sigmoid((α − ½)/τ)`` is its smooth version. Raw alpha
  would be biased: a binary mask against soft edges (and α < 1 inside) is not minimised at the true
  pose. On the test scene (photometric only, 30° over 6 frames) raw alpha with β = 1 ended 8° off,
  β = 0.1 with τ = 0.03 (the defaults) 0.7° off, β = 0 (RGB alone) 0.04° off: the silhouette stays as
  the paper's term for real videos, where the object's colours are less distinctive, with a small β.
  At this scale L_tr outweighs L_r^o by about 1000×. ``image_sums`` makes both the paper's sums over
  pixels, counted in video pixels (a render pixel at ``resolution_scale`` s counts 1/s²): then the image
  terms lead. Measured (docs/arthoi.md): that fixes the hinge cabinet, whose doors' tracks drift as
  they turn edge-on while their silhouette says where they are, and breaks the metaworld door, drawer
  and microwave, where the image terms pull the part back towards its rest pose; so it is off by default.
- ``L_a`` (paper Eq. L_a): sum over binding pairs (dynamic d, static s) of
  ``(‖μ_d(t) − μ_s‖ − ‖μ_d(0) − μ_s‖)²``, metres², exactly as the paper writes it.
- ``L_s``: the paper only says it "penalizes abrupt changes in T^d(t)". We use a constant-velocity
  (second-difference) penalty on relative poses, ``‖Δ_t − Δ_{t−1}‖_F²`` with ``Δ_t = T_t T_{t−1}⁻¹`` as 4×4
  matrices, translations divided by ``smooth_length_m`` so the rotation block (radians-like, ‖R_a − R_b‖_F²
  ≈ 2θ²) and the translation block are commensurate. Frobenius rather than a matrix log: no arccos whose
  gradient blows up at the identity. At ``t = 1`` there is no velocity to compare with (``T_{t−2}``
  is missing) and ``L_s`` is skipped: penalising ``Δ_1 − I`` instead would pull the first frame, and
  through the warm starts every later one, back towards the rest pose.
- ``L_tr`` (paper Eq. L_tr): mean over usable tracks of ``ρ(‖p̂ − p‖) / track_norm_px²`` where
  ``p̂ = Σ_k w_k π(T μ_k(0))`` is the weighted projection of the Gaussians a track is bound to (one
  Gaussian, or K with weights as in the paper's soft influence) in full-resolution pixels. Only tracks
  bound to dynamic Gaussians count (static ones carry no motion). The paper's ρ is the square; ours is
  by default the Cauchy kernel ``ρ(r) = c² log(1 + r²/c²)`` (c = ``track_robust_px``; equal to r² for
  r ≪ c), because a few tracks always follow the wrong thing — a static point that the segmentation put
  on the moving part, a track that slid off the part's edge: on the metaworld door, 44 of 189 tracks
  bound to dynamic Gaussians lay on the static frame, and under L2 they held the door back until the
  estimate lagged 20° behind (then the warm starts ran away). ``track_robust_px = 0`` is the paper's L2.

Beyond the paper (tested on a scene with a known answer):

- **Presolve** (``presolve_iterations``, 200 by default): before the rendered iterations, Adam runs on
  the terms that need no render (λ_tr L_tr + λ_a L_a + λ_s L_s) from the warm start, with the same
  increment, learning rates, clipping and early stopping; the rendered iterations (and the crop) then
  start from its result, and ``max_step_deg`` still counts from the warm start. L_tr outweighs L_r^o,
  so most rendered iterations only followed the tracks; a presolve iteration costs a projection of the
  tracks' Gaussians instead of a render (two-door cabinet: Stage I 160 → 88 s, docs/arthoi.md).

- **Occluders** (``occluder_aware``, on by default; samples with a human mask): the silhouette term of
  ``L_r^o`` skips the pixels the human covers (grown by one pixel for its blended edge). There the object
  mask is 0 whether or not the part is behind, so the plain term pushes the part out from under the
  hand and arm. The photometric term needs nothing: it only reads pixels inside the object mask, which
  excludes the human. The L_tr tracks drop out where they come near the human
  (:class:`~arthoi_bench.methods.common.point_tracking.OccluderAwareTracker`, in ``method.py``).
- **Joint prior** (``joint_prior``; off here, on in the ``arthoi`` method): once a part has turned
  ``joint_prior_min_deg`` (15°), a revolute joint is fitted to its poses so far after every frame
  (:func:`fit_hinge_prior`) and the next frame adds ``λ_j L_j``, the mean over the part's points of
  ``max(0, d − joint_prior_margin_m)² / joint_prior_m²`` with d a point's distance from where a rotation
  about that hinge by the pose's own twist angle puts it (:func:`hinge_residual`). A door is one degree of
  freedom; per-frame 6-DoF poses let it tilt off its hinge where the image says little. Only for objects
  with a static base.
- **Hinge snapping** (``hinge_snap_deg``; off here, 20° in the ``arthoi`` method): a fitted hinge axis
  within that angle of an edge direction of the part's oriented bounding box (:func:`box_axes`, trimmed
  of stray points) is turned onto it and its pivot refitted (:func:`fit_hinge_prior`): doors and lids
  turn about an edge, and a hinge fitted to the first degrees of noisy poses is tilted by their errors.
- **Hinge relocalisation** (``hinge_relocalise``; off here, on in the ``arthoi`` method): once a part has
  a joint prior, on frames where it is held or keeps under ``relocalise_track_share`` of its frame-0
  tracks, its hinge angle is searched for the silhouette that best matches the observed mask
  (:func:`relocalise_on_hinge`); the searched pose replaces the solved one when its IoU is
  ``relocalise_min_gain`` higher, unless the part's live frame-0 tracks (bound at the true pose) lie a
  median of over ``relocalise_track_px`` from it. The next frame then extrapolates no velocity. Tracks
  re-seeded at a wrong pose agree with it, and a door held edge-on (no Gaussian facing the camera to
  bind new tracks to) never moves again: the silhouette is the evidence that has no history.
- **Edge hinge** (``hinge_edge_search``; off here, on in the ``arthoi`` method): on the frames the hinge
  search runs, it also searches along the edge of the part's trimmed bounding box (:func:`box_edge_lines`)
  that runs along the box axis nearest the fitted hinge and about which the poses so far turn most
  nearly (:func:`edge_hinge`). Once that search's best silhouette IoU beats the fitted hinge's by
  ``relocalise_min_gain``, the edge is the part's hinge from then on (refitted each frame among the
  four edges). Doors, lids and flaps turn about an edge; the least-squares pivot of poses that lag
  or drift does not (27 cm off a door's hinge with its axis within 0.5°), and a search along a wrong
  hinge finds wrong angles. The silhouette decides, because a segmentation that takes in more than
  the panel gives a box whose edges are no hinge either (always using the edge broke two synth-artic
  samples).
- **Slides** (``slide_search``; off here and in the ``arthoi`` method: measured, docs/arthoi.md): on the
  frames the hinge search runs, and while the solved pose has turned at most ``slide_max_turn_deg``
  about the part's hinge, pure translations of the part along its box axes and the whole object's
  (:func:`distinct_axes`) are searched too (:func:`search_slide`, ``±slide_range_m`` about the solved
  pose's slide coordinate);
  once the best slide's IoU beats the best hinge pose's and the solved pose's by ``relocalise_min_gain``
  (scored in one box) and the frame-0 tracks do not veto it, the part slides: its poses so far are put
  onto that slide (:func:`slide_distance`), later frames are solved for translation only and put onto
  it, and the slide alone is searched where the hinge was. The hinge prior applies to any part that
  turns: a drawer whose estimate turns (tracks on a small front seen from the side) gets a hinge and
  searches along it, and nothing offered it the right motion. The turn bound: a microwave 45° into its
  opening, whose turn no single frame's silhouette tells from a slide (a slide won one frame), is
  committed to turning. Left off because one frame's silhouette decides: on synth-hoi it made the
  metaworld drawer slide at one method seed of three and a microwave slide at another.
- **Known joint type** (``joint_type``; ``"auto"`` here, read from the prompt in the ``arthoi`` method:
  :func:`joint_type_of_prompt`): ``"prismatic"`` solves every moving part of an object with a static
  base for translation only from frame 1 and never fits it a hinge. Once the solved pose has moved the
  part ``slide_commit_m`` (5 cm), the slide search (all axes of :func:`distinct_axes`, in one box) runs
  each frame; when its best axis has been the same on ``slide_commit_frames`` (3) frames in a row, each
  with a slide of ``slide_commit_m``, the part slides along it as above (poses so far put onto it, the
  frame-0 tracks' veto included). Near rest the silhouette hardly tells the axes apart, and the first
  frame of motion can pick the wrong one (synth-hoi proc drawer). Free translations alone run away
  where the tracks are few (synth-hoi metaworld drawer: 32 cm off). ``"revolute"`` offers no slide.
- **Measured and left off** (docs/arthoi.md, synth-hoi): ``relocalise_part_pixels`` (the hinge search
  scores only pixels the rest of the object does not cover), ``hinge_project_deg`` (solved poses replaced
  by the rotation about the fitted hinge by their twist) and ``translation_only`` (the rotation frozen at
  the warm start's: a drawer's hypothesis). Each made some samples better and others worse.
- **Hold** (``min_part_tracks``; 0 here, 6 in the methods): a part with fewer usable L_tr targets at a frame
  keeps its last pose there; with no tracks the constant-velocity warm starts compound and the part spins.
- **Colour gain** (``colour_gain``, on by default): the dynamic Gaussians' colours are multiplied by a
  per-frame RGB gain optimised with the pose (warm-started from t−1). The appearance is fitted to frame 0
  only, and a part that turns changes its shading (synth-artic and real videos are lit). Without a gain
  the photometric minimum moves off the true pose: on the metaworld door at a 24° opening, with the
  true part labels, RGB alone was lowest 1° away from the truth.

Numerical safety: an iteration whose loss or gradient is not finite ends the frame (the best finite
iterate is kept), and every returned pose is projected back onto SO(3) (:func:`orthonormalise`), so
products of many warm starts cannot drift off the rotation group. An iterate turned more than
``max_step_deg`` (5°) from the warm start is never returned: parts do not turn that much between two
video frames beyond the constant-velocity guess (the largest such turn returned on the ten single-part
samples of the default set was 1.8°, where the bound changes nothing). It was added for the two-door
cabinets, where a door turning edge-on jumped 42° in one frame (its tracks lost); it bounds such jumps
but did not cure them — the estimate still ran away over several frames (the warm start's velocity
grew). What cured the runaway is re-seeding the dying tracks (``refresh``, :mod:`track_refresh`).

Rendering cost is kept to what the losses need: the image is cropped to the object's box (target mask of
this frame ∪ the warm start's projected Gaussians, plus a margin) by shifting K's principal point, and
optionally rendered at ``resolution_scale``; targets are area-resampled to the same grid. With
``crop_to_part`` (default) only the moving part's box (its warm start's projected Gaussians plus the margin)
is rendered: nothing outside it depends on the part's pose, so the gradients are those of the object's
box and the losses differ from the object-box crop by a constant (the static pixels outside the part's
box; the image terms still divide by the object box's pixel count, or with ``image_sums`` count video
pixels), so the losses keep their balance.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from arthoi_bench.geometry.rotations import geodesic_angle

if TYPE_CHECKING:
    from torch import Tensor

    from arthoi_bench.api import Camera, Sample
    from arthoi_bench.methods.arthoi.object_gaussians import GaussianCloud


# ------------------------------------------------------------------------------------------ config
JOINT_TYPES = ("auto", "prismatic", "revolute")
"""Values of :attr:`Stage1Config.joint_type`."""

SLIDE_WORDS = frozenset({"slide", "slides", "sliding", "slid"})
"""Words that say the motion is a slide whatever slides ("a sliding door")."""
DRAWER_WORDS = frozenset({"drawer", "drawers"})
"""Parts that slide."""
HINGED_WORDS = frozenset(
    {"door", "doors", "lid", "lids", "flap", "hinge", "hinged", "laptop", "swing", "swings"}
)
"""Parts and motions that turn about a hinge."""


def joint_type_of_prompt(prompt: str) -> str:
    """The joint a text prompt names: one of :data:`JOINT_TYPES`.

    ``"prismatic"`` when it says the motion slides (``"A sliding cabinet door opens."``) or names a
    drawer and nothing hinged (``"The person is opening the drawer."``); ``"revolute"`` when it names a
    hinged part or motion and no drawer (``"A fridge door opens."``); ``"auto"`` otherwise (``"The
    person is opening the cabinet."``, or a drawer and a door together).
    """
    words = set(re.findall(r"[a-z]+", prompt.lower()))
    if words & SLIDE_WORDS or (words & DRAWER_WORDS and not words & HINGED_WORDS):
        return "prismatic"
    if words & HINGED_WORDS and not words & DRAWER_WORDS:
        return "revolute"
    return "auto"


@dataclass(frozen=True)
class Stage1Config:
    """Settings of Stage I (loss weights: the paper's §4 values)."""

    iterations: int = field(default=200, metadata={"help": "most Adam iterations per frame"})
    lr_rotation: float = field(
        default=1e-2, metadata={"help": "Adam lr of the axis-angle increment ω, radians per step"}
    )
    lr_translation: float = field(
        default=1e-3, metadata={"help": "Adam lr of the translation increment v, metres per step"}
    )
    beta_silhouette: float = field(default=0.1, metadata={"help": "weight β of the silhouette L2 in L_r^o"})
    image_sums: bool = field(
        default=False,
        metadata={
            "help": "L_r^o as the paper's sums over pixels (video pixels: a render pixel at resolution_scale "
            "s counts 1/s²) instead of means over the object's box"
        },
    )
    silhouette_temperature: float = field(
        default=0.03, metadata={"help": "τ of the soft alpha threshold sigmoid((α − ½)/τ)"}
    )
    lambda_tr: float = field(default=2.0, metadata={"help": "weight λ_tr of the tracking loss"})
    lambda_a: float = field(default=0.05, metadata={"help": "weight λ_a of the binding-pair loss"})
    lambda_s: float = field(default=1.0, metadata={"help": "weight λ_s of the smoothness loss"})
    track_norm_px: float = field(
        default=1.0, metadata={"help": "L_tr divides squared pixel errors by this squared, pixels"}
    )
    track_robust_px: float = field(
        default=3.0,
        metadata={"help": "Cauchy scale c of L_tr, pixels: c² log(1 + r²/c²) per track (0: plain L2)"},
    )
    smooth_length_m: float = field(
        default=0.1, metadata={"help": "L_s divides translation differences by this, metres"}
    )
    early_stop_rel: float = field(
        default=1e-4, metadata={"help": "stop when the best loss improved less than this, relatively"}
    )
    patience: int = field(
        default=15, metadata={"help": "iterations without such improvement before stopping"}
    )
    colour_gain: bool = field(
        default=True,
        metadata={"help": "fit a per-frame RGB gain of the dynamic Gaussians (shading changes as they turn)"},
    )
    lr_gain: float = field(default=1e-2, metadata={"help": "Adam lr of the colour gain, per step"})
    grad_clip: float = field(default=1.0, metadata={"help": "gradient-norm clip of the increment"})
    presolve_iterations: int = field(
        default=200,
        metadata={
            "help": "before the rendered iterations, at most this many Adam steps on the terms that need no "
            "render (L_tr, L_a, L_s) from the warm start; 0: none"
        },
    )
    max_step_deg: float = field(
        default=5.0,
        metadata={"help": "an iterate turned more than this from the warm start is never returned, degrees"},
    )
    resolution_scale: float = field(
        default=1.0, metadata={"help": "render at this fraction of the video size"}
    )
    crop: bool = field(default=True, metadata={"help": "render only the object's box plus a margin"})
    crop_margin_px: int = field(default=8, metadata={"help": "margin around the object's box, video pixels"})
    crop_to_part: bool = field(
        default=True,
        metadata={"help": "render only the moving part's box (losses still per object-box pixel)"},
    )
    backend: str = field(default="auto", metadata={"help": "rasterizer backend: auto, torch, numba, gsplat"})
    occluder_aware: bool = field(
        default=True,
        metadata={"help": "the silhouette term ignores pixels under the human's mask (grown by 1 px)"},
    )
    joint_prior: bool = field(
        default=False,
        metadata={
            "help": "once a part has turned joint_prior_min_deg, keep its pose near a revolute joint fitted "
            "to its poses so far (L_j; only for objects with a static base; beyond the paper)"
        },
    )
    lambda_j: float = field(default=1.0, metadata={"help": "weight λ_j of the joint prior L_j"})
    joint_prior_m: float = field(
        default=0.01, metadata={"help": "L_j divides squared distances off the joint by this squared, metres"}
    )
    joint_prior_margin_m: float = field(
        default=0.0,
        metadata={"help": "L_j ignores the first this-many metres of each point's distance off the joint"},
    )
    joint_prior_min_deg: float = field(
        default=15.0, metadata={"help": "L_j starts once the part has turned this far, degrees"}
    )
    min_part_tracks: int = field(
        default=0,
        metadata={
            "help": "with L_tr: a part with fewer usable tracks than this at a frame keeps its last pose "
            "there (0: always optimised)"
        },
    )
    hinge_snap_deg: float = field(
        default=0.0,
        metadata={
            "help": "a fitted hinge axis within this many degrees of an edge direction of the part's "
            "oriented bounding box is turned onto it (0: off; beyond the paper)"
        },
    )
    hinge_edge_search: bool = field(
        default=False,
        metadata={
            "help": "with hinge_relocalise: the hinge search also tries the edge of the part's oriented "
            "bounding box the poses so far turn about most nearly; once its best silhouette beats the fitted "
            "hinge's by relocalise_min_gain, that edge is the part's hinge from then on (beyond the paper)"
        },
    )
    hinge_edge_trim_percent: float = field(
        default=1.0,
        metadata={"help": "hinge_edge_search's box spans these percentiles of the part's points, per end"},
    )
    slide_search: bool = field(
        default=False,
        metadata={
            "help": "with hinge_relocalise: the hinge search also tries slides of the part along its box "
            "axes; once a slide's silhouette beats the hinges' by relocalise_min_gain, the part slides from "
            "then on: its poses so far are put onto that slide, later ones are solved for translation and "
            "put onto it, and the slide is searched where the hinge was (beyond the paper)"
        },
    )
    slide_range_m: float = field(
        default=0.15,
        metadata={"help": "the slide search covers this many metres either side of the solved pose's slide"},
    )
    slide_step_m: float = field(
        default=0.02, metadata={"help": "coarse step of the slide search (then a quarter of it), metres"}
    )
    slide_max_turn_deg: float = field(
        default=30.0,
        metadata={"help": "a part whose solved pose has turned further about its hinge is offered no slide"},
    )
    hinge_relocalise: bool = field(
        default=False,
        metadata={
            "help": "once a part has a joint prior, search its hinge angle for the pose whose silhouette "
            "best matches the observed mask after each frame, and take it when it matches clearly better "
            "(beyond the paper)"
        },
    )
    relocalise_range_deg: float = field(
        default=30.0, metadata={"help": "the hinge search covers this many degrees either side, degrees"}
    )
    relocalise_step_deg: float = field(
        default=2.0, metadata={"help": "coarse step of the hinge search (then a quarter of it), degrees"}
    )
    relocalise_min_gain: float = field(
        default=0.02,
        metadata={"help": "silhouette IoU gain over the solved pose needed to take the searched pose"},
    )
    relocalise_check_tracks: int = field(
        default=6,
        metadata={"help": "with at least this many live frame-0 tracks on the part, they can veto a search"},
    )
    relocalise_track_px: float = field(
        default=3.0,
        metadata={
            "help": "a searched pose is not taken when it puts the part's live frame-0 tracks further than "
            "this from their Gaussians (median), pixels"
        },
    )
    translation_only: bool = field(
        default=False,
        metadata={"help": "optimise the translation only: the rotation stays the warm start's (a slide)"},
    )
    joint_type: str = field(
        default="auto",
        metadata={
            "help": "the moving parts' joint when known beforehand: 'auto' (the poses decide), 'prismatic' "
            "(every moving part of an object with a static base slides: solved for translation, no hinge, "
            "its slide axis found by the slide search) or 'revolute' (no part is offered a slide)"
        },
    )
    slide_commit_m: float = field(
        default=0.05,
        metadata={
            "help": "with joint_type 'prismatic': the slide search for a part's axis runs once its solved "
            "pose has moved it this far, and a frame's best axis counts only if its slide is as long, metres"
        },
    )
    slide_commit_frames: int = field(
        default=3,
        metadata={
            "help": "with joint_type 'prismatic': the slide axis is taken once the search's best axis has "
            "been the same on this many frames in a row (each with a slide of slide_commit_m)"
        },
    )
    hinge_project_deg: float = field(
        default=0.0,
        metadata={
            "help": "once a part with a joint prior has turned this far, each solved pose is replaced by the "
            "rotation about the hinge by its twist angle (0: off)"
        },
    )
    relocalise_part_pixels: bool = field(
        default=False,
        metadata={
            "help": "the hinge search scores its IoU only over the pixels the rest of the object does not "
            "cover (where only the part can change the silhouette)"
        },
    )
    relocalise_track_share: float = field(
        default=0.5,
        metadata={
            "help": "the hinge search runs where the part is held or keeps fewer than this share of the "
            "frame-0 tracks it had at frame 1 (above 1: on every frame)"
        },
    )
    use_La: bool = field(default=True, metadata={"help": "use the binding-pair loss L_a"})
    use_Ls: bool = field(default=True, metadata={"help": "use the smoothness loss L_s"})
    use_Ltr: bool = field(default=True, metadata={"help": "use the tracking loss L_tr"})


@dataclass(frozen=True)
class CloudTensors:
    """Canonical Gaussians as float32 torch tensors (what :func:`optimise_frame` renders).

    Attributes:
        means: (N, 3) canonical (= world at frame 0), metres.
        quats: (N, 4) wxyz.
        scales: (N, 3) standard deviations, metres.
        opacities: (N,) in [0, 1].
        colors: (N, 3) RGB in [0, 1].
    """

    means: Tensor
    quats: Tensor
    scales: Tensor
    opacities: Tensor
    colors: Tensor

    @classmethod
    def from_cloud(cls, cloud: GaussianCloud, dtype: torch.dtype = torch.float32) -> CloudTensors:
        """Convert a numpy :class:`GaussianCloud`."""

        def conv(array: np.ndarray) -> Tensor:
            return torch.as_tensor(np.asarray(array), dtype=dtype)

        return cls(
            conv(cloud.means),
            conv(cloud.quats),
            conv(cloud.scales),
            conv(cloud.opacities),
            conv(cloud.colors),
        )


@dataclass(frozen=True)
class Stage1Result:
    """Output of :func:`run_stage1`.

    Attributes:
        part_transforms: (T, 4, 4) float64 canonical → world transform of the dynamic part per frame.
        loss_curves: (T, iterations) total loss per iteration, NaN after early stopping (row 0 all NaN).
        timings: ``total_s``, ``per_frame_s`` (T,) seconds, ``iterations`` (T,) iterations run,
            ``colour_gain`` (T, 3) fitted gains (ones when off); :func:`run_stage1_logged` adds the
            counters ``tracks_refreshed`` (re-seedings of the part's L_tr tracks), ``tracks_added`` and
            ``tracks_culled``; ``joint_prior_from``: the first frame the joint prior applied to (−1:
            never); ``held`` (T,) bool: frames where the part kept its last pose (``min_part_tracks``);
            ``relocalised`` (T,) bool: frames whose pose the hinge search replaced and ``search_iou``
            (T, 2) the silhouette IoU of the solved pose and of the search's best (NaN: no search;
            ``hinge_relocalise``), ``relocalise_vetoed`` (T,) bool: searched poses the frame-0 tracks
            refused; ``hinge_projected`` (T,) bool: poses put onto the hinge (``hinge_project_deg``);
            ``edge_hinge_from``: the frame from which the part's hinge is a box edge (−1: never;
            ``hinge_edge_search``); ``slide_from``: the frame from which the part slides (−1: never;
            ``slide_search``), its poses then all pure translations along one direction.
    """

    part_transforms: np.ndarray
    loss_curves: np.ndarray
    timings: dict[str, Any]


# ------------------------------------------------------------------------------------------ poses
def _skew(vector: Tensor) -> Tensor:
    """(3, 3) cross-product matrix of a (3,) vector."""
    x, y, z = vector.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack([zero, -z, y, z, zero, -x, -y, x, zero]).reshape(3, 3)


def pose_from_increment(omega: Tensor, v: Tensor) -> Tensor:
    """Rigid transform ``[R(ω) | v]`` with Rodrigues' formula, differentiable everywhere (also at ω = 0).

    Args:
        omega: (3,) axis-angle rotation, radians (right-hand rule about ``ω/‖ω‖``).
        v: (3,) translation, metres.

    Returns:
        (4, 4) transform in ``omega``'s dtype.
    """
    theta_sq = (omega * omega).sum()
    small = theta_sq < 1e-8
    # The unused branch must stay finite for the gradient of torch.where to be finite: feed it θ² = 1.
    theta = torch.sqrt(torch.where(small, torch.ones_like(theta_sq), theta_sq))
    sin_term = torch.where(small, 1 - theta_sq / 6, torch.sin(theta) / theta)
    cos_term = torch.where(small, 0.5 - theta_sq / 24, (1 - torch.cos(theta)) / theta**2)
    skew = _skew(omega)
    rot = torch.eye(3, dtype=omega.dtype) + sin_term * skew + cos_term * (skew @ skew)
    top = torch.cat([rot, v.to(omega.dtype)[:, None]], dim=1)
    bottom = torch.tensor([[0.0, 0.0, 0.0, 1.0]], dtype=omega.dtype)
    return torch.cat([top, bottom], dim=0)


def _translation(offset: Tensor) -> Tensor:
    """(4, 4) pure translation by a (3,) offset."""
    out = torch.eye(4, dtype=offset.dtype)
    out[:3, 3] = offset
    return out


def _invert(transform: Tensor) -> Tensor:
    """Inverse of a (4, 4) rigid transform."""
    rot_t = transform[:3, :3].T
    top = torch.cat([rot_t, -(rot_t @ transform[:3, 3])[:, None]], dim=1)
    return torch.cat([top, transform[3:]], dim=0)


def orthonormalise(transform: Tensor) -> Tensor:
    """The nearest rigid transform: the rotation block projected onto SO(3) by SVD, translation kept.

    Args:
        transform: (4, 4) nearly rigid transform.

    Returns:
        (4, 4) transform whose rotation block is exactly orthonormal with determinant +1.
    """
    u, _, vh = torch.linalg.svd(transform[:3, :3])
    fix = torch.ones(3, dtype=transform.dtype)
    fix[2] = torch.sign(torch.linalg.det(u @ vh))
    out = transform.clone()
    out[:3, :3] = (u * fix) @ vh
    out[3] = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=transform.dtype)
    return out


def warm_start(t_prev: Tensor, t_prev2: Tensor | None) -> Tensor:
    """Linear extrapolation ``T_{t−1} (T_{t−2}⁻¹ T_{t−1})`` of the last two poses, or ``T_{t−1}`` alone.

    Args:
        t_prev: (4, 4) pose at t−1.
        t_prev2: (4, 4) pose at t−2, or None.

    Returns:
        (4, 4) initial pose at t.
    """
    if t_prev2 is None:
        return t_prev.clone()
    # Constant velocity: the last step Δ = T_{t−1} T_{t−2}⁻¹ (world frame) applied once more; by
    # associativity this is also T_{t−1} (T_{t−2}⁻¹ T_{t−1}), the step in the part's frame.
    return t_prev @ _invert(t_prev2) @ t_prev


@dataclass(frozen=True)
class HingePrior:
    """A revolute joint fitted to a part's poses so far, for the joint prior ``L_j`` (``joint_prior``).

    Attributes:
        axis: (3,) float64 unit axis, world at frame 0.
        pivot: (3,) float64 a point on the axis, metres.
        points: (P, 3) float64 canonical points of the part on which distances are measured, metres.
    """

    axis: Tensor
    pivot: Tensor
    points: Tensor


def twist_angle(rotation: Tensor, axis: Tensor) -> Tensor:
    """Signed twist of a rotation about a unit axis (swing–twist decomposition), radians.

    With the rotation's quaternion ``(w, v)`` (w ≥ 0), the twist is ``2 atan2(v·a, w)``: exact for a
    rotation about ``a`` and insensitive to the swing. Differentiable.

    Args:
        rotation: (3, 3) rotation matrix.
        axis: (3,) unit axis.
    """
    from arthoi_bench.render.gaussians import rotmat_to_quat

    quat = rotmat_to_quat(rotation)
    return 2.0 * torch.atan2(quat[1:] @ axis.to(rotation.dtype), quat[0])


def hinge_residual(pose: Tensor, prior: HingePrior, margin_m: float = 0.0) -> Tensor:
    """Mean over the prior's points of ``max(0, d − margin)²`` (m²): d, how far off the hinge a point is.

    d compares the point under ``pose`` with the same point turned about the hinge by the pose's own
    twist angle: 0 for every point exactly when ``pose`` is a rotation about the hinge.

    Args:
        pose: (4, 4) float64 canonical → world transform of the part.
        prior: the hinge.
        margin_m: distances up to this cost nothing, metres (0: the plain mean squared distance).
    """
    axis = prior.axis.to(pose.dtype)
    theta = twist_angle(pose[:3, :3], axis)
    hinge_rotation = pose_from_increment(axis * theta, torch.zeros(3, dtype=pose.dtype))[:3, :3]
    moved = prior.points @ pose[:3, :3].T + pose[:3, 3]
    on_hinge = (prior.points - prior.pivot) @ hinge_rotation.T + prior.pivot
    squared = ((moved - on_hinge) ** 2).sum(dim=-1)
    if margin_m <= 0:
        return squared.mean()
    # sqrt is not differentiable at 0: the clamp keeps the gradient finite where d = 0 (it is 0 there).
    distance = torch.sqrt(torch.clamp(squared, min=1e-18))
    return (torch.clamp(distance - margin_m, min=0.0) ** 2).mean()


def box_axes(points: np.ndarray, trim_percent: float = 2.0, rounds: int = 2) -> np.ndarray:
    """(3, 3) unit edge directions (rows) of a trimmed minimum-volume oriented bounding box of points.

    The minimum-volume box turns to take in a few stray points (a part's segmentation always has some):
    on five synth-hoi parts its edges lay 0–4.9° off the true hinge, PCA's axes 0.4–14.5°. So each round
    drops the points outside the ``trim_percent`` … ``100 − trim_percent`` percentiles along the box's
    axes and fits the box again (two rounds: 0–3.0° on the same parts).

    Args:
        points: (N, 3) canonical points of the part, metres.
        trim_percent: percentile trimmed at either end of each axis per round.
        rounds: trimming rounds.
    """
    import trimesh

    points = np.asarray(points, dtype=np.float64)

    def fit(subset: np.ndarray) -> np.ndarray:
        try:
            to_box, _ = trimesh.bounds.oriented_bounds(subset)
        except Exception:  # noqa: BLE001 - a degenerate hull (collinear or coplanar points): PCA's axes
            return np.linalg.svd(subset - subset.mean(axis=0), full_matrices=False)[2]
        return np.asarray(to_box[:3, :3], dtype=np.float64)  # rows: the box's axes in world

    if len(points) < 8:
        return np.eye(3)
    axes = fit(points)
    for _ in range(rounds):
        local = points @ axes.T
        low = np.percentile(local, trim_percent, axis=0)
        high = np.percentile(local, 100 - trim_percent, axis=0)
        inside = points[((local >= low) & (local <= high)).all(axis=1)]
        if len(inside) < 8:
            break
        points = inside
        axes = fit(points)
    return axes


def box_edge_lines(
    points: np.ndarray, axes: np.ndarray, trim_percent: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """The 12 edge lines of the oriented box with edge directions ``axes`` around a part's points.

    The box spans the ``trim_percent`` … ``100 − trim_percent`` percentiles of the points along each
    axis (a few stray points of the segmentation do not move its faces).

    Args:
        points: (N, 3) canonical points of the part, metres.
        axes: (3, 3) unit edge directions (rows), e.g. :func:`box_axes`.
        trim_percent: percentile trimmed at either end of each axis.

    Returns:
        ``(directions, through)``: (12, 3) unit direction of each edge line (the row of ``axes`` it runs
        along) and (12, 3) the midpoint of each edge, metres; edges along axis a are rows 4a … 4a + 3.
    """
    points = np.asarray(points, dtype=np.float64)
    axes = np.asarray(axes, dtype=np.float64)
    local = points @ axes.T
    low = np.percentile(local, trim_percent, axis=0)
    high = np.percentile(local, 100 - trim_percent, axis=0)
    directions, through = [], []
    for along in range(3):
        first, second = (b for b in range(3) if b != along)
        for u in (low[first], high[first]):
            for v in (low[second], high[second]):
                corner = np.zeros(3)
                corner[first], corner[second], corner[along] = u, v, 0.5 * (low[along] + high[along])
                directions.append(axes[along])
                through.append(corner @ axes)
    return np.array(directions), np.array(through)


def line_residuals(
    poses: np.ndarray, points: np.ndarray, directions: np.ndarray, through: np.ndarray
) -> np.ndarray:
    """Mean over poses and points of :func:`hinge_residual` (no margin) for each of several lines, batched.

    The twist of each pose about a line's direction a is ``2 atan2(a · vee(R − Rᵀ), 1 + tr R)``, the
    quaternion formula of :func:`twist_angle` with both arguments scaled by 4w > 0 (a rotation under
    180°; at exactly 180° it reads 0).

    Args:
        poses: (T, 4, 4) float64 canonical → world transforms.
        points: (P, 3) canonical points, metres.
        directions: (L, 3) unit line directions.
        through: (L, 3) a point on each line, metres.

    Returns:
        (L,) mean squared distance, m².
    """
    from arthoi_bench.geometry.rotations import axis_angle_to_matrix

    rotations, translations = poses[:, :3, :3], poses[:, :3, 3]
    moved = np.einsum("tij,pj->tpi", rotations, points) + translations[:, None]  # (T, P, 3)
    vee = np.stack(
        [
            rotations[:, 2, 1] - rotations[:, 1, 2],
            rotations[:, 0, 2] - rotations[:, 2, 0],
            rotations[:, 1, 0] - rotations[:, 0, 1],
        ],
        axis=-1,
    )  # (T, 3)
    cosine_term = 1.0 + np.trace(rotations, axis1=1, axis2=2)  # (T,)
    scores = np.empty(len(directions))
    for index, (direction, point) in enumerate(zip(directions, through, strict=True)):
        theta = 2.0 * np.arctan2(vee @ direction, cosine_term)
        about_line = axis_angle_to_matrix(direction, theta)  # (T, 3, 3)
        on_line = np.einsum("tij,pj->tpi", about_line, points - point) + point
        scores[index] = float(((moved - on_line) ** 2).sum(axis=-1).mean())
    return scores


def edge_hinge(
    poses: np.ndarray | Tensor,
    points: np.ndarray | Tensor,
    lines: tuple[np.ndarray, np.ndarray],
    fitted_axis: np.ndarray | Tensor,
) -> tuple[np.ndarray, np.ndarray]:
    """The box edge, along the box axis nearest a fitted hinge axis, about which a part's poses turn.

    The direction is the box axis nearest ``fitted_axis`` (a door's box edges along its other axes are
    no hinge of a motion that turns it about this one, but a line through a part that barely moves
    can score better than a true edge 18 cm off: a slab's edge along the axis of no rotation). Of the
    four edges along it, each is scored by the mean over the poses and the points of the squared
    distance between a point under the pose and the same point turned about the edge by the pose's own
    twist (:func:`hinge_residual`, no margin); the least wins.

    Args:
        poses: (t + 1, 4, 4) float64 canonical → world transforms so far.
        points: (P, 3) float64 canonical points of the part, metres.
        lines: ``(directions, through)`` of :func:`box_edge_lines` (edges along box axis a: rows 4a … 4a + 3).
        fitted_axis: (3,) the fitted hinge axis; the result is signed like it.

    Returns:
        ``(axis, pivot)``: (3,) unit axis and (3,) a point on it, metres.
    """
    directions, through = lines
    fitted_axis = np.asarray(fitted_axis, dtype=np.float64)
    along = int(np.argmax(np.abs(directions[::4] @ fitted_axis)))
    directions, through = directions[4 * along : 4 * along + 4], through[4 * along : 4 * along + 4]
    scores = line_residuals(
        np.asarray(poses, dtype=np.float64), np.asarray(points, dtype=np.float64), directions, through
    )
    best = int(np.argmin(scores))
    sign = 1.0 if float(directions[best] @ fitted_axis) >= 0 else -1.0
    return directions[best] * sign, through[best].copy()


def distinct_axes(first: np.ndarray, second: np.ndarray, min_deg: float = 5.0) -> np.ndarray:
    """(A, 3) the rows of ``first``, then those of ``second`` more than ``min_deg`` from every row kept.

    Directions are lines: a row and its negative are the same axis.
    """
    kept = [row for row in np.asarray(first, dtype=np.float64)]
    limit = np.cos(np.radians(min_deg))
    for row in np.asarray(second, dtype=np.float64):
        if all(abs(float(row @ other)) < limit for other in kept):
            kept.append(row)
    return np.stack(kept)


def snap_axis(axis: np.ndarray, directions: np.ndarray, max_deg: float) -> np.ndarray | None:
    """The row of ``directions`` (signed like ``axis``) within ``max_deg`` degrees of ``axis``, or None."""
    cosines = directions @ axis
    best = int(np.argmax(np.abs(cosines)))
    if np.degrees(np.arccos(np.clip(abs(cosines[best]), 0.0, 1.0))) > max_deg:
        return None
    return directions[best] * np.sign(cosines[best])


def fit_hinge_prior(
    poses: Tensor,
    part_points: Tensor,
    config: Stage1Config,
    max_points: int = 256,
    edge_directions: np.ndarray | None = None,
    edge_lines: tuple[np.ndarray, np.ndarray] | None = None,
) -> HingePrior | None:
    """The joint prior of a part from its poses at frames 0 … t, or None before it applies.

    None until the part has turned ``joint_prior_min_deg`` from frame 0 (the rotation threshold of
    :func:`~arthoi_bench.methods.common.joint_fit.fit_joint`, which fits the hinge to the poses so far). Only
    revolute parts: a prismatic prior was tried and locked a door whose estimate lagged in rotation
    while it translated (docs/arthoi.md).

    With ``hinge_snap_deg`` > 0 and ``edge_directions`` (the part's box edges, :func:`box_axes`), a fitted
    axis that close to an edge direction is turned onto it and the pivot refitted for that direction:
    doors, lids and flaps turn about one of their edges, and a hinge fitted to the first few poses
    (each a little off where the tracks were poor) is tilted by their errors.

    Args:
        poses: (t + 1, 4, 4) float64 canonical → world transforms so far (frame 0 the identity).
        part_points: (N, 3) canonical centres of the part's Gaussians, metres.
        config: ``joint_prior_min_deg``, ``hinge_snap_deg``.
        max_points: at most this many of ``part_points`` (every k-th) measure ``L_j``.
        edge_directions: (3, 3) unit rows, or None (no snapping).
        edge_lines: the part's box edge lines (:func:`box_edge_lines`), or None. Given, the hinge is
            the edge line the poses so far turn about most nearly (:func:`edge_hinge`; no snapping):
            the least-squares pivot of poses that lag or drift can lie far from the part (27 cm off a
            door's hinge, with the axis within 0.5°; ``hinge_edge_search``).
    """
    from arthoi_bench.methods.common.joint_fit import fit_joint, revolute_pivot

    if len(part_points) == 0:
        return None
    points = part_points.to(torch.float64)
    min_rad = math.radians(config.joint_prior_min_deg)
    centroid = points.mean(dim=0).numpy()
    motions = poses.detach().numpy()
    joint = fit_joint(motions, min_rotation_rad=min_rad, reference_point=centroid)
    if joint.joint_type != "revolute":  # not yet turned min_rad (or not turning at all)
        return None
    axis, pivot = joint.axis, joint.pivot
    stride = max(1, math.ceil(len(points) / max_points))
    if edge_lines is not None:
        axis, pivot = edge_hinge(motions, points[::stride], edge_lines, axis)
    elif config.hinge_snap_deg > 0 and edge_directions is not None:
        snapped = snap_axis(axis, edge_directions, config.hinge_snap_deg)
        if snapped is not None:
            axis = snapped
            pivot = revolute_pivot(motions[:, :3, :3], motions[:, :3, 3], axis, centroid)
    return HingePrior(
        torch.as_tensor(axis, dtype=torch.float64), torch.as_tensor(pivot, dtype=torch.float64),
        points[::stride].clone(),
    )


def hinge_pose(prior: HingePrior, angle: float) -> Tensor:
    """(4, 4) float64 rotation by ``angle`` radians about the prior's hinge line (canonical → world)."""
    axis = prior.axis.to(torch.float64)
    pivot = prior.pivot.to(torch.float64)
    rotation = pose_from_increment(axis * angle, torch.zeros(3, dtype=torch.float64))
    return _translation(pivot) @ rotation @ _translation(-pivot)


@dataclass(frozen=True)
class Relocalisation:
    """Outcome of :func:`relocalise_on_hinge` for one part and frame.

    Attributes:
        pose: (4, 4) float64 the pose to keep: the searched hinge pose when taken, else the solved one.
        taken: whether the searched pose replaced the solved one.
        iou_solved: silhouette IoU of the solved pose over the search box's seen pixels.
        iou_best: the best IoU of the search.
        angle_deg: the best hinge angle (the twist of the pose about the hinge axis), degrees.
    """

    pose: Tensor
    taken: bool
    iou_solved: float
    iou_best: float
    angle_deg: float


def silhouette_scorer(
    cloud: CloudTensors,
    is_part: Tensor,
    extremes: list[Tensor],
    target_mask: np.ndarray,
    occluder_mask: np.ndarray | None,
    camera: Camera,
    config: Stage1Config,
) -> Callable[[Tensor], float]:
    """``iou(pose)``: silhouette IoU of a part under ``pose`` with the observed mask, in one fixed box.

    The box covers the part's projected centres under every pose of ``extremes`` plus
    ``crop_margin_px``; outside it nothing depends on the part's pose, so scores of poses within the
    extremes compare. The silhouette is the thresholded alpha (α > ½, no gradient); pixels under the
    occluder do not count.

    Args:
        cloud: canonical Gaussians with the other moving parts where they are at this frame.
        is_part: (N,) bool Gaussians of the part (at least one).
        extremes: (4, 4) float64 poses (canonical → world) whose projections the box must hold.
        target_mask: (H, W) bool observed object mask.
        occluder_mask: (H, W) bool pixels covered by an occluder (the human), or None.
        camera: the fixed camera.
        config: ``crop_margin_px``, ``backend``, ``relocalise_part_pixels`` (score only the pixels where
            the rest of the object, rendered without the part, has α ≤ ½).
    """
    from arthoi_bench.render.gaussians import rasterize, transform_gaussians

    world2cam = torch.as_tensor(np.asarray(camera.world2cam), dtype=torch.float64)
    k_full = torch.as_tensor(np.asarray(camera.K), dtype=torch.float64)
    part = is_part.to(torch.bool)
    part_means = cloud.means.to(torch.float64)[part]
    uv = torch.cat([_project(part_means @ T[:3, :3].T + T[:3, 3], world2cam, k_full) for T in extremes])
    width, height = int(camera.width), int(camera.height)
    empty = np.zeros((height, width), dtype=bool)
    x0, y0, x1, y1 = _crop_box(empty, uv.numpy(), config.crop_margin_px, width, height)
    K = k_full.clone()
    K[0, 2] -= x0
    K[1, 2] -= y0
    observed = np.asarray(target_mask, dtype=bool)[y0:y1, x0:x1]
    seen = np.ones_like(observed) if occluder_mask is None else ~np.asarray(occluder_mask, bool)[y0:y1, x0:x1]
    dtype = cloud.means.dtype

    def silhouette_of(pose: Tensor, opacities: Tensor) -> np.ndarray:
        with torch.no_grad():
            means, quats = transform_gaussians(cloud.means, cloud.quats, pose.to(dtype), part)
            out = rasterize(
                means, quats, cloud.scales, opacities, cloud.colors, world2cam.to(dtype), K.to(dtype),
                x1 - x0, y1 - y0, backend=config.backend,
            )  # type: ignore[arg-type]  # fmt: skip
        return out.alpha.numpy() > 0.5

    if config.relocalise_part_pixels:
        # Pixels the rest of the object covers score the same under every pose of the part.
        hidden_part = torch.where(part, torch.zeros_like(cloud.opacities), cloud.opacities)
        rest = silhouette_of(extremes[0], hidden_part)
        seen = seen & ~rest

    def iou(pose: Tensor) -> float:
        silhouette = silhouette_of(pose, cloud.opacities)
        union = int(((silhouette | observed) & seen).sum())
        return int((silhouette & observed & seen).sum()) / union if union else 0.0

    return iou


def relocalise_on_hinge(
    cloud: CloudTensors,
    is_part: Tensor,
    solved: Tensor,
    prior: HingePrior,
    target_mask: np.ndarray,
    occluder_mask: np.ndarray | None,
    camera: Camera,
    config: Stage1Config,
) -> Relocalisation:
    """Search a part's hinge angle for the silhouette that best matches the observed object mask.

    Beyond the paper. L_tr outweighs the image terms, and its tracks are chained and re-seeded through
    the estimated poses, so once they go wrong nothing pulls the part back: a door that turns edge-on
    loses every track and is held there (no Gaussian faces the camera to bind new ones to), and the
    photometric term is no help where surfaces hidden at frame 0 come into view with colours that were
    never fitted. The silhouette is absolute evidence and, along a fitted hinge, one-dimensional. Hinge
    angles ``θ_s + k·step`` within ``±relocalise_range_deg`` of the solved pose's twist ``θ_s`` (then a
    quarter step around the best) are rendered (alpha only, no gradient); each scores the IoU of its
    thresholded alpha (α > ½) with the observed mask over the pixels not under an occluder, in one box
    covering the part at every candidate (outside it nothing depends on the part's pose). The best
    replaces the solved pose when its IoU is at least ``relocalise_min_gain`` higher.

    Args:
        cloud: canonical Gaussians with the other moving parts where they are at this frame.
        is_part: (N,) bool Gaussians of the part.
        solved: (4, 4) float64 the part's solved pose at this frame (canonical → world).
        prior: the part's fitted hinge.
        target_mask: (H, W) bool observed object mask.
        occluder_mask: (H, W) bool pixels covered by an occluder (the human), or None.
        camera: the fixed camera.
        config: ``relocalise_range_deg``, ``relocalise_step_deg``, ``relocalise_min_gain``,
            ``relocalise_part_pixels``, ``crop_margin_px``, ``backend``.
    """
    axis = prior.axis.to(torch.float64)
    solved = solved.to(torch.float64)
    theta = float(twist_angle(solved[:3, :3], axis))
    step = math.radians(config.relocalise_step_deg)
    n_steps = max(1, int(round(config.relocalise_range_deg / config.relocalise_step_deg)))
    coarse = theta + step * np.arange(-n_steps, n_steps + 1)
    if not bool(is_part.any()):
        return Relocalisation(solved, False, float("nan"), float("nan"), math.degrees(theta))
    # One box for every candidate: the part's projected centres at the extremes and at the solved pose.
    extremes = [solved] + [hinge_pose(prior, float(a)) for a in np.linspace(coarse[0], coarse[-1], 9)]
    iou = silhouette_scorer(cloud, is_part, extremes, target_mask, occluder_mask, camera, config)
    scores = [iou(hinge_pose(prior, float(a))) for a in coarse]
    best_angle, best_score = float(coarse[int(np.argmax(scores))]), max(scores)
    fine = best_angle + (step / 4) * np.array([-3, -2, -1, 1, 2, 3])
    for angle in fine:
        score = iou(hinge_pose(prior, float(angle)))
        if score > best_score:
            best_angle, best_score = float(angle), score
    iou_solved = iou(solved)
    taken = best_score >= iou_solved + config.relocalise_min_gain
    pose = hinge_pose(prior, best_angle) if taken else solved
    return Relocalisation(pose, taken, iou_solved, best_score, math.degrees(best_angle))


def slide_pose(axis: Tensor, distance: float) -> Tensor:
    """(4, 4) float64 translation by ``distance`` metres along the unit ``axis`` (canonical → world)."""
    return _translation(axis.to(torch.float64) * float(distance))


def slide_distance(pose: Tensor, axis: Tensor, centroid: Tensor) -> float:
    """How far ``pose`` moves ``centroid`` along the unit ``axis``, metres (the pose's slide coordinate)."""
    pose, centroid = pose.to(torch.float64), centroid.to(torch.float64)
    moved = pose[:3, :3] @ centroid + pose[:3, 3] - centroid
    return float(moved @ axis.to(torch.float64))


def onto_slide(pose: Tensor, axis: Tensor, centroid: Tensor) -> Tensor:
    """(4, 4) float64 the slide along ``axis`` that moves ``centroid`` as far along it as ``pose`` does."""
    return slide_pose(axis, slide_distance(pose, axis, centroid))


@dataclass(frozen=True)
class SlideSearch:
    """Outcome of :func:`search_slide` for one part and frame.

    Attributes:
        pose: (4, 4) float64 the best slide (a pure translation, canonical → world).
        axis: (3,) float64 its unit direction (one of the searched axes, signed so ``distance`` ≥ 0).
        distance: its length, metres.
        iou_solved: silhouette IoU of the solved pose in the search's box.
        iou_best: the best slide's IoU in that box.
    """

    pose: Tensor
    axis: Tensor
    distance: float
    iou_solved: float
    iou_best: float


def search_slide(
    cloud: CloudTensors,
    is_part: Tensor,
    solved: Tensor,
    axes: np.ndarray,
    target_mask: np.ndarray,
    occluder_mask: np.ndarray | None,
    camera: Camera,
    config: Stage1Config,
) -> SlideSearch:
    """Search slides of a part along given axes for the silhouette that best matches the observed mask.

    Beyond the paper; the prismatic counterpart of :func:`relocalise_on_hinge`. A drawer's pose has no
    rotation, and its 6-DoF estimate can turn the part where a turn grows the silhouette as the slide
    does (the synth-hoi metaworld drawer: 37°). For each axis ``a``, the translations ``d · a`` with
    ``d`` within ``±slide_range_m`` of the solved pose's slide coordinate (how far it moves the part's
    centroid along ``a``) in ``slide_step_m`` steps (then a quarter step around the best) are rendered
    (alpha only, no gradient) and scored like the hinge search: IoU of the thresholded alpha with the
    observed mask where no occluder is, in one box holding the part at every candidate.

    Args:
        cloud: canonical Gaussians with the other moving parts where they are at this frame.
        is_part: (N,) bool Gaussians of the part (at least one).
        solved: (4, 4) float64 the part's solved pose at this frame (canonical → world).
        axes: (A, 3) unit directions to slide along (world at frame 0), e.g. the part's box axes.
        target_mask: (H, W) bool observed object mask.
        occluder_mask: (H, W) bool pixels covered by an occluder (the human), or None.
        camera: the fixed camera.
        config: ``slide_range_m``, ``slide_step_m``, ``crop_margin_px``, ``backend``,
            ``relocalise_part_pixels``.
    """
    solved = solved.to(torch.float64)
    directions = torch.as_tensor(np.asarray(axes, dtype=np.float64).reshape(-1, 3))
    centroid = cloud.means.to(torch.float64)[is_part.to(torch.bool)].mean(dim=0)
    n_steps = max(1, int(round(config.slide_range_m / config.slide_step_m)))
    offsets = config.slide_step_m * np.arange(-n_steps, n_steps + 1)
    starts = [slide_distance(solved, axis, centroid) for axis in directions]
    extremes = [solved] + [
        slide_pose(axis, start + end)
        for axis, start in zip(directions, starts, strict=True)
        for end in offsets[[0, -1]]
    ]
    iou = silhouette_scorer(cloud, is_part, extremes, target_mask, occluder_mask, camera, config)
    best_axis, best_distance, best_score = 0, starts[0], -1.0
    for index, (axis, start) in enumerate(zip(directions, starts, strict=True)):
        for distance in start + offsets:
            score = iou(slide_pose(axis, float(distance)))
            if score > best_score:
                best_axis, best_distance, best_score = index, float(distance), score
    axis = directions[best_axis]
    for distance in best_distance + (config.slide_step_m / 4) * np.array([-3, -2, -1, 1, 2, 3]):
        score = iou(slide_pose(axis, float(distance)))
        if score > best_score:
            best_distance, best_score = float(distance), score
    if best_distance < 0:
        axis, best_distance = -axis, -best_distance
    return SlideSearch(slide_pose(axis, best_distance), axis.clone(), best_distance, iou(solved), best_score)


# ------------------------------------------------------------------------------------------ cameras
def _project(points: Tensor, world2cam: Tensor, K: Tensor) -> Tensor:
    """(N, 2) pixel coordinates of (N, 3) world points (OpenCV pinhole, no clipping)."""
    cam = points @ world2cam[:3, :3].T + world2cam[:3, 3]
    z = cam[:, 2].clamp(min=1e-6)
    return torch.stack([K[0, 0] * cam[:, 0] / z + K[0, 2], K[1, 1] * cam[:, 1] / z + K[1, 2]], dim=-1)


def _crop_box(
    mask: np.ndarray, uv: np.ndarray, margin: int, width: int, height: int
) -> tuple[int, int, int, int]:
    """Pixel box ``(x0, y0, x1, y1)`` (exclusive end) covering the mask and projected points + margin."""
    ys, xs = np.nonzero(mask)
    uv = uv[np.isfinite(uv).all(axis=1)]
    cols = np.concatenate([xs.astype(np.float64), uv[:, 0]])
    rows = np.concatenate([ys.astype(np.float64), uv[:, 1]])
    if len(cols) == 0:
        return 0, 0, width, height
    x0 = int(np.clip(np.floor(cols.min()) - margin, 0, width - 1))
    y0 = int(np.clip(np.floor(rows.min()) - margin, 0, height - 1))
    x1 = int(np.clip(np.ceil(cols.max()) + margin + 1, x0 + 1, width))
    y1 = int(np.clip(np.ceil(rows.max()) + margin + 1, y0 + 1, height))
    return x0, y0, x1, y1


def _render_grid(
    camera: Camera,
    target_rgb: np.ndarray,
    target_mask: np.ndarray,
    uv_hint: np.ndarray,
    config: Stage1Config,
    part_uv: np.ndarray | None = None,
    occluder_mask: np.ndarray | None = None,
) -> tuple[Tensor, int, int, Tensor, Tensor, float, Tensor, float]:
    """Intrinsics, size and resampled targets of the (cropped, scaled) image that the losses use.

    The object's box is the target mask and ``uv_hint`` plus the margin. With ``part_uv`` (the moving
    part's projected centres, ``crop_to_part``) only the part's box plus the margin is rendered: outside
    it nothing depends on the part's pose. The image sums count video pixels (``pixel_area``) or, with
    ``image_sums`` off, divide by the object box's pixel count (``n_pixels``) either way: the crop
    changes what is rendered, not the balance of the losses.

    Returns:
        K (3, 3) float64, width, height, target RGB (h, w, 3) float32 in [0, 1] already multiplied by the
        mask, target mask (h, w) float32 in [0, 1], ``n_pixels``: the object box's pixel count at the
        render scale (h · w without ``part_uv``), the *seen* weight (h, w) float32 in [0, 1]: 0 where
        ``occluder_mask`` (H, W) bool covers the pixel (what is behind is unknown), 1 elsewhere, and
        ``pixel_area``: video pixels per render pixel (1 at ``resolution_scale`` 1).
    """
    K = torch.as_tensor(np.asarray(camera.K), dtype=torch.float64).clone()
    frame = np.asarray(target_rgb)
    rgb = torch.as_tensor(frame, dtype=torch.float32)
    if frame.dtype == np.uint8:
        rgb = rgb / 255.0
    mask = torch.as_tensor(np.asarray(target_mask), dtype=torch.float32)
    if occluder_mask is None:
        seen = torch.ones_like(mask)
    else:
        seen = 1.0 - torch.as_tensor(np.asarray(occluder_mask, dtype=bool), dtype=torch.float32)
    width, height = int(camera.width), int(camera.height)
    n_pixels = float(width * height)
    pixel_area = 1.0
    if config.crop:
        x0, y0, x1, y1 = _crop_box(
            np.asarray(target_mask, dtype=bool), uv_hint, config.crop_margin_px, width, height
        )
        n_pixels = float((x1 - x0) * (y1 - y0))
        if part_uv is not None and np.isfinite(part_uv).all(axis=1).any():
            empty = np.zeros((height, width), dtype=bool)
            x0, y0, x1, y1 = _crop_box(empty, part_uv, config.crop_margin_px, width, height)
        # Cropping is a shift of the principal point; pixel centres stay at integers.
        K[0, 2] -= x0
        K[1, 2] -= y0
        rgb, mask, seen = rgb[y0:y1, x0:x1], mask[y0:y1, x0:x1], seen[y0:y1, x0:x1]
        width, height = x1 - x0, y1 - y0
    rgb = rgb * mask[..., None]
    if config.resolution_scale != 1.0:
        new_w = max(1, round(width * config.resolution_scale))
        new_h = max(1, round(height * config.resolution_scale))
        n_pixels *= (new_w / width) * (new_h / height)
        sx, sy = new_w / width, new_h / height
        pixel_area = 1.0 / (sx * sy)
        # With pixel centres at integers, pixel i covers [i − ½, i + ½): x' = (x + ½)·s − ½.
        K[0, 0] *= sx
        K[1, 1] *= sy
        K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
        K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
        stacked = torch.cat([rgb, mask[..., None], seen[..., None]], dim=-1).permute(2, 0, 1)[None]
        resized = torch.nn.functional.interpolate(stacked, size=(new_h, new_w), mode="area")[0].permute(
            1, 2, 0
        )
        rgb, mask = resized[..., :3].contiguous(), resized[..., 3].contiguous()
        seen = resized[..., 4].contiguous()
        width, height = new_w, new_h
    if not config.crop or part_uv is None:
        n_pixels = float(width * height)
    return K, width, height, rgb, mask, n_pixels, seen, pixel_area


# ------------------------------------------------------------------------------------------ one frame
@dataclass(frozen=True)
class FrameTerms:
    """What the object losses of one frame compare against (:func:`frame_terms`).

    Attributes:
        K: (3, 3) float64 intrinsics of the (cropped, scaled) render grid.
        width, height: the grid's size, pixels.
        rgb: (h, w, 3) float32 target colours in [0, 1], zero outside the object mask.
        mask: (h, w) float32 target object mask.
        n_pixels: the object box's pixel count at the render scale (``image_sums`` off: the image
            terms divide by it).
        seen: (h, w) float32, 0 under an occluder.
        pixel_area: video pixels per render pixel (``image_sums``: the image sums are multiplied by it).
        tracks: (Gaussian indices (M, J), weights (M, J), target pixels (M, 2)) of the usable tracks, or None.
        pairs: (pairs (E, 2), dynamic ends (E, 3), static ends (E, 3), rest lengths (E,)) float64, or None.
    """

    K: Tensor
    width: int
    height: int
    rgb: Tensor
    mask: Tensor
    n_pixels: float
    seen: Tensor
    pixel_area: float
    tracks: tuple[Tensor, Tensor, Tensor] | None
    pairs: tuple[Tensor, Tensor, Tensor, Tensor] | None


def _track_offsets(
    pose: Tensor, canonical_means: Tensor, bound: tuple[np.ndarray, np.ndarray, np.ndarray], camera: Camera
) -> np.ndarray:
    """(M,) pixel distances of tracks from the weighted projection of their Gaussians under ``pose``.

    ``bound``: Gaussian indices (M, J), normalised weights (M, J) and target pixels (M, 2) of the tracks.
    """
    idx, weights, targets = bound
    world2cam = torch.as_tensor(np.asarray(camera.world2cam), dtype=torch.float64)
    k_full = torch.as_tensor(np.asarray(camera.K), dtype=torch.float64)
    pose = pose.to(torch.float64)
    canon = canonical_means.to(torch.float64)[torch.as_tensor(idx.reshape(-1))]
    uv = _project(canon @ pose[:3, :3].T + pose[:3, 3], world2cam, k_full).numpy().reshape(*idx.shape, 2)
    predicted = (weights[..., None] * uv).sum(axis=1)
    return np.linalg.norm(predicted - targets, axis=1)


def _tracks_on(
    tracks_t: np.ndarray, track_gaussians: np.ndarray, track_weights: np.ndarray | None, on_part: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Which of a frame's tracks count for a part: finite and bound to at least one of its Gaussians.

    Args:
        tracks_t: (M, 2) target pixels, NaN where lost.
        track_gaussians: (M,) or (M, J) Gaussian indices per track (−1: none).
        track_weights: (M, J) weights of those Gaussians, or None (uniform).
        on_part: (N,) bool Gaussians of the part.

    Returns:
        ``idx`` (M, J) indices, ``weights`` (M, J) zero off the part, ``total`` (M,) their sums and
        ``keep`` (M,) bool the tracks that count.
    """
    idx = np.asarray(track_gaussians, dtype=np.int64)
    idx = idx[:, None] if idx.ndim == 1 else idx
    weights = np.ones(idx.shape) if track_weights is None else np.asarray(track_weights, dtype=np.float64)
    bound = (idx >= 0) & on_part[np.clip(idx, 0, None)]
    weights = np.where(bound, weights, 0.0)
    total = weights.sum(axis=1)
    keep = np.isfinite(np.asarray(tracks_t)).all(axis=1) & (total > 0)
    return idx, weights, total, keep


def frame_terms(
    cloud: CloudTensors,
    is_dynamic: Tensor,
    target_rgb: np.ndarray,
    target_mask: np.ndarray,
    tracks_t: np.ndarray | None,
    track_gaussians: np.ndarray | None,
    track_weights: np.ndarray | None,
    binding_pairs: np.ndarray | None,
    camera: Camera,
    config: Stage1Config,
    uv_hint: np.ndarray,
    part_uv: np.ndarray | None = None,
    occluder_mask: np.ndarray | None = None,
) -> FrameTerms:
    """The render grid and targets of one frame (arguments as in :func:`optimise_frame`).

    ``uv_hint`` (N, 2): the Gaussians' projected centres at the pose the crop is built around;
    ``part_uv``: the moving part's (``crop_to_part``), or None. Tracks count only where they are finite
    and bound to at least one dynamic Gaussian (static ones carry no motion).
    """
    K, width, height, rgb, mask, n_pixels, seen, pixel_area = _render_grid(
        camera, target_rgb, target_mask, uv_hint, config, part_uv, occluder_mask
    )
    dyn = torch.as_tensor(is_dynamic, dtype=torch.bool)
    track_ok = None
    if config.use_Ltr and tracks_t is not None and track_gaussians is not None and len(tracks_t) > 0:
        idx, weights, total, keep = _tracks_on(tracks_t, track_gaussians, track_weights, dyn.numpy())
        if keep.any():
            track_ok = (
                torch.as_tensor(np.clip(idx[keep], 0, None)),
                torch.as_tensor(weights[keep] / total[keep, None]),
                torch.as_tensor(np.asarray(tracks_t, dtype=np.float64)[keep]),
            )
    pairs_ok = None
    if config.use_La and binding_pairs is not None and len(binding_pairs) > 0:
        pairs = torch.as_tensor(np.asarray(binding_pairs, dtype=np.int64))
        means64 = cloud.means.to(torch.float64)
        rest = (means64[pairs[:, 0]] - means64[pairs[:, 1]]).norm(dim=-1)
        pairs_ok = (pairs, means64[pairs[:, 0]], means64[pairs[:, 1]], rest)
    return FrameTerms(K, width, height, rgb, mask, n_pixels, seen, pixel_area, track_ok, pairs_ok)


def object_frame_loss(
    pose: Tensor,
    cloud: CloudTensors,
    is_dynamic: Tensor,
    colours: Tensor,
    terms: FrameTerms,
    world2cam: Tensor,
    k_full: Tensor,
    config: Stage1Config,
    smooth: Tensor | None = None,
) -> Tensor:
    """``L_r^o + λ_a L_a (+ smooth) + λ_tr L_tr`` of one frame at ``pose`` (see the module docstring).

    Args:
        pose: (4, 4) float64 canonical → world transform of the moving part (differentiable).
        cloud: canonical Gaussians (other moving parts already where they are).
        is_dynamic: (N,) bool Gaussians that ``pose`` moves.
        colours: (N, 3) the Gaussians' colours (with the part's colour gain applied).
        terms: the frame's targets.
        world2cam: (4, 4) float64.
        k_full: (3, 3) float64 full-resolution intrinsics (for the tracks).
        config: weights.
        smooth: an already weighted smoothness term added after ``L_a`` (Stage I's ``λ_s L_s``), or None.

    Returns:
        The scalar loss (float64).
    """
    from arthoi_bench.methods.arthoi.object_gaussians import soft_silhouette
    from arthoi_bench.render.gaussians import rasterize, transform_gaussians

    means, quats = transform_gaussians(cloud.means, cloud.quats, pose.to(cloud.means.dtype), is_dynamic)
    out = rasterize(
        means, quats, cloud.scales, cloud.opacities, colours, world2cam, terms.K, terms.width, terms.height,
        backend=config.backend,
    )  # type: ignore[arg-type]  # fmt: skip
    # RGB only inside the observed mask (background and occluders say nothing about the object's colour);
    # the silhouette term covers the object's extent where it is seen (not behind an occluder). Both are
    # sums over the rendered crop in video pixels (image_sums), or means over the object's box.
    silhouette = soft_silhouette(out.alpha, config.silhouette_temperature)
    photometric = (terms.mask[..., None] * (out.rgb - terms.rgb) ** 2).sum()
    silhouette_loss = (terms.seen * (silhouette - terms.mask) ** 2).sum()
    if config.image_sums:
        photometric, silhouette_loss = photometric * terms.pixel_area, silhouette_loss * terms.pixel_area
    else:
        photometric, silhouette_loss = photometric / (3 * terms.n_pixels), silhouette_loss / terms.n_pixels
    loss = photometric + config.beta_silhouette * silhouette_loss
    return loss + render_free_loss(pose, cloud, terms, world2cam, k_full, config, smooth)


def render_free_loss(
    pose: Tensor,
    cloud: CloudTensors,
    terms: FrameTerms,
    world2cam: Tensor,
    k_full: Tensor,
    config: Stage1Config,
    smooth: Tensor | None = None,
) -> Tensor:
    """``λ_a L_a (+ smooth) + λ_tr L_tr`` at ``pose``: what :func:`object_frame_loss` adds without a render.

    Arguments as in :func:`object_frame_loss`. Returns the scalar (float64; 0 when no term applies).
    """
    loss = torch.zeros((), dtype=torch.float64)
    if terms.pairs is not None:
        _, dyn_rest, static_rest, rest = terms.pairs
        moved = dyn_rest @ pose[:3, :3].T + pose[:3, 3]
        loss = loss + config.lambda_a * (((moved - static_rest).norm(dim=-1) - rest) ** 2).sum()
    if smooth is not None:
        loss = loss + smooth
    if terms.tracks is not None:
        idx, weights, targets = terms.tracks
        canon = cloud.means.to(torch.float64)[idx.reshape(-1)]
        uv = _project(canon @ pose[:3, :3].T + pose[:3, 3], world2cam, k_full).reshape(*idx.shape, 2)
        predicted = (weights[..., None] * uv).sum(dim=1)
        squared = ((predicted - targets) ** 2).sum(dim=-1)
        if config.track_robust_px > 0:
            scale_sq = config.track_robust_px**2
            squared = scale_sq * torch.log1p(squared / scale_sq)
        loss = loss + config.lambda_tr * (squared.mean() / config.track_norm_px**2)
    return loss


def optimise_frame(
    t: int,
    cloud: CloudTensors,
    is_dynamic: Tensor,
    target_rgb: np.ndarray,
    target_mask: np.ndarray,
    tracks_t: np.ndarray | None,
    track_gaussians: np.ndarray | None,
    binding_pairs: np.ndarray | None,
    t_prev: Tensor,
    t_prev2: Tensor | None,
    camera: Camera,
    config: Stage1Config,
    track_weights: np.ndarray | None = None,
    gain: Tensor | None = None,
    occluder_mask: np.ndarray | None = None,
    hinge: HingePrior | None = None,
) -> tuple[Tensor, list[float]]:
    """Optimise the dynamic part's pose ``T^d(t)`` for one frame.

    Args:
        t: frame index (for messages only).
        cloud: canonical Gaussians.
        is_dynamic: (N,) bool, Gaussians of the moving part (hard articulation weights).
        target_rgb: (H, W, 3) uint8 (or float in [0, 1]) video frame t.
        target_mask: (H, W) bool object mask at t.
        tracks_t: (M, 2) tracked pixel positions at t (full video resolution), NaN where lost; or None.
        track_gaussians: (M,) or (M, K) int indices of the Gaussians each track is bound to (−1: none).
        binding_pairs: (E, 2) int (dynamic, static) Gaussian indices, or None.
        t_prev: (4, 4) float64 ``T^d(t−1)``.
        t_prev2: (4, 4) float64 ``T^d(t−2)``, or None at t = 1.
        camera: the fixed camera (``K``, ``world2cam``, ``width``, ``height``).
        config: settings.
        track_weights: (M, K) weights of ``track_gaussians`` (rows are normalised); None is uniform.
        gain: (3,) float64 RGB gain of the dynamic Gaussians' colours, the warm start of this frame; when
            ``config.colour_gain`` it is optimised with the pose and **updated in place** to the gain of
            the returned pose. None: no gain.
        occluder_mask: (H, W) bool pixels covered by something in front of the object at t (the
            human), or None. The silhouette term ignores them: the object may or may not be behind.
        hinge: the joint prior; with it ``λ_j L_j`` (:func:`hinge_residual` / ``joint_prior_m²``) joins
            ``λ_s L_s`` among the terms without a render. None: no joint prior.

    Returns:
        ``T^d(t)`` (4, 4) float64 (the iterate with the lowest loss) and the loss per iteration.
    """
    del t
    dtype = cloud.means.dtype
    dyn = torch.as_tensor(is_dynamic, dtype=torch.bool)
    world2cam = torch.as_tensor(np.asarray(camera.world2cam), dtype=torch.float64)
    k_full = torch.as_tensor(np.asarray(camera.K), dtype=torch.float64)
    start = warm = warm_start(t_prev, t_prev2)
    prev_delta = None if t_prev2 is None else t_prev @ _invert(t_prev2)
    inv_prev = _invert(t_prev)

    def smooth_term(pose: Tensor) -> Tensor | None:
        """``λ_s L_s`` (+ ``λ_j L_j`` with a hinge): the priors on the pose, None when neither applies."""
        total = None
        if config.use_Ls and prev_delta is not None:
            diff = pose @ inv_prev - prev_delta
            smooth = (diff[:3, :3] ** 2).sum() + ((diff[:3, 3] / config.smooth_length_m) ** 2).sum()
            total = config.lambda_s * smooth
        if hinge is not None:
            residual = hinge_residual(pose, hinge, config.joint_prior_margin_m)
            off_joint = config.lambda_j * residual / config.joint_prior_m**2
            total = off_joint if total is None else total + off_joint
        return total

    def terms_around(pose: Tensor) -> tuple[FrameTerms, Tensor]:
        """The frame's targets with the crop around ``pose``, and the part's centroid there."""
        moved = cloud.means.to(torch.float64).clone()
        moved[dyn] = moved[dyn] @ pose[:3, :3].T + pose[:3, 3]
        centre = moved[dyn].mean(dim=0) if bool(dyn.any()) else moved.mean(dim=0)
        uv_hint = _project(moved, world2cam, k_full).numpy()
        part_uv = uv_hint[dyn.numpy()] if config.crop_to_part else None
        found = frame_terms(
            cloud, dyn, target_rgb, target_mask, tracks_t, track_gaussians, track_weights, binding_pairs,
            camera, config, uv_hint, part_uv, occluder_mask,
        )  # fmt: skip
        return found, centre

    terms, centroid = terms_around(start)
    if config.presolve_iterations > 0 and terms.tracks is not None:
        start = _presolve(start, centroid, cloud, terms, world2cam, k_full, config, smooth_term)
        if start is not warm:
            terms, centroid = terms_around(start)

    gain_param = None
    if gain is not None and config.colour_gain:
        gain_param = gain.detach().clone().to(torch.float64).requires_grad_(True)
    dyn_colour = dyn[:, None].to(cloud.colors.dtype)

    def loss_of(pose: Tensor) -> Tensor:
        colours = cloud.colors
        if gain_param is not None:
            colours = colours * (1 + dyn_colour * (gain_param.to(dtype) - 1))
        smooth = smooth_term(pose)
        return object_frame_loss(pose, cloud, dyn, colours, terms, world2cam, k_full, config, smooth)

    best_pose, best_gain, history = _adam_on_increment(
        start, centroid, warm, loss_of, config, config.iterations, gain_param
    )
    if gain is not None and best_gain is not None:
        gain.copy_(best_gain.to(gain.dtype))
    return orthonormalise(best_pose), history


def _presolve(
    start: Tensor,
    centroid: Tensor,
    cloud: CloudTensors,
    terms: FrameTerms,
    world2cam: Tensor,
    k_full: Tensor,
    config: Stage1Config,
    smooth_term: Callable[[Tensor], Tensor | None],
) -> Tensor:
    """The pose that Adam reaches on :func:`render_free_loss` alone from ``start`` (``presolve_iterations``).

    :func:`_adam_on_increment` as in the rendered loop of :func:`optimise_frame`, without a render: an
    iteration costs a projection of the tracks' Gaussians. Returns the iterate with the lowest loss within
    ``max_step_deg`` of ``start`` (``start`` itself, the same object, when none is lower or finite).
    """

    def loss_of(pose: Tensor) -> Tensor:
        return render_free_loss(pose, cloud, terms, world2cam, k_full, config, smooth_term(pose))

    return _adam_on_increment(start, centroid, start, loss_of, config, config.presolve_iterations)[0]


def _adam_on_increment(
    start: Tensor,
    centroid: Tensor,
    warm: Tensor,
    loss_of: Callable[[Tensor], Tensor],
    config: Stage1Config,
    iterations: int,
    gain: Tensor | None = None,
) -> tuple[Tensor, Tensor | None, list[float]]:
    """Adam on the increment ``ξ = (ω, v)`` about ``centroid`` applied to ``start`` (module docstring).

    Gradient-norm clipping (the increment; the gain on its own), the ``early_stop_rel`` / ``patience`` rule,
    and the best iterate among those turned at most ``max_step_deg`` from ``warm`` (the frame's warm start).

    Args:
        start: (4, 4) float64 pose at ξ = 0.
        centroid: (3,) the part's centroid at ``start``, metres.
        warm: (4, 4) the frame's warm start, for the ``max_step_deg`` bound.
        loss_of: the scalar loss of a (4, 4) pose (it may read ``gain``).
        config: learning rates, clipping, early stopping, ``max_step_deg``.
        iterations: most iterations.
        gain: (3,) float64 leaf tensor optimised alongside (``lr_gain``), or None.

    Returns:
        The best pose (``start`` itself when iteration 0 is best or none is finite), the gain at it (a
        copy; None without ``gain``) and the loss per iteration run.
    """
    omega = torch.zeros(3, dtype=torch.float64, requires_grad=not config.translation_only)
    v = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    groups = [{"params": [v], "lr": config.lr_translation}]
    if not config.translation_only:
        groups.insert(0, {"params": [omega], "lr": config.lr_rotation})
    if gain is not None:
        groups.append({"params": [gain], "lr": config.lr_gain})
    optimiser = torch.optim.Adam(groups)
    free = [omega, v] if omega.requires_grad else [v]  # the increment's optimised blocks
    to_centroid, from_centroid = _translation(centroid), _translation(-centroid)
    history: list[float] = []
    max_step_rad = math.radians(config.max_step_deg)
    best_loss, best_pose = math.inf, start
    best_gain = None if gain is None else gain.detach().clone()
    ref_loss, last_improved = math.inf, 0
    for iteration in range(iterations):
        optimiser.zero_grad()
        pose = to_centroid @ pose_from_increment(omega, v) @ from_centroid @ start
        loss = loss_of(pose)
        value = float(loss.detach())
        if not math.isfinite(value):
            break  # e.g. Gaussians pushed behind the camera: keep the best finite iterate
        loss.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(free, config.grad_clip)
        if gain is not None:
            torch.nn.utils.clip_grad_norm_([gain], config.grad_clip)
        if not torch.isfinite(grad_norm):
            break
        history.append(value)
        plausible = float(geodesic_angle(pose.detach()[:3, :3].numpy(), warm[:3, :3].numpy())) <= max_step_rad
        if value < best_loss and plausible:
            best_loss = value
            best_pose = start if iteration == 0 else pose.detach().clone()  # iteration 0 is the start
            if gain is not None:
                best_gain = gain.detach().clone()
        # Early stopping: the best loss must improve by early_stop_rel (relative) within `patience` steps.
        if value < ref_loss * (1 - config.early_stop_rel):
            ref_loss, last_improved = value, iteration
        elif iteration - last_improved >= config.patience:
            break
        optimiser.step()
    return best_pose, best_gain, history


# ------------------------------------------------------------------------------------------ all frames
def run_stage1(
    sample: Sample,
    cloud: GaussianCloud | CloudTensors,
    is_dynamic: np.ndarray,
    tracks: np.ndarray | None,
    track_gaussians: np.ndarray | None,
    binding_pairs: np.ndarray | None,
    config: Stage1Config | None = None,
    progress: Callable[[int, int, float], None] | None = None,
    track_weights: np.ndarray | None = None,
) -> Stage1Result:
    """Stage I over a whole video: ``T^d(0) = I``, then frames 1 … T−1 in order, each warm-started.

    Args:
        sample: reads ``video`` (T, H, W, 3) uint8, ``masks.object`` (T, H, W) and ``camera``.
        cloud: canonical object Gaussians (canonical = world at frame 0).
        is_dynamic: (N,) bool part assignment of the Gaussians.
        tracks: (T, M, 2) pixel positions of M tracked points in every frame (full resolution), NaN where
            lost; or None (no L_tr).
        track_gaussians: (M,) or (M, K) Gaussian indices each track follows (−1: none).
        binding_pairs: (E, 2) (dynamic, static) Gaussian indices, or None.
        config: settings (default :class:`Stage1Config`).
        progress: called as ``progress(t, T, seconds_of_frame_t)`` after each frame.
        track_weights: (M, K) weights for ``track_gaussians``; None is uniform.

    Returns:
        Per-frame transforms, loss curves and timings (:func:`run_stage1_parts` with one part).
    """
    parts = np.asarray(is_dynamic, dtype=bool).astype(np.int64)
    return run_stage1_parts(
        sample, cloud, parts, tracks, track_gaussians, binding_pairs, config, progress, track_weights
    )[0]


def run_stage1_parts(
    sample: Sample,
    cloud: GaussianCloud | CloudTensors,
    part_of_gaussian: np.ndarray,
    tracks: np.ndarray | None,
    track_gaussians: np.ndarray | None,
    binding_pairs: np.ndarray | None,
    config: Stage1Config | None = None,
    progress: Callable[[int, int, float], None] | None = None,
    track_weights: np.ndarray | None = None,
    refresh: Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray] | None] | None = None,
    anchor: Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray] | None] | None = None,
) -> list[Stage1Result]:
    """Stage I for K ≥ 1 moving parts (beyond the paper, whose T^d(t) is one part).

    Per frame, each moving part k in turn is optimised by :func:`optimise_frame` exactly as a single
    part, with the other moving parts rendered where they are: the parts already done at this frame at
    their new pose, the others at their warm start (one block-coordinate sweep per frame). Each part has
    its own warm starts, colour gain, tracks (those bound to its Gaussians) and binding pairs (those whose
    dynamic end is on it). With K = 1 this is :func:`run_stage1`.

    Args:
        sample: reads ``video``, ``masks.object``, ``masks.human`` (None: no occluder) and ``camera``.
        cloud: canonical object Gaussians.
        part_of_gaussian: (N,) int, 0 for the static base, 1 … K for the moving parts.
        tracks: (T, M, 2) tracked pixel positions or None.
        track_gaussians: (M,) Gaussian each track follows (−1: none).
        binding_pairs: (E, 2) (dynamic, static) Gaussian pairs of all parts, or None.
        config: settings.
        progress: called as ``progress(t, T, seconds)`` after each frame (all parts).
        track_weights: (M, J) weights of the J Gaussians each track is bound to; None is uniform.
        refresh: called as ``refresh(t, poses)`` after frame t with the (K, 4, 4) poses at t; it may
            return new ``(tracks, track_gaussians)`` (more tracks, e.g. :class:`TrackRefresher`) used from
            frame t + 1 on. Not with ``track_weights``.
        anchor: called as ``anchor(t, poses)`` before frame t with the (K, 4, 4) warm-start poses; it may
            return extra ``(targets (M', 2), gaussians (M',))`` that join frame t's tracks for that frame
            only (e.g. :class:`~arthoi_bench.methods.arthoi.anchor_tracks.RenderAnchor`). Needs ``tracks``;
            not with ``track_weights``.

    Returns:
        K :class:`Stage1Result`, part 1 first.
    """
    from arthoi_bench.render.gaussians import transform_gaussians

    config = config or Stage1Config()
    if config.joint_type not in JOINT_TYPES:
        raise ValueError(f"Stage1Config.joint_type: {config.joint_type!r} is not one of {JOINT_TYPES}")
    if (refresh is not None or anchor is not None) and track_weights is not None:
        raise ValueError("run_stage1_parts: refresh/anchor add tracks, which track_weights cannot weigh")
    tensors = cloud if isinstance(cloud, CloudTensors) else CloudTensors.from_cloud(cloud)
    part = np.asarray(part_of_gaussian, dtype=np.int64)
    n_parts = int(part.max()) if len(part) else 0
    if n_parts < 1:
        raise ValueError("run_stage1_parts: no Gaussian is on a moving part")
    masks = [torch.as_tensor(part == k) for k in range(1, n_parts + 1)]
    pairs_of = [None] * n_parts
    if binding_pairs is not None and len(binding_pairs):
        pairs = np.asarray(binding_pairs, dtype=np.int64)
        pairs_of = [pairs[part[pairs[:, 0]] == k] for k in range(1, n_parts + 1)]
        pairs_of = [p if len(p) else None for p in pairs_of]
    n_frames = int(sample.video.shape[0])
    occluders = None
    human = getattr(sample.masks, "human", None)  # test scenes may carry no human field
    if config.occluder_aware and human is not None:
        from arthoi_bench.methods.common.point_tracking import dilate_masks

        occluders = dilate_masks(human, 1.0)  # the human's blended edge too
    poses = [[torch.eye(4, dtype=torch.float64)] for _ in range(n_parts)]
    curves = np.full((n_parts, n_frames, config.iterations), np.nan)
    per_frame = np.zeros((n_parts, n_frames))
    iterations = np.zeros((n_parts, n_frames), dtype=np.int64)
    gains = [torch.ones(3, dtype=torch.float64) if config.colour_gain else None for _ in range(n_parts)]
    gain_history = np.ones((n_parts, n_frames, 3))
    # The joint prior needs a static base to be jointed to: not for an object moving as a whole.
    joint_prior = config.joint_prior and bool((part == 0).any())
    hinges: list[HingePrior | None] = [None] * n_parts
    joint_prior_from = np.full(n_parts, -1, dtype=np.int64)
    edges: list[np.ndarray | None] = [None] * n_parts
    # Frame-0 tracks are bound at the true pose; re-seeded ones (appended after them) at an estimate.
    n_frame0_tracks = 0 if tracks is None else int(np.asarray(tracks).shape[1])
    watch_frame0 = config.hinge_relocalise and track_gaussians is not None and n_frame0_tracks > 0
    frame0_at_1 = np.zeros(n_parts, dtype=np.int64)
    lines: list[tuple[np.ndarray, np.ndarray] | None] = [None] * n_parts
    edge_search = joint_prior and config.hinge_relocalise and config.hinge_edge_search
    on_edge = np.zeros(n_parts, dtype=bool)  # the part's hinge is a box edge (the search's verdict)
    edge_hinge_from = np.full(n_parts, -1, dtype=np.int64)
    # Known to slide (a prompt's "drawer"): every part is solved for translation and never gets a hinge.
    prismatic = config.joint_type == "prismatic" and bool((part == 0).any())
    slide_search = (
        joint_prior and config.hinge_relocalise and config.slide_search and config.joint_type == "auto"
    )
    slides: list[Tensor | None] = [None] * n_parts  # the part's slide direction, once it slides
    slide_from = np.full(n_parts, -1, dtype=np.int64)
    # Prismatic parts: the axis that won the slide search on the last frames, and on how many in a row.
    streaks: list[tuple[Tensor | None, int]] = [(None, 0)] * n_parts
    if (joint_prior and (config.hinge_snap_deg > 0 or edge_search or slide_search)) or prismatic:
        edges = [box_axes(tensors.means[masks[k]].numpy()) for k in range(n_parts)]
    centroids: list[Tensor] = []  # per part, the centroid its slide coordinate measures
    sliding_config = config
    slide_axes: list[np.ndarray | None] = [None] * n_parts
    if slide_search or prismatic:
        centroids = [tensors.means[masks[k]].to(torch.float64).mean(dim=0) for k in range(n_parts)]
        sliding_config = replace(config, translation_only=True)
        # A drawer slides along its own box's axes, which a part's stray points can turn (the metaworld
        # drawer's by 40°), and along the body's: both, the body's where they differ.
        body_axes = box_axes(tensors.means.numpy())
        slide_axes = [distinct_axes(edges[k], body_axes) for k in range(n_parts)]
    if edge_search:
        lines = [
            box_edge_lines(tensors.means[masks[k]].numpy(), edges[k], config.hinge_edge_trim_percent)
            for k in range(n_parts)
        ]
    held = np.zeros((n_parts, n_frames), dtype=bool)
    relocalised = np.zeros((n_parts, n_frames), dtype=bool)
    search_iou = np.full((n_parts, n_frames, 2), np.nan)  # (solved, best) IoU of each hinge search
    vetoed = np.zeros((n_parts, n_frames), dtype=bool)
    projected = np.zeros((n_parts, n_frames), dtype=bool)  # poses put onto the hinge (hinge_project_deg)
    # After a relocalisation the last step is a correction, not a velocity: the next warm start and L_s
    # look back one pose only (as at t = 1).
    velocity_known = [True] * n_parts

    def previous(k: int) -> Tensor | None:
        return poses[k][-2] if len(poses[k]) >= 2 and velocity_known[k] else None

    begin = time.perf_counter()
    for t in range(1, n_frames):
        tic = time.perf_counter()
        current = [warm_start(poses[k][-1], previous(k)) for k in range(n_parts)]
        frame_tracks = None if tracks is None else tracks[t]
        mask_t, occluder_t = sample.masks.object[t], None if occluders is None else occluders[t]
        frame_gaussians = track_gaussians
        if anchor is not None and tracks is not None and track_gaussians is not None:
            extra = anchor(t, torch.stack(current).numpy())
            if extra is not None:
                frame_tracks = np.concatenate([frame_tracks, extra[0]])
                frame_gaussians = np.concatenate([np.asarray(track_gaussians), extra[1]])
        for k in range(n_parts):
            means, quats = tensors.means, tensors.quats
            for j in range(n_parts):  # the other moving parts where they are now
                if j != k:
                    means, quats = transform_gaussians(means, quats, current[j].to(means.dtype), masks[j])
            view = CloudTensors(means, quats, tensors.scales, tensors.opacities, tensors.colors)
            start = time.perf_counter()
            if config.min_part_tracks > 0 and config.use_Ltr and frame_tracks is not None:
                usable = 0
                if frame_gaussians is not None:
                    on_part = _tracks_on(frame_tracks, frame_gaussians, track_weights, masks[k].numpy())[3]
                    usable = int(on_part.sum())
                held[k, t] = usable < config.min_part_tracks  # too few to pin a 6-DoF pose: hold it
            if held[k, t]:
                current[k] = poses[k][-1].clone()
            else:
                pose, history = optimise_frame(
                    t, view, masks[k], sample.video[t], mask_t,
                    frame_tracks, frame_gaussians, pairs_of[k], poses[k][-1], previous(k), sample.camera,
                    sliding_config if prismatic or slides[k] is not None else config, track_weights,
                    gains[k], occluder_t,
                    hinges[k],
                )  # fmt: skip
                current[k] = pose
                curves[k, t, : len(history)] = history
                iterations[k, t] = len(history)
            if slides[k] is not None:  # a sliding part: the solved pose put onto its slide
                current[k] = onto_slide(current[k], slides[k], centroids[k])
            velocity_known[k] = True
            frame0_share, frame0_tracks = 0.0, None  # only the hinge search reads them
            if watch_frame0:
                idx, weights, total, keep = _tracks_on(
                    tracks[t][:n_frame0_tracks], np.asarray(track_gaussians)[:n_frame0_tracks],
                    None if track_weights is None else track_weights[:n_frame0_tracks], masks[k].numpy(),
                )  # fmt: skip
                if t == 1:
                    frame0_at_1[k] = int(keep.sum())
                frame0_share = int(keep.sum()) / max(int(frame0_at_1[k]), 1)
                targets = tracks[t][:n_frame0_tracks][keep]
                frame0_tracks = (idx[keep], weights[keep] / total[keep, None], targets)
            searching = held[k, t] or frame0_share < config.relocalise_track_share
            found: Relocalisation | None = None
            if prismatic and slides[k] is None:
                # Which way it slides: once the solved pose (the tracks) has moved the part, the slide
                # search's best axis, if its best slide moves the part as far. Near rest the silhouette
                # hardly tells the axes apart (synth-hoi proc drawer: best slides of 2-3 cm along its
                # cabinet's face while it had not moved). Unturned poses: the translation is the move.
                moved = float(torch.linalg.vector_norm(current[k][:3, 3].to(torch.float64)))
                slid = None
                if moved >= config.slide_commit_m:
                    slid = search_slide(
                        view, masks[k], current[k], slide_axes[k], mask_t, occluder_t, sample.camera, config,
                    )  # fmt: skip
                if slid is None or slid.distance < config.slide_commit_m:
                    streaks[k] = (None, 0)
                else:  # the same axis (distinct_axes keeps them > 5° apart) wins slide_commit_frames in a row
                    last, run = streaks[k]
                    same = last is not None and abs(float(last @ slid.axis)) > math.cos(math.radians(5.0))
                    streaks[k] = (slid.axis, run + 1 if same else 1)
                    if streaks[k][1] >= config.slide_commit_frames:
                        found = Relocalisation(slid.pose, True, slid.iou_solved, slid.iou_best, float("nan"))
                        slides[k] = slid.axis
            elif config.hinge_relocalise and slides[k] is not None and searching:
                slid = search_slide(
                    view, masks[k], current[k], slides[k][None].numpy(), mask_t, occluder_t,
                    sample.camera, config,
                )  # fmt: skip
                taken = slid.iou_best >= slid.iou_solved + config.relocalise_min_gain
                found = Relocalisation(
                    slid.pose if taken else current[k], taken, slid.iou_solved, slid.iou_best, float("nan")
                )
            elif config.hinge_relocalise and hinges[k] is not None and searching:
                found = relocalise_on_hinge(
                    view, masks[k], current[k], hinges[k], mask_t, occluder_t, sample.camera, config,
                )  # fmt: skip
                if edge_search and not on_edge[k]:
                    # The same search along the box edge the poses so far turn about most nearly: where
                    # its silhouette is clearly better, the fitted hinge is what held the part back. The
                    # fitted hinge (same poses) gives the direction; snapping keeps its nearest box axis.
                    fitted = hinges[k]
                    axis, pivot = edge_hinge(torch.stack(poses[k]), fitted.points, lines[k], fitted.axis)
                    edge_prior = HingePrior(
                        torch.as_tensor(axis, dtype=torch.float64),
                        torch.as_tensor(pivot, dtype=torch.float64),
                        fitted.points,
                    )
                    along_edge = relocalise_on_hinge(
                        view, masks[k], current[k], edge_prior, mask_t, occluder_t, sample.camera, config,
                    )  # fmt: skip
                    if along_edge.iou_best >= found.iou_best + config.relocalise_min_gain:
                        on_edge[k], edge_hinge_from[k] = True, t
                        hinges[k], found = edge_prior, along_edge
                # A part that has turned further than the hinge search reaches from a pose is committed
                # to turning: going onto a slide would move its history by more than any search moves a
                # pose (synth-hoi proc microwave: a slide won frame 63 alone, 45° into the opening).
                turned = float(twist_angle(current[k][:3, :3].to(torch.float64), hinges[k].axis))
                if slide_search and abs(math.degrees(turned)) <= config.slide_max_turn_deg:
                    # Slides along the part's box axes, against the best hinge pose in one box (each
                    # search's own box holds only its own candidates): a part whose best slide is
                    # clearly better than its best turn slides.
                    slid = search_slide(
                        view, masks[k], current[k], slide_axes[k], mask_t, occluder_t, sample.camera, config,
                    )  # fmt: skip
                    best_turn = hinge_pose(hinges[k], math.radians(found.angle_deg))
                    iou = silhouette_scorer(
                        view, masks[k], [current[k], best_turn, slid.pose], mask_t, occluder_t,
                        sample.camera, config,
                    )  # fmt: skip
                    turn_score, slide_score = max(iou(current[k]), iou(best_turn)), iou(slid.pose)
                    if slide_score >= turn_score + config.relocalise_min_gain:
                        found = Relocalisation(slid.pose, True, turn_score, slide_score, float("nan"))
                        slides[k] = slid.axis
            if found is not None:
                search_iou[k, t] = found.iou_solved, found.iou_best
                n_check = 0 if frame0_tracks is None else len(frame0_tracks[0])
                if found.taken and n_check >= config.relocalise_check_tracks:
                    # The frame-0 tracks were bound at the true pose: a searched pose that puts them
                    # further off than the culling's distance is the silhouette misleading, not them.
                    offset = _track_offsets(found.pose, tensors.means, frame0_tracks, sample.camera)
                    vetoed[k, t] = float(np.median(offset)) > config.relocalise_track_px
                if slides[k] is not None and slide_from[k] < 0:
                    if vetoed[k, t]:  # the frame-0 tracks refuse the slide: the part keeps turning
                        slides[k] = None
                    else:  # it slides from now on, and so it did: its poses so far go onto the slide
                        slide_from[k], hinges[k] = t, None
                        poses[k] = [onto_slide(pose, slides[k], centroids[k]) for pose in poses[k]]
                if found.taken and not vetoed[k, t]:
                    current[k] = found.pose
                    relocalised[k, t] = True
                    velocity_known[k] = False
            if config.hinge_project_deg > 0 and hinges[k] is not None and not relocalised[k, t]:
                angle = float(twist_angle(current[k][:3, :3].to(torch.float64), hinges[k].axis))
                if abs(math.degrees(angle)) >= config.hinge_project_deg:
                    current[k] = hinge_pose(hinges[k], angle)
                    projected[k, t] = True
            per_frame[k, t] = time.perf_counter() - start
            if gains[k] is not None:
                gain_history[k, t] = gains[k].numpy()
        for k in range(n_parts):
            poses[k].append(current[k])
            if joint_prior and slides[k] is None and not prismatic:
                hinges[k] = fit_hinge_prior(
                    torch.stack(poses[k]), tensors.means[masks[k]], config, edge_directions=edges[k],
                    edge_lines=lines[k] if on_edge[k] else None,
                )  # fmt: skip
                if hinges[k] is not None and joint_prior_from[k] < 0:
                    joint_prior_from[k] = t + 1
        if refresh is not None:
            update = refresh(t, torch.stack(current).numpy())
            if update is not None:
                tracks, track_gaussians = update
        if progress is not None:
            progress(t, n_frames, time.perf_counter() - tic)
    total = time.perf_counter() - begin
    return [
        Stage1Result(
            torch.stack(poses[k]).numpy(), curves[k],
            {"total_s": total, "per_frame_s": per_frame[k], "iterations": iterations[k],
             "colour_gain": gain_history[k], "joint_prior_from": int(joint_prior_from[k]),
             "held": held[k], "relocalised": relocalised[k], "search_iou": search_iou[k],
             "relocalise_vetoed": vetoed[k], "hinge_projected": projected[k],
             "edge_hinge_from": int(edge_hinge_from[k]), "slide_from": int(slide_from[k])},
        )  # fmt: skip
        for k in range(n_parts)
    ]
