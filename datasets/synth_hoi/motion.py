"""The interaction scenario of synth-hoi: stance, timeline, hand and foot targets, and the solved motion.

One sample: an Anny body stands in front of an :class:`~arthoi_bench.datasets.synth_hoi.objects.HOIObject`
(idle), reaches for its grasp point, holds it while the moving part opens (stepping along when the
grasp point moves out of reach), lets go and returns to the idle pose where it stands. The part is
closed before the grasp and keeps its final opening after the release.

- **Idle pose** (:func:`idle_pose`): Anny's rest A-pose with straighter elbows and the arms turned down.
- **Stances** (:func:`plan_stances`): a grid of pelvis positions and headings in front of the object,
  for each hand, is searched for a start stance (grasping the closed part) and an end stance (at the
  final opening) such that, with the body moving linearly from one to the other as the part opens,
  the grasping shoulder stays within reach of the grasp point, the grasp point stays in front of the
  body, the shoulder stays in front of the grasp surface and the idle body's outline
  (:func:`body_outline`) keeps ``clearance_m`` from the object. The cost prefers a comfortable
  shoulder–grasp distance and little walking; one of the five cheapest plans is drawn. When none is
  feasible the final opening is reduced by 15 % and the search repeated.
- **Timeline** (:func:`draw_timeline`): idle, reach, hold, opening (a cosine ease from closed to the
  final opening, the body moving with it), hold, release, idle.
- **Hand targets** (:func:`hand_targets`): the flat hand rests on the handle: the grasping
  middle-finger base ``palm_offset_m`` in front of the grasp point, the wrist a hand length away along
  the surface towards the shoulder (:func:`hand_direction`), the index and little-finger bases on the
  plane ``palm_offset_m`` in front of the surface; reach and release follow quadratic Bézier curves
  through a point in front of the grasp.
- **Feet** (:func:`foot_targets`): planted; when the body moves between the stances each foot steps
  once (the one with the longer way first, the second after it lands), lifted ``step_height_m``.
- **Pelvis** (:func:`pelvis_path`): moves with the stances, leans towards the grasp point by ``lean_m``
  and lowers by ``crouch_m`` while holding, and lowers further where a planted foot would otherwise be
  out of the leg's reach.
- **IK** (:mod:`~arthoi_bench.datasets.synth_hoi.ik`): the legs in closed form (:func:`leg_ik`, feet
  exactly on their targets); the grasping arm (collar, shoulder, elbow, wrist), the three spine joints
  and the other arm's shoulder and elbow (its hand kept where the idle pose hangs it) by Adam, per
  frame warm-started from the previous frame, then refined over all frames jointly with a smoothness
  term (:func:`refine_sequence`), regularised towards the idle pose.

Frames: world z-up, metres; Anny's forward is −y, a heading ψ turns the body about z, so it faces
(sin ψ, −cos ψ, 0).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Literal

import numpy as np

from arthoi_bench.api.errors import DatasetError
from arthoi_bench.body import JOINT_INDEX
from arthoi_bench.body.anny_model import POSE_JOINTS
from arthoi_bench.datasets.synth_hoi.ik import (
    IKConfig,
    SequenceTargets,
    leg_ik,
    slot,
    solve_sequence,
)
from arthoi_bench.datasets.synth_hoi.objects import HOIObject
from arthoi_bench.datasets.synth_hoi.skeleton import AnnySkeleton

Hand = Literal["left", "right"]
#: Foot joints held by the IK: (ankle, toe base) of each foot.
FOOT_TARGETS: tuple[str, ...] = ("left_ankle", "left_foot", "right_ankle", "right_foot")


@dataclass(frozen=True)
class ScenarioConfig:
    """Constants of the interaction scenario (docs/datasets.md, synth-hoi)."""

    idle_shoulder_deg: float = 35.0
    """Idle pose: each upper arm turned down from Anny's A-pose by this angle (about the forward axis)."""
    idle_elbow_straighten: float = 0.7
    """Idle pose: this fraction of the rest pose's elbow bend is undone (the hands hang beside the thighs)."""
    clearance_m: float = 0.1
    """Horizontal clearance between the idle body's outline and the object, metres (it also covers the
    lean and the spine bend while holding)."""
    foot_clearance_m: float = 0.05
    """Horizontal clearance between each foot's (and lower leg's) outline and the object, metres."""
    reach_fraction_max: float = 0.9
    """The shoulder–grasp distance stays below this fraction of the arm length (shoulder → middle1)."""
    reach_fraction_min: float = 0.35
    """… and above this fraction (no cramped elbow)."""
    reach_preferred: float = 0.68
    """Preferred shoulder–grasp distance, as a fraction of the arm length."""
    max_reach_angle_deg: float = 65.0
    """The grasp point stays within this horizontal angle of the body's heading, seen from the shoulder."""
    plan_samples: int = 14
    """Openings (closed … final) at which a plan is checked."""
    max_travel_m: float = 0.55
    """Longest pelvis travel between the start and end stances (one step per foot), metres."""
    travel_cost_per_m: float = 0.05
    """Plan cost per metre of pelvis travel (against a comfort cost of about 0.01–0.05)."""
    revolute_opening_deg: tuple[float, float] = (45.0, 75.0)
    """Final opening of a hinged part, degrees (then reduced when no plan reaches it)."""
    prismatic_opening: tuple[float, float] = (0.5, 0.85)
    """Final opening of a sliding part, as a fraction of its range (capped at ``max_slide_m``)."""
    max_slide_m: float = 0.3
    """Longest slide, metres."""
    palm_offset_m: float = 0.035
    """While holding, the middle-finger, index and little-finger bases and the wrist lie this far in front
    of the grasp surface (along its outward normal): the flat hand rests on the handle."""
    approach_distance_m: float = 0.2
    """Bézier control point of reach and release: this far in front of the grasp (along the normal)."""
    other_hand_weight: float = 0.3
    """IK weight of the other wrist's target (where the idle pose hangs it under the pelvis), relative to
    the grasping hand's targets: low, it only keeps the free arm from swinging into the object."""
    palm_ramp_frames: int = 5
    """The palm-orientation targets fade in over the last frames of the reach (and out over the release)."""
    lean_m: tuple[float, float] = (0.02, 0.05)
    """Horizontal pelvis lean towards the grasp point while holding it, metres."""
    crouch_m: tuple[float, float] = (0.01, 0.03)
    """Pelvis lowering while holding, metres (knees slightly bent)."""
    step_height_m: float = 0.06
    """Peak lift of a stepping foot, metres."""
    min_step_m: float = 0.05
    """Feet step only when the pelvis travels at least this far (or turns more than 10°)."""
    idle_frames: tuple[int, int] = (4, 8)
    """Idle frames before the reach (and, as a minimum, after the release)."""
    reach_frames: tuple[int, int] = (14, 20)
    """Frames from the idle pose to the grasp."""
    hold_frames: tuple[int, int] = (3, 6)
    """Frames holding the closed part before it moves, and holding it after it stops."""
    min_open_frames: int = 22
    """Frames of the opening motion at least (each foot's step takes half of them). With the ranges above
    a sample has at most 66 + 22 = 88 frames, so a drawn length of 60–90 is kept when it allows 22."""
    release_frames: tuple[int, int] = (12, 18)
    """Frames from the release back to the idle pose."""
    contact_threshold_m: float = 0.05
    """A frame is a contact frame when the grasping middle-finger base is this close to the grasp point."""
    ik: IKConfig = IKConfig()
    """Optimiser settings of the per-frame IK."""


@dataclass(frozen=True)
class Stance:
    """Where the body stands: idle pelvis position (3,) world metres, and heading ψ (radians)."""

    pelvis: np.ndarray
    heading: float


@dataclass(frozen=True)
class Plan:
    """The stances of one sample.

    Attributes:
        start: stance while grasping the closed part.
        end: stance at the final opening (the body walks from start to end while the part opens).
        hand: the grasping hand.
        final_opening: the opening the part reaches, radians or metres.
    """

    start: Stance
    end: Stance
    hand: Hand
    final_opening: float


@dataclass(frozen=True)
class Timeline:
    """Frame indices of the phases and the per-frame opening.

    Attributes:
        n_frames: T.
        reach_start: first frame of the reach.
        grasp: first frame with the hand on the grasp point.
        move_start: first frame of the opening motion; move_end: first frame after it.
        release: first frame of the release (the hand leaves the grasp point).
        idle_again: first frame back in the idle pose.
        openings: (T,) joint state of the moving part, radians or metres from closed.
        progress: (T,) opening fraction in [0, 1] (the body's progress from the start to the end stance).
    """

    n_frames: int
    reach_start: int
    grasp: int
    move_start: int
    move_end: int
    release: int
    idle_again: int
    openings: np.ndarray
    progress: np.ndarray


@dataclass(frozen=True)
class Motion:
    """The solved ground-truth motion (Anny parameters) and what it was solved for.

    Attributes:
        transl: (T, 3) pelvis, world metres.
        global_orient: (T, 3) axis-angle, radians.
        pose: (T, 21, 3) axis-angle of ``POSE_JOINTS``, radians.
        phenotype: (6,) in [0, 1].
        plan: the stances and hand.
        timeline: phases and openings.
        middle1_targets: (T, 3) target of the grasping middle-finger base (NaN in idle frames).
        wrist_targets: (T, 3) target of the grasping wrist (NaN in idle frames).
        foot_targets: (T, 4, 3) targets of :data:`FOOT_TARGETS`.
        foot_planted: (T, 4) bool, whether each foot joint is planted (not stepping).
        grasp_points: (T, 3) the grasp point on the moving part at each frame's opening.
        ik_seconds: time spent in the IK.
    """

    transl: np.ndarray
    global_orient: np.ndarray
    pose: np.ndarray
    phenotype: np.ndarray
    plan: Plan
    timeline: Timeline
    middle1_targets: np.ndarray
    wrist_targets: np.ndarray
    foot_targets: np.ndarray
    foot_planted: np.ndarray
    grasp_points: np.ndarray
    ik_seconds: float


def heading_rotation(heading: float | np.ndarray) -> np.ndarray:
    """(3, 3) (or (N, 3, 3)) rotation about z by ψ."""
    c, s = np.cos(heading), np.sin(heading)
    zero, one = np.zeros_like(c), np.ones_like(c)
    return np.stack(
        [np.stack([c, -s, zero], -1), np.stack([s, c, zero], -1), np.stack([zero, zero, one], -1)], -2
    )


def idle_pose(config: ScenarioConfig, rest_joints: np.ndarray) -> np.ndarray:
    """(21, 3) the idle pose, axis-angle radians: arms hanging beside the body.

    From Anny's rest A-pose, each elbow undoes ``idle_elbow_straighten`` of its bend (a rotation about
    the normal of the upper-arm/forearm plane) and each upper arm turns down by ``idle_shoulder_deg``
    about the body's forward axis.

    Args:
        config: scenario constants.
        rest_joints: (N_BONE_JOINTS, 3) skeleton of the zero pose (pelvis at the origin).
    """
    pose = np.zeros((len(POSE_JOINTS), 3))
    angle = np.deg2rad(config.idle_shoulder_deg)
    for side, sign in (("left", 1.0), ("right", -1.0)):
        shoulder, elbow, wrist = (
            rest_joints[JOINT_INDEX[f"{side}_{name}"]] for name in ("shoulder", "elbow", "wrist")
        )
        upper, fore = elbow - shoulder, wrist - elbow
        axis = np.cross(fore, upper)
        bend = np.arctan2(np.linalg.norm(axis), fore @ upper)
        pose[slot(f"{side}_elbow")] = config.idle_elbow_straighten * bend * axis / np.linalg.norm(axis)
        pose[slot(f"{side}_shoulder")] = [0.0, sign * angle, 0.0]
    return pose


def draw_phenotype(rng: np.random.Generator) -> np.ndarray:
    """(6,) an adult Anny phenotype.

    Gender U(0, 1) (0 male, 1 female), age U(0.5, 0.6) (young adults; anny's stature grows with age up
    to about 0.8), muscle U(0.3, 0.7), weight U(0.3, 0.7), height U(0.4, 0.6), proportions 0.5: statures
    of about 1.50–1.80 m (female) and 1.65–1.93 m (male).
    """
    return np.array(
        [
            rng.uniform(0.0, 1.0),
            rng.uniform(0.5, 0.6),
            rng.uniform(0.3, 0.7),
            rng.uniform(0.3, 0.7),
            rng.uniform(0.4, 0.6),
            0.5,
        ]
    )


def hand_direction(normals: np.ndarray, grasps: np.ndarray, shoulders: np.ndarray) -> np.ndarray:
    """Unit directions from the middle-finger base to the wrist while the hand holds the grasp point.

    The direction from the grasp point to the shoulder, projected onto the grasp surface's plane: the
    flat hand lies on the handle with the fingers pointing away from the person (anny's fingers cannot
    curl, so a hand pointing into the surface would put them through it).

    Args:
        normals: (N, 3) unit outward normals at the grasp points.
        grasps: (N, 3) grasp points, world metres.
        shoulders: (N, 3) or (3,) the grasping shoulder, world metres.

    Returns:
        (N, 3) unit vectors orthogonal to the normals.
    """
    to_shoulder = np.broadcast_to(shoulders, grasps.shape) - grasps
    to_shoulder = to_shoulder / np.maximum(np.linalg.norm(to_shoulder, axis=1, keepdims=True), 1e-9)
    along = to_shoulder - (to_shoulder * normals).sum(1, keepdims=True) * normals
    return along / np.maximum(np.linalg.norm(along, axis=1, keepdims=True), 1e-9)


def _object_tree(obj: HOIObject, opening: float, top: float, spacing: float = 0.02):
    """KD-tree of the horizontal positions of object surface points below ``top`` at one opening."""
    import trimesh
    from scipy.spatial import cKDTree

    points = []
    for k, value in ((0, 0.0), (1, opening)):
        mesh = obj.asset.posed_mesh(k, value)
        count = int(min(6000, max(300, mesh.area / spacing**2)))
        samples, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
        points.append(samples[samples[:, 2] < top][:, :2])
    return cKDTree(np.concatenate(points))


@dataclass(frozen=True)
class Outlines:
    """Horizontal outlines of the idle body, pelvis at the origin, heading 0 (metres).

    Attributes:
        body: (K, 2) the whole body (:func:`body_outline`).
        feet: (2, Kf, 2) the left and the right foot.
    """

    body: np.ndarray
    feet: np.ndarray


def idle_outlines(vertices: np.ndarray, foot_vertices: tuple[np.ndarray, np.ndarray]) -> Outlines:
    """:class:`Outlines` of an idle body from its vertices (V, 3) and its feet's vertex indices.

    A foot's outline covers the foot and the lower leg up to 0.3 m above the sole (the shin leans out
    when the pelvis moves away from a planted foot).
    """
    low = vertices[:, 2] < vertices[:, 2].min() + 0.3
    feet = []
    for index in foot_vertices:
        side = np.sign(vertices[index, 0].mean())
        feet.append(body_outline(vertices[low & (np.sign(vertices[:, 0]) == side)], 10))
    return Outlines(body=body_outline(vertices), feet=np.stack(feet))


def body_outline(vertices: np.ndarray, count: int = 16) -> np.ndarray:
    """(count, 2) points spread along the convex hull of a body's horizontal footprint (metres)."""
    from scipy.spatial import ConvexHull

    xy = np.asarray(vertices)[:, :2]
    ring = xy[ConvexHull(xy).vertices]
    ring = np.concatenate([ring, ring[:1]])
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ring, axis=0), axis=1))])
    at = np.linspace(0.0, lengths[-1], count, endpoint=False)
    return np.stack([np.interp(at, lengths, ring[:, 0]), np.interp(at, lengths, ring[:, 1])], axis=1)


@dataclass(frozen=True)
class _Reach:
    """What :func:`_evaluate_states` needs of one hand and one opening sample."""

    shoulder: np.ndarray  # (3,) idle shoulder, pelvis at the origin, heading 0
    arm: float  # shoulder → middle1 length, metres
    grasp: np.ndarray  # (3,) grasp point at this opening
    normal: np.ndarray  # (3,) its outward normal
    tree: object  # KD-tree of the object's horizontal footprint at this opening


def _evaluate_states(
    xy: np.ndarray,
    heading: np.ndarray,
    reach: _Reach,
    outline: np.ndarray,
    pelvis_height: float,
    config: ScenarioConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Feasibility (N,) and comfort cost (N,) of body states (pelvis xy (N, 2), heading (N,))."""
    rotation = heading_rotation(heading)
    rel = rotation @ reach.shoulder
    shoulders = np.concatenate([xy + rel[:, :2], pelvis_height + rel[:, 2:]], axis=1)
    offset = reach.grasp - shoulders
    distance = np.linalg.norm(offset, axis=1)
    horizontal = offset[:, :2] / np.maximum(np.linalg.norm(offset[:, :2], axis=1, keepdims=True), 1e-9)
    forward = np.stack([np.sin(heading), -np.cos(heading)], axis=1)
    angle = np.degrees(np.arccos(np.clip((horizontal * forward).sum(1), -1.0, 1.0)))
    feasible = (
        (distance <= config.reach_fraction_max * reach.arm)
        & (distance >= config.reach_fraction_min * reach.arm)
        & (angle <= config.max_reach_angle_deg)
        & (-offset @ reach.normal > 0.05)  # the shoulder in front of the grasp surface
    )
    check = np.flatnonzero(feasible)  # the KD-tree query, the costly test, only where still needed
    body = np.einsum("nij,kj->nki", rotation[check, :2, :2], outline) + xy[check, None]  # (n, K, 2)
    clearance, _ = reach.tree.query(body.reshape(-1, 2), distance_upper_bound=config.clearance_m)
    feasible[check] = clearance.reshape(len(check), -1).min(axis=1, initial=np.inf) >= config.clearance_m
    return feasible, (distance / reach.arm - config.reach_preferred) ** 2


def _left_steps_first(way_left: np.ndarray, way_right: np.ndarray) -> np.ndarray:
    """Whether the left foot steps first: its horizontal way is longer, by more than 1 cm (ties: left)."""
    return way_left >= way_right - 0.01


def _feet_clear(
    state_xy: np.ndarray,
    state_heading: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    progress: float,
    rest_joints: np.ndarray,
    outlines: Outlines,
    tree,
    config: ScenarioConfig,
) -> np.ndarray:
    """(M,) whether both feet keep ``foot_clearance_m`` from the object at one moment of the walk a → b.

    The feet are placed as :func:`foot_targets` steps them: the foot with the longer way moves over the
    first half of the opening motion's time, the other over the second half, each along a cosine ease.
    """
    rows = [[JOINT_INDEX[f"{side}_{name}"] for name in ("ankle", "foot")] for side in ("left", "right")]
    rotation_a, rotation_b = (
        heading_rotation(state_heading[a])[:, :2, :2],
        heading_rotation(state_heading[b])[:, :2, :2],
    )
    way = np.stack(
        [
            np.linalg.norm(
                np.einsum("mij,kj->mki", rotation_b, rest_joints[r, :2])
                + state_xy[b, None]
                - np.einsum("mij,kj->mki", rotation_a, rest_joints[r, :2])
                - state_xy[a, None],
                axis=2,
            ).max(axis=1)
            for r in rows
        ],
        axis=1,
    )  # (M, 2)
    travel = np.linalg.norm(state_xy[b] - state_xy[a], axis=1)
    steps = (travel >= config.min_step_m) | (np.abs(state_heading[b] - state_heading[a]) >= np.deg2rad(10.0))
    time = np.arccos(np.clip(1.0 - 2.0 * progress, -1.0, 1.0)) / np.pi  # progress = ease(time)
    first, second = _ease(np.array(min(1.0, 2.0 * time))), _ease(np.array(max(0.0, 2.0 * time - 1.0)))
    left_first = _left_steps_first(way[:, 0], way[:, 1])
    clear = np.ones(len(a), bool)
    for foot, leads in ((0, left_first), (1, ~left_first)):
        s = np.where(steps, np.where(leads, first, second), 0.0)
        heading = (1 - s) * state_heading[a] + s * state_heading[b]
        xy = (1 - s)[:, None] * state_xy[a] + s[:, None] * state_xy[b]
        points = (
            np.einsum("mij,kj->mki", heading_rotation(heading)[:, :2, :2], outlines.feet[foot]) + xy[:, None]
        )
        distance, _ = tree.query(points.reshape(-1, 2), distance_upper_bound=config.foot_clearance_m)
        clear &= distance.reshape(len(a), -1).min(axis=1) >= config.foot_clearance_m
    return clear


def plan_stances(
    obj: HOIObject,
    final_opening: float,
    rest_joints: np.ndarray,
    outlines: Outlines,
    pelvis_height: float,
    rng: np.random.Generator,
    config: ScenarioConfig,
) -> Plan:
    """Search start and end stances (and the hand) for opening ``obj`` (module docstring).

    Body states on a grid (headings π ± 30° in 7.5° steps; pelvis positions 5 cm apart, up to 0.8 m to
    either side of the grasp point and 0.15–1.2 m in front of it) are checked at ``plan_samples``
    openings from closed to the final one. The idle body's outline must keep ``clearance_m`` from the
    object, and each foot, where :func:`foot_targets` puts it at that moment (stepping),
    ``foot_clearance_m``.

    Args:
        obj: the object.
        final_opening: the intended final opening (reduced by 15 % steps until a plan is feasible).
        rest_joints: (N_BONE_JOINTS, 3) joints of the idle pose with the pelvis at the origin, heading 0.
        outlines: the idle body's and feet's horizontal outlines, same frame (:func:`idle_outlines`).
        pelvis_height: idle pelvis height above the floor, metres.
        rng: picks among the best plans.
        config: scenario constants.

    Returns:
        The plan.

    Raises:
        DatasetError: no plan is feasible even for a small opening.
    """
    headings = np.pi + np.deg2rad(np.arange(-30.0, 30.1, 7.5))
    xs = obj.grasp_point[0] + np.arange(-0.8, 0.801, 0.05)
    ys = obj.grasp_point[1] - np.arange(0.15, 1.201, 0.05)
    grid = np.stack(np.meshgrid(headings, xs, ys, indexing="ij"), -1).reshape(-1, 3)
    state_heading, state_xy = grid[:, 0], grid[:, 1:]
    opening = final_opening
    for _ in range(8):
        openings = np.linspace(0.0, opening, config.plan_samples)
        grasps, normals = obj.grasp_at(openings)
        trees = [_object_tree(obj, float(q), top=pelvis_height + 0.9) for q in openings]
        plans: list[tuple[float, str, int, int]] = []
        for hand in ("left", "right"):
            shoulder = rest_joints[JOINT_INDEX[f"{hand}_shoulder"]]
            arm = float(np.linalg.norm(rest_joints[JOINT_INDEX[f"{hand}_middle1"]] - shoulder))
            reaches = [_Reach(shoulder, arm, grasps[i], normals[i], trees[i]) for i in range(len(openings))]
            ok_start, cost_start = _evaluate_states(
                state_xy, state_heading, reaches[0], outlines.body, pelvis_height, config
            )
            ok_end, cost_end = _evaluate_states(
                state_xy, state_heading, reaches[-1], outlines.body, pelvis_height, config
            )
            starts = np.flatnonzero(ok_start)[np.argsort(cost_start[ok_start], kind="stable")][:100]
            ends = np.flatnonzero(ok_end)[np.argsort(cost_end[ok_end], kind="stable")][:100]
            if len(starts) == 0 or len(ends) == 0:
                continue
            a, b = (x.ravel() for x in np.meshgrid(starts, ends, indexing="ij"))
            travel = np.linalg.norm(state_xy[b] - state_xy[a], axis=1)
            keep = travel <= config.max_travel_m
            a, b, travel = a[keep], b[keep], travel[keep]
            if len(a) == 0:
                continue
            feasible = np.ones(len(a), bool)
            cost = cost_start[a] + cost_end[b]
            for i in range(1, len(openings) - 1):
                f = openings[i] / opening
                xy = (1 - f) * state_xy[a] + f * state_xy[b]
                heading = (1 - f) * state_heading[a] + f * state_heading[b]
                ok, c = _evaluate_states(xy, heading, reaches[i], outlines.body, pelvis_height, config)
                feasible &= ok & _feet_clear(
                    state_xy, state_heading, a, b, f, rest_joints, outlines, trees[i], config
                )
                cost += c
            cost = cost / len(openings) + config.travel_cost_per_m * travel
            cost += 0.01 * np.abs(state_heading[b] - state_heading[a])
            plans += [(float(cost[k]), hand, int(a[k]), int(b[k])) for k in np.flatnonzero(feasible)]
        if plans:
            plans.sort()
            _, hand, a, b = plans[int(rng.integers(min(5, len(plans))))]
            start = Stance(np.array([*state_xy[a], pelvis_height]), float(state_heading[a]))
            end = Stance(np.array([*state_xy[b], pelvis_height]), float(state_heading[b]))
            return Plan(start=start, end=end, hand=hand, final_opening=float(opening))
        opening *= 0.85
    raise DatasetError(f"synth-hoi: no feasible stance in front of {obj.asset.name}")


def _ease(x: np.ndarray) -> np.ndarray:
    """Cosine ease from 0 to 1 on [0, 1] (zero velocity at both ends), clamped outside."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def draw_timeline(
    n_frames: int, final_opening: float, rng: np.random.Generator, config: ScenarioConfig
) -> Timeline:
    """Phase lengths drawn from ``config`` and the opening per frame.

    Args:
        n_frames: the intended T (grown when the phases need more frames).
        final_opening: the part's final opening, radians or metres.
        rng: randomness source.
        config: scenario constants.
    """
    draw = lambda bounds: int(rng.integers(bounds[0], bounds[1] + 1))  # noqa: E731
    idle0, reach, hold0 = draw(config.idle_frames), draw(config.reach_frames), draw(config.hold_frames)
    hold1, release, idle1 = draw(config.hold_frames), draw(config.release_frames), draw(config.idle_frames)
    others = idle0 + reach + hold0 + hold1 + release + idle1
    n_move = max(n_frames - others, config.min_open_frames)
    grasp = idle0 + reach
    move_start = grasp + hold0
    move_end = move_start + n_move
    release_at = move_end + hold1
    t = np.arange(others + n_move)
    progress = _ease((t - move_start + 1) / n_move)
    return Timeline(
        n_frames=others + n_move,
        reach_start=idle0,
        grasp=grasp,
        move_start=move_start,
        move_end=move_end,
        release=release_at,
        idle_again=release_at + release,
        openings=final_opening * progress,
        progress=progress,
    )


def _bezier(start: np.ndarray, control: np.ndarray, end: np.ndarray, s: np.ndarray) -> np.ndarray:
    s = s[:, None]
    return (1 - s) ** 2 * start + 2 * s * (1 - s) * control + s**2 * end


def body_path(plan: Plan, timeline: Timeline) -> tuple[np.ndarray, np.ndarray]:
    """Idle pelvis positions (T, 3) and headings (T,) along the walk from the start to the end stance."""
    f = timeline.progress[:, None]
    pelvis = (1 - f) * plan.start.pelvis + f * plan.end.pelvis
    heading = (1 - f[:, 0]) * plan.start.heading + f[:, 0] * plan.end.heading
    return pelvis, heading


def hand_targets(
    obj: HOIObject,
    timeline: Timeline,
    shoulders: np.ndarray,
    idle_middle1: tuple[np.ndarray, np.ndarray],
    idle_wrist: tuple[np.ndarray, np.ndarray],
    hand_length: float,
    config: ScenarioConfig,
) -> dict[str, np.ndarray]:
    """Per-frame targets of the grasping hand (NaN where none), and the grasp points and normals.

    While holding: the middle-finger base at grasp + δ n (δ = ``palm_offset_m``, n the outward normal),
    the wrist a hand length further along :func:`hand_direction`, and the index and little-finger bases on
    the plane δ in front of the grasp surface (so the palm lies flat on it); the palm targets fade in
    over the last ``palm_ramp_frames`` of the reach and out over the first of the release. Reach and
    release follow quadratic Bézier curves through a control point ``approach_distance_m`` in front of
    the grasp.

    Args:
        obj: the object.
        timeline: the phases.
        shoulders: (T, 3) the grasping shoulder of the idle body along the path, world.
        idle_middle1: the middle-finger base in the idle pose at the start and at the end stance, world.
        idle_wrist: the wrist likewise.
        hand_length: |middle1 − wrist|, metres.
        config: scenario constants.

    Returns:
        ``middle1``, ``wrist`` (T, 3) point targets; ``palm_point``, ``palm_normal`` (T, 3) the palm plane;
        ``palm_weight`` (T,) in [0, 1]; ``grasp_points``, ``grasp_normals`` (T, 3).
    """
    n_frames = timeline.n_frames
    grasps, normals = obj.grasp_at(timeline.openings)
    along = hand_direction(normals, grasps, shoulders)
    middle1 = np.full((n_frames, 3), np.nan)
    wrist = np.full((n_frames, 3), np.nan)
    held = slice(timeline.grasp, timeline.release)
    palm = grasps + config.palm_offset_m * normals
    middle1[held] = palm[held]
    wrist[held] = palm[held] + hand_length * along[held]
    # Reach: from the idle hand to the grasp, arriving from in front of the grasp surface.
    reach = np.arange(timeline.reach_start, timeline.grasp)
    s = _ease((reach - timeline.reach_start + 1) / (timeline.grasp - timeline.reach_start))
    g = timeline.grasp
    for targets, (idle, _) in ((middle1, idle_middle1), (wrist, idle_wrist)):
        targets[reach] = _bezier(idle, targets[g] + config.approach_distance_m * normals[g], targets[g], s)
    # Release: leave to the front, back to the idle hand of the end stance.
    back = np.arange(timeline.release, timeline.idle_again)
    s = _ease((back - timeline.release + 1) / (timeline.idle_again - timeline.release))
    last = timeline.release - 1
    for targets, (_, idle) in ((middle1, idle_middle1), (wrist, idle_wrist)):
        start = targets[last]
        targets[back] = _bezier(start, start + config.approach_distance_m * normals[last], idle, s)
    t = np.arange(n_frames)
    ramp = config.palm_ramp_frames
    weight = np.clip(
        np.minimum((t - timeline.grasp + ramp + 1) / (ramp + 1), (timeline.release + ramp - t) / (ramp + 1)),
        0,
        1,
    )
    return {
        "middle1": middle1,
        "wrist": wrist,
        "palm_point": palm,
        "palm_normal": normals,
        "palm_weight": _ease(weight),
        "grasp_points": grasps,
        "grasp_normals": normals,
    }


def foot_targets(
    plan: Plan, timeline: Timeline, rest_joints: np.ndarray, config: ScenarioConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Targets of :data:`FOOT_TARGETS` per frame and whether each is planted.

    The feet stand as in the idle pose under the start stance; when the body walks to the end stance
    each foot steps once, the foot with the longer way (horizontally; within 1 cm, the left) first over
    the first half of the opening motion,
    the other over the second half: the foot's heading and position ease from the old to the new
    placement and it is lifted by ``step_height_m`` · sin²(π s) (s the time fraction of the step).

    Returns:
        targets (T, 4, 3) world metres, planted (T, 4) bool.
    """
    indices = [JOINT_INDEX[name] for name in FOOT_TARGETS]
    rel = rest_joints[indices]  # (4, 3) relative to the pelvis, heading 0
    place = lambda stance: (heading_rotation(stance.heading) @ rel.T).T + stance.pelvis  # noqa: E731
    old, new = place(plan.start), place(plan.end)
    targets = np.broadcast_to(old, (timeline.n_frames, 4, 3)).copy()
    planted = np.ones((timeline.n_frames, 4), bool)
    travel = np.linalg.norm(plan.end.pelvis[:2] - plan.start.pelvis[:2])
    turn = abs(plan.end.heading - plan.start.heading)
    if travel < config.min_step_m and turn < np.deg2rad(10.0):
        return targets, planted
    feet = [(0, 1), (2, 3)]  # (ankle, toe base) rows of the left and right foot
    way = [np.linalg.norm(new[list(rows), :2] - old[list(rows), :2], axis=1).max() for rows in feet]
    order = [0, 1] if _left_steps_first(np.array(way[0]), np.array(way[1])) else [1, 0]
    middle = (timeline.move_start + timeline.move_end) // 2
    windows = [(timeline.move_start, middle), (middle, timeline.move_end)]
    for foot, (begin, end) in zip(order, windows, strict=True):
        rows = list(feet[foot])
        ankle_old, ankle_new = old[rows[0]], new[rows[0]]
        frames = np.arange(begin, end)
        s_lin = (frames - begin + 1) / (end - begin)
        s = _ease(s_lin)
        heading = (1 - s) * plan.start.heading + s * plan.end.heading
        ankle = (1 - s[:, None]) * ankle_old + s[:, None] * ankle_new
        ankle[:, 2] += config.step_height_m * np.sin(np.pi * s_lin) ** 2  # zero vertical speed at both ends
        toe_offset = heading_rotation(heading) @ (rel[rows[1]] - rel[rows[0]])  # (n, 3)
        targets[frames, rows[0]] = ankle
        targets[frames, rows[1]] = ankle + toe_offset
        planted[frames[:-1], rows[0]] = planted[frames[:-1], rows[1]] = False
        targets[end:, rows[0]], targets[end:, rows[1]] = ankle_new, new[rows[1]]
    return targets, planted


def pelvis_path(
    plan: Plan,
    timeline: Timeline,
    grasp_point: np.ndarray,
    feet: np.ndarray,
    rest_joints: np.ndarray,
    rng: np.random.Generator,
    config: ScenarioConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis positions (T, 3) and headings (T,): walk, lean, crouch, and lowering for far feet.

    The lowering: where a foot target lies r metres (horizontally) from where the idle leg puts it
    under the current pelvis, the pelvis drops by sqrt(L² + r²) − L (L the idle hip-to-ankle height) so
    the leg still reaches it, smoothed over a few frames.
    """
    from scipy.ndimage import gaussian_filter1d

    pelvis, heading = body_path(plan, timeline)
    lean, crouch = rng.uniform(*config.lean_m), rng.uniform(*config.crouch_m)
    t = np.arange(timeline.n_frames)
    hold = _ease((t - timeline.reach_start) / (timeline.grasp - timeline.reach_start)) - _ease(
        (t - timeline.release) / (timeline.idle_again - timeline.release)
    )
    towards = grasp_point[None, :2] - pelvis[:, :2]
    towards /= np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-9)
    pelvis[:, :2] += lean * hold[:, None] * towards
    pelvis[:, 2] -= crouch * hold
    indices = [JOINT_INDEX[name] for name in ("left_ankle", "right_ankle")]
    rel = rest_joints[indices]
    under = np.einsum("tij,kj->tki", heading_rotation(heading), rel) + pelvis[:, None]  # (T, 2, 3)
    reach = np.linalg.norm(feet[:, [0, 2], :2] - under[..., :2], axis=2)  # (T, 2)
    height = -rel[:, 2].mean()
    drop = np.sqrt(height**2 + reach.max(axis=1) ** 2) - height
    pelvis[:, 2] -= gaussian_filter1d(drop, 2.0, mode="nearest")
    return pelvis, heading


def solve_motion(
    obj: HOIObject,
    skeleton: AnnySkeleton,
    phenotype: np.ndarray,
    pelvis_height: float,
    outlines: Outlines,
    n_frames: int,
    rng: np.random.Generator,
    config: ScenarioConfig = ScenarioConfig(),
) -> Motion:
    """Draw the scenario and solve the body motion by per-frame IK.

    Args:
        obj: the object to open.
        skeleton: the skeleton of ``phenotype``.
        phenotype: (6,) Anny phenotype.
        pelvis_height: pelvis height that puts the idle body's soles on the floor, metres.
        outlines: horizontal outlines of the idle body and its feet (pelvis at the origin, heading 0),
            metres (:func:`idle_outlines`).
        n_frames: intended number of frames (the timeline may grow it).
        rng: randomness source (drawn in a fixed order).
        config: scenario constants.

    Returns:
        The motion.
    """
    import torch

    part = obj.part
    if part.joint_type == "revolute":
        final = np.deg2rad(rng.uniform(*config.revolute_opening_deg))
    else:
        final = min(part.open_range * rng.uniform(*config.prismatic_opening), config.max_slide_m)
    final = min(final, part.open_range)
    zero = torch.zeros(1, 3, dtype=torch.float64)
    with torch.no_grad():
        rest = skeleton.joints(zero, zero, torch.zeros(1, len(POSE_JOINTS), 3, dtype=torch.float64))[
            0
        ].numpy()
        idle = idle_pose(config, rest)
        rest_joints = skeleton.joints(zero, zero, torch.as_tensor(idle)[None])[0].numpy()
    plan = plan_stances(obj, final, rest_joints, outlines, pelvis_height, rng, config)
    timeline = draw_timeline(n_frames, plan.final_opening, rng, config)
    hand = plan.hand
    j_mid, j_wrist, j_shoulder = (JOINT_INDEX[f"{hand}_{name}"] for name in ("middle1", "wrist", "shoulder"))
    side = "L" if hand == "left" else "R"
    j_index, j_little = (skeleton.extra_index[f"finger{k}-1.{side}"] for k in (2, 5))
    idle_path, heading_path = body_path(plan, timeline)
    rotations = heading_rotation(heading_path)
    shoulders = np.einsum("tij,j->ti", rotations, rest_joints[j_shoulder]) + idle_path
    at = lambda stance, joint: heading_rotation(stance.heading) @ rest_joints[joint] + stance.pelvis  # noqa: E731
    hand_length = float(np.linalg.norm(rest_joints[j_mid] - rest_joints[j_wrist]))
    hands = hand_targets(
        obj,
        timeline,
        shoulders,
        (at(plan.start, j_mid), at(plan.end, j_mid)),
        (at(plan.start, j_wrist), at(plan.end, j_wrist)),
        hand_length,
        config,
    )
    feet, planted = foot_targets(plan, timeline, rest_joints, config)
    transl, heading = pelvis_path(plan, timeline, obj.grasp_point, feet, rest_joints, rng, config)
    orient = np.zeros((timeline.n_frames, 3))
    orient[:, 2] = heading

    other = "right" if hand == "left" else "left"
    arm = [slot(f"{hand}_{j}") for j in ("collar", "shoulder", "elbow", "wrist")]
    other_arm = [slot(f"{other}_{j}") for j in ("shoulder", "elbow")]
    spine = [slot(j) for j in ("spine1", "spine2", "spine3")]
    free = arm + spine + other_arm
    slot_weights = np.full(len(POSE_JOINTS), 1e-3)
    slot_weights[arm] = [3e-3, 1e-4, 1e-4, 3e-4]
    slot_weights[other_arm] = 1e-3
    slot_weights[spine] = 3e-3

    start = time.perf_counter()
    pose = np.tile(idle, (timeline.n_frames, 1, 1))
    for leg, rows in (("left", (0, 1)), ("right", (2, 3))):
        leg_rotations, _ = leg_ik(rest_joints, transl, orient, leg, feet[:, rows[0]], feet[:, rows[1]])
        for k, joint in enumerate(("hip", "knee", "ankle")):
            pose[:, slot(f"{leg}_{joint}")] = leg_rotations[:, k]
    n_frames = timeline.n_frames
    # The other hand hangs where the idle pose puts it under the pelvis, so leaning does not swing it
    # into the object.
    j_other = JOINT_INDEX[f"{other}_wrist"]
    other_wrist = np.einsum("tij,j->ti", heading_rotation(heading), rest_joints[j_other]) + transl
    joint_rows = np.array([j_mid, j_wrist, j_index, j_little, j_other])
    points = np.stack(
        [hands["middle1"], hands["wrist"], hands["palm_point"], hands["palm_point"], other_wrist], axis=1
    )
    held = np.isfinite(hands["middle1"][:, 0]) * 1.0
    other_weight = np.full(n_frames, config.other_hand_weight)
    weights = np.stack([held, held, hands["palm_weight"], hands["palm_weight"], other_weight], axis=1)
    normals = np.zeros((n_frames, 5, 3))
    normals[:, 2] = normals[:, 3] = hands["palm_normal"]
    sequence = SequenceTargets(
        joints=joint_rows, points=np.nan_to_num(points), weights=weights, normals=normals
    )
    active = slice(timeline.reach_start, timeline.idle_again)
    plane = np.zeros(weights.shape, dtype=bool)
    plane[:, 2:4] = True  # the palm's two finger bases: on the surface plane, not at a point
    pose = solve_sequence(
        skeleton, transl, orient, pose, sequence, plane, free, idle, slot_weights, active, config.ik
    )
    ik_seconds = time.perf_counter() - start
    return Motion(
        transl=transl,
        global_orient=orient,
        pose=pose,
        phenotype=np.asarray(phenotype, np.float64),
        plan=plan,
        timeline=timeline,
        middle1_targets=hands["middle1"],
        wrist_targets=hands["wrist"],
        foot_targets=feet,
        foot_planted=planted,
        grasp_points=hands["grasp_points"],
        ik_seconds=ik_seconds,
    )
