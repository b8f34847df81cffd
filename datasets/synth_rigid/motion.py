"""The scenarios of synth-rigid: a person pushes or lifts a rigid object, solved by synth-hoi's IK.

The building blocks are synth-hoi's (:mod:`arthoi_bench.datasets.synth_hoi.motion` and ``.ik``): the
idle pose, the timeline of :func:`~arthoi_bench.datasets.synth_hoi.motion.draw_timeline` (push), the
walk between two stances (:func:`~arthoi_bench.datasets.synth_hoi.motion.body_path`), the foot steps
(:func:`~arthoi_bench.datasets.synth_hoi.motion.foot_targets`, re-timed for a push), the flat-hand direction
(:func:`~arthoi_bench.datasets.synth_hoi.motion.hand_direction`), the closed-form leg IK and the
per-frame and whole-sequence arm and spine IK (:func:`~arthoi_bench.datasets.synth_hoi.ik.solve_frame`,
:func:`~arthoi_bench.datasets.synth_hoi.ik.refine_sequence`) with synth-hoi's weights. What differs:

- **One or two hands** hold the object (:attr:`RigidObject.two_handed`): each holding hand gets
  synth-hoi's flat-hand targets (middle-finger base ``palm_offset_m`` in front of its grasp point, wrist
  a hand length towards the shoulder along the surface, index and little-finger bases on the palm
  plane); a free hand hangs as in synth-hoi (weight ``other_hand_weight``). On the side faces of a
  lifted box the wrist direction is flattened (``side_grasp_wrist_rise``): fingers forward, thumbs over
  the top.
- **Push** (synth-hoi's :func:`draw_timeline`; its "opening" is the displacement along +y): idle,
  reach, hold, push (cosine ease over 0.25–0.45 m), hold, release, idle. The body walks from a start
  to an end stance with the push; each foot steps once (:func:`push_foot_targets`), the first over
  40–78 % of the push, the second over 78–110 % (into the hold after it), so the first foot leads the
  object by at most 13 % of the walk (synth-hoi's halves would let it lead by 50 % and step into it).
- **Lift** (:func:`draw_lift_timeline`): idle, reach, hold, lift (cosine ease up by 0.10–0.22 m), hold
  at the top, lower (cosine ease back onto the table), hold, release, idle; the feet stay planted.
  Reach and release follow cubic Bézier curves whose inner control points lie ``hand_over_support_m``
  above the table top, so the hanging fingers do not sweep through the table edge.
- **Stances** (:func:`plan_stance`, synth-hoi's search for one or two hands): pelvis positions every
  5 cm up to 0.5 m to either side of the grasp points' centre and 0.15–1.0 m in front of it, headings
  π ± 15° in 5° steps; at ``plan_samples`` displacements from 0 to the final one (the body on its way
  from the start to the end stance), every holding shoulder within 35–90 % of its arm (shoulder →
  middle-finger base) of its grasp point, the grasp within 65° of the heading, for a push the shoulder
  5 cm behind the pushed face; the outline of the body above 0.3 m (lift: above the table top − 0.1 m)
  ``clearance_m`` (lift: ``support_clearance_m``) from the object and table above that height, and
  each foot with its lower leg, where the steps put it at that moment, ``foot_clearance_m`` from what
  stands below 0.3 m. Cost: (distance / arm − 0.68)² averaged over hands and displacements + 0.05 per
  metre of walk + 0.01 per radian of turn (lift: of heading away from π); one of the five cheapest
  plans is drawn. Without a feasible plan the push or lift is shortened by 15 % (up to three times).
- **Pelvis**: synth-hoi's lean (towards the holding hands' current grasp points, so it follows a pushed
  object), crouch, and lowering where a planted foot would be out of the leg's reach.

Frames: world z-up, metres; heading ψ faces (sin ψ, −cos ψ, 0); the person stands on the -y side of the
object facing +y (ψ ≈ π).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from arthoi_bench.api.errors import DatasetError
from arthoi_bench.body import JOINT_INDEX
from arthoi_bench.body.anny_model import POSE_JOINTS
from arthoi_bench.datasets.synth_hoi.ik import (
    SequenceTargets,
    leg_ik,
    slot,
    solve_sequence,
)
from arthoi_bench.datasets.synth_hoi.motion import (
    Plan,
    ScenarioConfig,
    Stance,
    Timeline,
    body_outline,
    body_path,
    draw_timeline,
    foot_targets,
    hand_direction,
    heading_rotation,
    idle_pose,
)
from arthoi_bench.datasets.synth_hoi.skeleton import AnnySkeleton
from arthoi_bench.datasets.synth_rigid.objects import RigidObject

HANDS: tuple[str, str] = ("left", "right")
_SCENARIO = ScenarioConfig()
#: The feet and lower legs (synth-hoi's foot outlines) are checked against what stands below this height.
FOOT_BAND_M = 0.3


@dataclass(frozen=True)
class RigidScenarioConfig:
    """Constants of the push and lift scenarios (docs/datasets.md, synth-rigid)."""

    push_distance_m: tuple[float, float] = (0.25, 0.45)
    """How far the object is pushed, metres."""
    lift_height_m: tuple[float, float] = (0.10, 0.22)
    """How high the box is lifted, metres."""
    lift_reach_frames: tuple[int, int] = (12, 16)
    """Frames from the idle pose to the grasp, lift (a push uses synth-hoi's ``reach_frames``)."""
    lift_release_frames: tuple[int, int] = (10, 14)
    """Frames from the release back to the idle pose, lift."""
    top_hold_frames: tuple[int, int] = (4, 8)
    """Frames holding the lifted box at the top."""
    min_lift_frames: int = 10
    """Frames of the lift and of the lowering, each at least (the rest of the drawn length is theirs)."""
    heading_range_deg: float = 15.0
    """Stance headings π ± this, degrees …"""
    heading_step_deg: float = 5.0
    """… in steps of this."""
    lateral_range_m: float = 0.5
    """Stance pelvis positions up to this far to either side of the grasp points' centre, metres …"""
    distance_range_m: tuple[float, float] = (0.15, 1.0)
    """… and this far in front of it (towards -y), metres …"""
    grid_step_m: float = 0.05
    """… every this many metres."""
    push_step_windows: tuple[tuple[float, float], tuple[float, float]] = ((0.4, 0.78), (0.78, 1.1))
    """Push: when the first and the second foot step, as fractions of the push's duration from its start
    (the second may end in the hold after it). One step per foot, late enough that the first stepping
    foot leads the object by at most 13 % of the walk (with synth-hoi's halves it would lead by 50 %)."""
    plan_samples: int = 6
    """Displacements (0 … final) at which a stance plan is checked."""
    support_clearance_m: float = 0.05
    """Lift: horizontal clearance between the body above the table top − 0.1 m and the table top / box."""
    hand_over_support_m: float = 0.2
    """Lift: the reach and release curves' control points lie at least this far above the table top (the
    hanging fingers reach about 0.15 m below the middle-finger base)."""
    side_grasp_wrist_rise: float = 0.3
    """Lift (hands on the box's sides): the wrist lies towards the shoulder along the surface with the
    vertical part of that direction scaled by this, so the fingers point forwards (and the thumb over
    the box's top) rather than down (synth-hoi's direction, for which the thumb goes into the box)."""


@dataclass(frozen=True)
class RigidMotion:
    """The solved ground-truth motion (Anny parameters) and what it was solved for.

    Attributes:
        transl: (T, 3) pelvis, world metres; global_orient: (T, 3) axis-angle; pose: (T, 21, 3).
        phenotype: (6,) in [0, 1].
        plan: the stances (``plan.hand`` is the primary hand; ``final_opening`` the push or lift, m).
        timeline: the phases (``openings`` = the object's displacement along its axis per frame, m).
        phases: frame indices of every phase (the timeline's and, for a lift, ``top_start`` and
            ``lower_start``).
        hands: the holding hands; primary: the one the pose prior's hand miss applies to.
        targets: per holding hand, ``middle1``, ``wrist`` (T, 3) IK targets (NaN in idle frames) and
            ``grasp_points``, ``grasp_normals`` (T, 3) at each frame's displacement.
        foot_targets: (T, 4, 3); foot_planted: (T, 4) bool.
        ik_seconds: time spent in the IK.
    """

    transl: np.ndarray
    global_orient: np.ndarray
    pose: np.ndarray
    phenotype: np.ndarray
    plan: Plan
    timeline: Timeline
    phases: dict[str, int]
    hands: tuple[str, ...]
    primary: str
    targets: dict[str, dict[str, np.ndarray]]
    foot_targets: np.ndarray
    foot_planted: np.ndarray
    ik_seconds: float

    @property
    def displacement(self) -> np.ndarray:
        """(T,) the object's displacement along its axis, metres."""
        return self.timeline.openings


def _ease(x: np.ndarray) -> np.ndarray:
    """Cosine ease from 0 to 1 on [0, 1] (zero velocity at both ends), clamped outside (synth-hoi's)."""
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))


def draw_lift_timeline(
    n_frames: int,
    height: float,
    rng: np.random.Generator,
    scenario: ScenarioConfig,
    rigid: RigidScenarioConfig,
) -> tuple[Timeline, dict[str, int]]:
    """Phases of a lift and the box's height per frame (``openings``); the body does not walk.

    Args:
        n_frames: the intended T (grown when the phases need more frames).
        height: how high the box is lifted, metres.
        rng: randomness source.
        scenario: synth-hoi's constants (idle and hold frames).
        rigid: the lift's constants.

    Returns:
        synth-hoi's :class:`Timeline` (``move_start`` … ``move_end`` spans lift, top hold and lowering;
        ``progress`` is 0) and the phases, with ``top_start`` and ``lower_start``.
    """
    draw = lambda bounds: int(rng.integers(bounds[0], bounds[1] + 1))  # noqa: E731
    idle0, reach, hold0 = (
        draw(scenario.idle_frames),
        draw(rigid.lift_reach_frames),
        draw(scenario.hold_frames),
    )
    top, hold1 = draw(rigid.top_hold_frames), draw(scenario.hold_frames)
    release, idle1 = draw(rigid.lift_release_frames), draw(scenario.idle_frames)
    others = idle0 + reach + hold0 + top + hold1 + release + idle1
    n_move = max(n_frames - others, 2 * rigid.min_lift_frames)
    n_up = n_move // 2
    n_down = n_move - n_up
    grasp = idle0 + reach
    move_start = grasp + hold0
    top_start = move_start + n_up
    lower_start = top_start + top
    move_end = lower_start + n_down
    release_at = move_end + hold1
    idle_again = release_at + release
    total = idle_again + idle1
    t = np.arange(total)
    profile = _ease((t - move_start + 1) / n_up) - _ease((t - lower_start + 1) / n_down)
    timeline = Timeline(
        n_frames=total, reach_start=idle0, grasp=grasp, move_start=move_start, move_end=move_end,
        release=release_at, idle_again=idle_again, openings=height * profile, progress=np.zeros(total),
    )  # fmt: skip
    return timeline, {**_phases(timeline), "top_start": top_start, "lower_start": lower_start}


def _phases(timeline: Timeline) -> dict[str, int]:
    return {
        name: int(getattr(timeline, name))
        for name in ("reach_start", "grasp", "move_start", "move_end", "release", "idle_again")
    }


def _footprint_tree(meshes, low: float, high: float, spacing: float = 0.02):
    """KD-tree of the horizontal positions of surface samples of ``meshes`` with low ≤ z < high."""
    import trimesh
    from scipy.spatial import cKDTree

    points = [np.full((1, 2), 1e6)]  # a far sentinel: an empty selection stays a valid tree
    for mesh in meshes:
        count = int(min(6000, max(300, mesh.area / spacing**2)))
        samples, _ = trimesh.sample.sample_surface(mesh, count, seed=0)
        points.append(samples[(samples[:, 2] >= low) & (samples[:, 2] < high)][:, :2])
    return cKDTree(np.concatenate(points))


def _clear(tree, outline: np.ndarray, xy: np.ndarray, heading: np.ndarray, clearance: float) -> np.ndarray:
    """(N,) whether an outline (K, 2) (pelvis at the origin, heading 0) keeps ``clearance`` from the tree."""
    rotation = heading_rotation(heading)[:, :2, :2]
    points = np.einsum("nij,kj->nki", rotation, outline) + xy[:, None]
    distance, _ = tree.query(points.reshape(-1, 2), distance_upper_bound=clearance)
    return distance.reshape(len(xy), len(outline)).min(axis=1, initial=np.inf) >= clearance


@dataclass(frozen=True)
class _Checks:
    """What :func:`_evaluate` needs at one displacement: the object's and table's footprints."""

    body_tree: object  # footprint the body outline must clear
    feet_tree: object  # footprint (below 0.3 m) the feet must clear
    displacement: float


def _evaluate(
    obj: RigidObject,
    hands: tuple[str, ...],
    xy: np.ndarray,
    heading: np.ndarray,
    checks: _Checks,
    rest_joints: np.ndarray,
    outline: np.ndarray,
    clearance: float,
    pelvis_height: float,
    config: ScenarioConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Feasibility (N,) and comfort cost (N,) of states (pelvis xy (N, 2), heading (N,)) at one displacement.

    Every holding shoulder within ``reach_fraction_min`` … ``reach_fraction_max`` of its arm of its
    grasp point, the grasp within ``max_reach_angle_deg`` of the heading, for a push the shoulder 5 cm
    behind the pushed face; the outline ``clearance`` from ``checks.body_tree``. Cost: the mean over the
    hands of (distance / arm − ``reach_preferred``)².
    """
    rotation = heading_rotation(heading)
    forward = np.stack([np.sin(heading), -np.cos(heading)], axis=1)
    feasible = np.ones(len(xy), bool)
    cost = np.zeros(len(xy))
    for hand in hands:
        shoulder = rest_joints[JOINT_INDEX[f"{hand}_shoulder"]]
        arm = float(np.linalg.norm(rest_joints[JOINT_INDEX[f"{hand}_middle1"]] - shoulder))
        rel = rotation @ shoulder
        shoulders = np.concatenate([xy + rel[:, :2], pelvis_height + rel[:, 2:]], axis=1)
        grasp, normal = (a[0] for a in obj.grasp_at(hand, checks.displacement))
        offset = grasp - shoulders
        distance = np.linalg.norm(offset, axis=1)
        horizontal = offset[:, :2] / np.maximum(np.linalg.norm(offset[:, :2], axis=1, keepdims=True), 1e-9)
        angle = np.degrees(np.arccos(np.clip((horizontal * forward).sum(1), -1.0, 1.0)))
        feasible &= (distance <= config.reach_fraction_max * arm) & (
            distance >= config.reach_fraction_min * arm
        )
        feasible &= angle <= config.max_reach_angle_deg
        if obj.action == "push":
            feasible &= -offset @ normal > 0.05  # the shoulder behind the pushed face
        cost += (distance / arm - config.reach_preferred) ** 2
    check = np.flatnonzero(feasible)  # the KD-tree query, the costly test, only where still needed
    feasible[check] = _clear(checks.body_tree, outline, xy[check], heading[check], clearance)
    return feasible, cost / len(hands)


def _left_steps_first(way_left: np.ndarray, way_right: np.ndarray) -> np.ndarray:
    """Whether the left foot steps first: its way is longer by more than 1 cm (ties: left; as synth-hoi)."""
    return way_left >= way_right - 0.01


def _step_fraction(time: float | np.ndarray, window: tuple[float, float]) -> np.ndarray:
    """How far a step over ``window`` (fractions of the push's duration) has come at ``time``, eased."""
    return _ease((np.asarray(time, dtype=np.float64) - window[0]) / (window[1] - window[0]))


def _feet_clear(
    state_xy: np.ndarray,
    state_heading: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    fractions: tuple[float, float],
    rest_joints: np.ndarray,
    outlines,
    tree,
    config: ScenarioConfig,
) -> np.ndarray:
    """(M,) whether both feet keep ``foot_clearance_m`` from ``tree`` with the walk a → b part-way.

    ``fractions`` = how far the first and the second stepping foot have come (the first is the one with
    the longer way); a walk shorter than ``min_step_m`` without a 10° turn takes no steps (as synth-hoi's
    :func:`~arthoi_bench.datasets.synth_hoi.motion.foot_targets`). A foot's outline (with its lower leg)
    is placed with the pelvis at its own fraction of the walk.
    """
    rows = [[JOINT_INDEX[f"{side}_{name}"] for name in ("ankle", "foot")] for side in HANDS]
    rotation_a = heading_rotation(state_heading[a])[:, :2, :2]
    rotation_b = heading_rotation(state_heading[b])[:, :2, :2]
    way = np.stack(
        [
            np.linalg.norm(
                np.einsum("mij,kj->mki", rotation_b, rest_joints[r, :2]) + state_xy[b, None]
                - np.einsum("mij,kj->mki", rotation_a, rest_joints[r, :2]) - state_xy[a, None],
                axis=2,
            ).max(axis=1)
            for r in rows
        ],
        axis=1,
    )  # fmt: skip
    walk = np.linalg.norm(state_xy[b] - state_xy[a], axis=1)
    steps = (walk >= config.min_step_m) | (np.abs(state_heading[b] - state_heading[a]) >= np.deg2rad(10.0))
    left_first = _left_steps_first(way[:, 0], way[:, 1])
    clear = np.ones(len(a), bool)
    for foot, leads in ((0, left_first), (1, ~left_first)):
        s = np.where(steps, np.where(leads, fractions[0], fractions[1]), 0.0)
        heading = (1 - s) * state_heading[a] + s * state_heading[b]
        xy = (1 - s)[:, None] * state_xy[a] + s[:, None] * state_xy[b]
        clear &= _clear(tree, outlines.feet[foot], xy, heading, config.foot_clearance_m)
    return clear


def push_foot_targets(
    plan: Plan,
    timeline: Timeline,
    rest_joints: np.ndarray,
    config: ScenarioConfig,
    rigid: RigidScenarioConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Targets of synth-hoi's ``FOOT_TARGETS`` per frame and whether each is planted, for a push.

    synth-hoi's :func:`~arthoi_bench.datasets.synth_hoi.motion.foot_targets` with the step windows of
    ``push_step_windows`` (so the first foot does not run ahead of the pushed object): each foot eases
    from its old to its new placement (heading and position), lifted ``step_height_m`` · sin²(π s).

    Returns:
        targets (T, 4, 3) world metres, planted (T, 4) bool.
    """
    from arthoi_bench.datasets.synth_hoi.motion import FOOT_TARGETS

    indices = [JOINT_INDEX[name] for name in FOOT_TARGETS]
    rel = rest_joints[indices]  # (4, 3) relative to the pelvis, heading 0
    place = lambda stance: (heading_rotation(stance.heading) @ rel.T).T + stance.pelvis  # noqa: E731
    old, new = place(plan.start), place(plan.end)
    targets = np.broadcast_to(old, (timeline.n_frames, 4, 3)).copy()
    planted = np.ones((timeline.n_frames, 4), bool)
    walk = np.linalg.norm(plan.end.pelvis[:2] - plan.start.pelvis[:2])
    if walk < config.min_step_m and abs(plan.end.heading - plan.start.heading) < np.deg2rad(10.0):
        return targets, planted
    feet = [(0, 1), (2, 3)]  # (ankle, toe base) rows of the left and right foot
    way = [np.linalg.norm(new[list(rows), :2] - old[list(rows), :2], axis=1).max() for rows in feet]
    order = [0, 1] if _left_steps_first(np.array(way[0]), np.array(way[1])) else [1, 0]
    n_move = timeline.move_end - timeline.move_start
    for foot, window in zip(order, rigid.push_step_windows, strict=True):
        begin = timeline.move_start + int(round(window[0] * n_move))
        end = min(timeline.move_start + int(round(window[1] * n_move)), timeline.release)
        rows = list(feet[foot])
        frames = np.arange(begin, end)
        s_lin = (frames - begin + 1) / (end - begin)
        s = _ease(s_lin)
        heading = (1 - s) * plan.start.heading + s * plan.end.heading
        ankle = (1 - s[:, None]) * old[rows[0]] + s[:, None] * new[rows[0]]
        ankle[:, 2] += config.step_height_m * np.sin(np.pi * s_lin) ** 2
        toe_offset = heading_rotation(heading) @ (rel[rows[1]] - rel[rows[0]])
        targets[frames, rows[0]] = ankle
        targets[frames, rows[1]] = ankle + toe_offset
        planted[frames[:-1], rows[0]] = planted[frames[:-1], rows[1]] = False
        targets[end:, rows[0]], targets[end:, rows[1]] = new[rows[0]], new[rows[1]]
    return targets, planted


def plan_stance(
    obj: RigidObject,
    travel: float,
    rest_joints: np.ndarray,
    idle_vertices: np.ndarray,
    foot_vertices: tuple[np.ndarray, np.ndarray],
    pelvis_height: float,
    rng: np.random.Generator,
    scenario: ScenarioConfig,
    rigid: RigidScenarioConfig,
) -> tuple[Plan, tuple[str, ...]]:
    """Search the stances (and, for a one-handed object, the hand) for moving ``obj`` (module docstring).

    As synth-hoi's :func:`~arthoi_bench.datasets.synth_hoi.motion.plan_stances`, for one or two hands: a
    push has a start stance (at the object's start) and an end stance (at its end), the body moving
    linearly between them with the push; every state on the way is checked at ``plan_samples``
    displacements, the feet where :func:`push_foot_targets` puts them at that moment. A lift has one
    stance, checked at every displacement.

    Args:
        obj: the object.
        travel: the push distance or lift height, metres.
        rest_joints: (N_BONE_JOINTS, 3) idle-pose joints, pelvis at the origin, heading 0.
        idle_vertices: (V, 3) idle body, same frame.
        foot_vertices: vertex indices of the left and the right foot.
        pelvis_height: idle pelvis height above the floor, metres.
        rng: picks among the best plans.
        scenario: synth-hoi's constants (reach limits, clearances, travel cost).
        rigid: the rigid scenarios' constants.

    Returns:
        The plan (``plan.hand`` is a holding hand, later replaced by the primary one) and the holding hands.

    Raises:
        DatasetError: no stance is feasible.
    """
    from arthoi_bench.datasets.synth_hoi.motion import idle_outlines

    push = obj.action == "push"
    headings = np.pi + np.deg2rad(
        np.arange(-rigid.heading_range_deg, rigid.heading_range_deg + 1e-9, rigid.heading_step_deg)
    )
    centre = np.mean([g.point for g in obj.grasps.values()], axis=0)
    step = rigid.grid_step_m
    reach_y = travel * obj.axis[1] if push else 0.0  # end stances stand further along a push
    xs = centre[0] + np.arange(-rigid.lateral_range_m, rigid.lateral_range_m + 1e-9, step)
    ys = centre[1] - np.arange(rigid.distance_range_m[0] - reach_y, rigid.distance_range_m[1] + 1e-9, step)
    grid = np.stack(np.meshgrid(headings, xs, ys, indexing="ij"), -1).reshape(-1, 3)
    state_heading, state_xy = grid[:, 0], grid[:, 1:]
    outlines = idle_outlines(idle_vertices, foot_vertices)
    statics = [] if obj.support is None else [obj.support]
    # The body above ``band`` must clear what of the object (and table) is above it; below it, the feet
    # and lower legs (synth-hoi's foot outlines) must clear what stands on the floor.
    if push:
        band, clearance = FOOT_BAND_M, scenario.clearance_m
    else:  # the body above the table top − 0.1 m clears the table top and the box
        band, clearance = float(obj.mesh.bounds[0, 2]) - 0.1, rigid.support_clearance_m
    outline = body_outline(idle_vertices[idle_vertices[:, 2] + pelvis_height > band])
    checks = []
    for q in np.linspace(0.0, travel, rigid.plan_samples):
        moved = obj.posed_mesh(float(q))
        checks.append(
            _Checks(
                _footprint_tree([moved, *statics], band - 0.05, np.inf),
                _footprint_tree([moved, *statics], -np.inf, FOOT_BAND_M),
                float(q),
            )
        )
    hand_sets = [HANDS] if obj.two_handed else [("left",), ("right",)]
    plans: list[tuple[float, int, int, int]] = []
    for set_index, hands in enumerate(hand_sets):
        args = (rest_joints, outline, clearance, pelvis_height, scenario)
        if push:
            ok_start, cost_start = _evaluate(obj, hands, state_xy, state_heading, checks[0], *args)
            ok_end, cost_end = _evaluate(obj, hands, state_xy, state_heading, checks[-1], *args)
            starts = np.flatnonzero(ok_start)[np.argsort(cost_start[ok_start], kind="stable")][:100]
            ends = np.flatnonzero(ok_end)[np.argsort(cost_end[ok_end], kind="stable")][:100]
            a, b = (x.ravel() for x in np.meshgrid(starts, ends, indexing="ij"))
            walk = np.linalg.norm(state_xy[b] - state_xy[a], axis=1)
            keep = walk <= scenario.max_travel_m
            a, b, walk = a[keep], b[keep], walk[keep]
            if len(a) == 0:
                continue
            feasible, cost = np.ones(len(a), bool), cost_start[a] + cost_end[b]
            for i, f in ((0, 0.0), (len(checks) - 1, 1.0)):  # the feet at the start and end stances
                feasible &= _feet_clear(
                    state_xy,
                    state_heading,
                    a,
                    b,
                    (f, f),
                    rest_joints,
                    outlines,
                    checks[i].feet_tree,
                    scenario,
                )
            for i in range(1, len(checks) - 1):
                f = checks[i].displacement / travel
                xy = (1 - f) * state_xy[a] + f * state_xy[b]
                heading = (1 - f) * state_heading[a] + f * state_heading[b]
                ok, c = _evaluate(obj, hands, xy, heading, checks[i], *args)
                time = np.arccos(np.clip(1.0 - 2.0 * f, -1.0, 1.0)) / np.pi  # f = ease(time)
                fractions = tuple(float(_step_fraction(time, w)) for w in rigid.push_step_windows)
                feasible &= ok & _feet_clear(
                    state_xy, state_heading, a, b, fractions, rest_joints, outlines, checks[i].feet_tree,
                    scenario,
                )  # fmt: skip
                cost += c
            cost = cost / len(checks) + scenario.travel_cost_per_m * walk
            cost += 0.01 * np.abs(state_heading[b] - state_heading[a])
        else:
            a = b = np.arange(len(grid))
            feasible, cost = np.ones(len(grid), bool), np.zeros(len(grid))
            for check in checks:
                ok, c = _evaluate(obj, hands, state_xy, state_heading, check, *args)
                feasible &= ok
                cost += c
            feasible &= _feet_clear(
                state_xy,
                state_heading,
                a,
                b,
                (0.0, 0.0),
                rest_joints,
                outlines,
                checks[0].feet_tree,
                scenario,
            )
            cost = cost / len(checks) + 0.01 * np.abs(state_heading - np.pi)
        plans += [(float(cost[k]), set_index, int(a[k]), int(b[k])) for k in np.flatnonzero(feasible)]
    if not plans:
        raise DatasetError(f"synth-rigid: no feasible stance for the {obj.kind}")
    plans.sort()
    _, set_index, a, b = plans[int(rng.integers(min(5, len(plans))))]
    hands = hand_sets[set_index]
    start = Stance(np.array([*state_xy[a], pelvis_height]), float(state_heading[a]))
    end = Stance(np.array([*state_xy[b], pelvis_height]), float(state_heading[b]))
    return Plan(start=start, end=end, hand=hands[0], final_opening=float(travel)), hands


def _curve(points: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], s: np.ndarray) -> np.ndarray:
    """Cubic Bézier curve through four control points at parameters ``s`` (N,) → (N, 3)."""
    p0, p1, p2, p3 = points
    s = s[:, None]
    return (1 - s) ** 3 * p0 + 3 * s * (1 - s) ** 2 * p1 + 3 * s**2 * (1 - s) * p2 + s**3 * p3


def hand_targets(
    obj: RigidObject,
    hand: str,
    timeline: Timeline,
    shoulders: np.ndarray,
    idle_middle1: tuple[np.ndarray, np.ndarray],
    idle_wrist: tuple[np.ndarray, np.ndarray],
    hand_length: float,
    config: ScenarioConfig,
    min_control_z: float | None = None,
    wrist_rise: float | None = None,
) -> dict[str, np.ndarray]:
    """Per-frame targets of one holding hand (synth-hoi's flat hand; NaN where none).

    While holding: the middle-finger base ``palm_offset_m`` in front of the grasp point, the wrist a hand
    length further along :func:`hand_direction`, the index and little-finger bases on the palm plane
    (weights fading in over the last ``palm_ramp_frames`` of the reach and out over the release). Reach
    and release follow cubic Bézier curves whose inner control points are the idle hand and the point
    ``approach_distance_m`` in front of the grasp, both raised to ``min_control_z`` when given (a
    quadratic-like curve through the approach point otherwise). ``wrist_rise`` scales the vertical part
    of the grasp-to-shoulder direction before it is projected onto the surface (None: 1, synth-hoi's).

    Returns:
        ``middle1``, ``wrist``, ``palm_point``, ``palm_normal`` (T, 3); ``palm_weight`` (T,);
        ``grasp_points``, ``grasp_normals`` (T, 3).
    """
    n_frames = timeline.n_frames
    grasps, normals = obj.grasp_at(hand, timeline.openings)
    towards = np.array(shoulders, dtype=np.float64)
    if wrist_rise is not None:
        towards[:, 2] = grasps[:, 2] + wrist_rise * (towards[:, 2] - grasps[:, 2])
    along = hand_direction(normals, grasps, towards)
    middle1 = np.full((n_frames, 3), np.nan)
    wrist = np.full((n_frames, 3), np.nan)
    held = slice(timeline.grasp, timeline.release)
    palm = grasps + config.palm_offset_m * normals
    middle1[held] = palm[held]
    wrist[held] = palm[held] + hand_length * along[held]

    def raised(point: np.ndarray) -> np.ndarray:
        out = np.array(point, dtype=np.float64)
        if min_control_z is not None:
            out[2] = max(out[2], min_control_z)
        return out

    reach = np.arange(timeline.reach_start, timeline.grasp)
    s = _ease((reach - timeline.reach_start + 1) / (timeline.grasp - timeline.reach_start))
    g = timeline.grasp
    for targets, (idle, _) in ((middle1, idle_middle1), (wrist, idle_wrist)):
        end = targets[g]
        approach = raised(end + config.approach_distance_m * normals[g])
        targets[reach] = _curve((idle, raised(idle), approach, end), s)
    back = np.arange(timeline.release, timeline.idle_again)
    s = _ease((back - timeline.release + 1) / (timeline.idle_again - timeline.release))
    last = timeline.release - 1
    for targets, (_, idle) in ((middle1, idle_middle1), (wrist, idle_wrist)):
        start = targets[last]
        leave = raised(start + config.approach_distance_m * normals[last])
        targets[back] = _curve((start, leave, raised(idle), idle), s)
    t = np.arange(n_frames)
    ramp = config.palm_ramp_frames
    weight = np.clip(
        np.minimum((t - timeline.grasp + ramp + 1) / (ramp + 1), (timeline.release + ramp - t) / (ramp + 1)),
        0,
        1,
    )
    return {
        "middle1": middle1, "wrist": wrist, "palm_point": palm, "palm_normal": normals,
        "palm_weight": _ease(weight), "grasp_points": grasps, "grasp_normals": normals,
    }  # fmt: skip


def pelvis_path(
    plan: Plan,
    timeline: Timeline,
    lean_points: np.ndarray,
    feet: np.ndarray,
    rest_joints: np.ndarray,
    rng: np.random.Generator,
    config: ScenarioConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Pelvis positions (T, 3) and headings (T,): synth-hoi's walk, lean, crouch and far-foot lowering.

    The lean goes towards ``lean_points`` (T, 3) (the holding hands' grasp points at each frame), so it
    follows a pushed object.
    """
    from scipy.ndimage import gaussian_filter1d

    pelvis, heading = body_path(plan, timeline)
    lean, crouch = rng.uniform(*config.lean_m), rng.uniform(*config.crouch_m)
    t = np.arange(timeline.n_frames)
    hold = _ease((t - timeline.reach_start) / (timeline.grasp - timeline.reach_start)) - _ease(
        (t - timeline.release) / (timeline.idle_again - timeline.release)
    )
    towards = lean_points[:, :2] - pelvis[:, :2]
    towards /= np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-9)
    pelvis[:, :2] += lean * hold[:, None] * towards
    pelvis[:, 2] -= crouch * hold
    indices = [JOINT_INDEX[name] for name in ("left_ankle", "right_ankle")]
    rel = rest_joints[indices]
    under = np.einsum("tij,kj->tki", heading_rotation(heading), rel) + pelvis[:, None]
    reach = np.linalg.norm(feet[:, [0, 2], :2] - under[..., :2], axis=2)
    height = -rel[:, 2].mean()
    drop = np.sqrt(height**2 + reach.max(axis=1) ** 2) - height
    pelvis[:, 2] -= gaussian_filter1d(drop, 2.0, mode="nearest")
    return pelvis, heading


def solve_rigid_motion(
    obj: RigidObject,
    skeleton: AnnySkeleton,
    phenotype: np.ndarray,
    pelvis_height: float,
    idle_vertices: np.ndarray,
    foot_vertices: tuple[np.ndarray, np.ndarray],
    n_frames: int,
    rng: np.random.Generator,
    scenario: ScenarioConfig = _SCENARIO,
    rigid: RigidScenarioConfig = RigidScenarioConfig(),
) -> RigidMotion:
    """Draw the push or lift and solve the body motion by synth-hoi's IK.

    Args:
        obj: the object.
        skeleton: the skeleton of ``phenotype``.
        phenotype: (6,) Anny phenotype.
        pelvis_height: pelvis height that puts the idle soles on the floor, metres.
        idle_vertices: (V, 3) idle body, pelvis at the origin, heading 0.
        foot_vertices: vertex indices of the left and right foot.
        n_frames: intended number of frames (the timeline may grow it).
        rng: randomness source (drawn in a fixed order).
        scenario: synth-hoi's constants.
        rigid: the rigid scenarios' constants.
    """
    import torch

    push = obj.action == "push"
    travel = float(rng.uniform(*(rigid.push_distance_m if push else rigid.lift_height_m)))
    zero = torch.zeros(1, 3, dtype=torch.float64)
    with torch.no_grad():
        rest = skeleton.joints(zero, zero, torch.zeros(1, len(POSE_JOINTS), 3, dtype=torch.float64))[
            0
        ].numpy()
        idle = idle_pose(scenario, rest)
        rest_joints = skeleton.joints(zero, zero, torch.as_tensor(idle)[None])[0].numpy()
    for attempt in range(4):  # as synth-hoi: a shorter push or lift when no stance reaches it
        try:
            plan, hands = plan_stance(
                obj, travel, rest_joints, idle_vertices, foot_vertices, pelvis_height, rng, scenario, rigid
            )
            break
        except DatasetError:
            if attempt == 3:
                raise
            travel *= 0.85
    if push:
        timeline = draw_timeline(n_frames, travel, rng, scenario)
        phases = _phases(timeline)
    else:
        timeline, phases = draw_lift_timeline(n_frames, travel, rng, scenario, rigid)
    primary = hands[int(rng.integers(len(hands)))]
    plan = Plan(start=plan.start, end=plan.end, hand=primary, final_opening=plan.final_opening)
    n_frames = timeline.n_frames
    idle_path, heading_path = body_path(plan, timeline)
    rotations = heading_rotation(heading_path)
    at = lambda stance, joint: heading_rotation(stance.heading) @ rest_joints[joint] + stance.pelvis  # noqa: E731
    min_z = None
    if obj.support is not None:
        min_z = float(obj.support.bounds[1, 2]) + rigid.hand_over_support_m
    targets = {}
    for hand in hands:
        j_mid, j_wrist, j_shoulder = (
            JOINT_INDEX[f"{hand}_{name}"] for name in ("middle1", "wrist", "shoulder")
        )
        shoulders = np.einsum("tij,j->ti", rotations, rest_joints[j_shoulder]) + idle_path
        targets[hand] = hand_targets(
            obj, hand, timeline, shoulders,
            (at(plan.start, j_mid), at(plan.end, j_mid)), (at(plan.start, j_wrist), at(plan.end, j_wrist)),
            float(np.linalg.norm(rest_joints[j_mid] - rest_joints[j_wrist])), scenario, min_z,
            None if push else rigid.side_grasp_wrist_rise,
        )  # fmt: skip
    if push:
        feet, planted = push_foot_targets(plan, timeline, rest_joints, scenario, rigid)
    else:
        feet, planted = foot_targets(plan, timeline, rest_joints, scenario)
    lean_points = np.mean([targets[h]["grasp_points"] for h in hands], axis=0)
    transl, heading = pelvis_path(plan, timeline, lean_points, feet, rest_joints, rng, scenario)
    orient = np.zeros((n_frames, 3))
    orient[:, 2] = heading

    free_hands = [h for h in HANDS if h not in hands]
    arm_slots = {h: [slot(f"{h}_{j}") for j in ("collar", "shoulder", "elbow", "wrist")] for h in hands}
    other_arm = [slot(f"{h}_{j}") for h in free_hands for j in ("shoulder", "elbow")]
    spine = [slot(j) for j in ("spine1", "spine2", "spine3")]
    free = [s for h in hands for s in arm_slots[h]] + spine + other_arm
    slot_weights = np.full(len(POSE_JOINTS), 1e-3)
    for h in hands:
        slot_weights[arm_slots[h]] = [3e-3, 1e-4, 1e-4, 3e-4]
    slot_weights[other_arm] = 1e-3
    slot_weights[spine] = 3e-3

    start = time.perf_counter()
    pose = np.tile(idle, (n_frames, 1, 1))
    for leg, rows in (("left", (0, 1)), ("right", (2, 3))):
        leg_rotations, _ = leg_ik(rest_joints, transl, orient, leg, feet[:, rows[0]], feet[:, rows[1]])
        for k, joint in enumerate(("hip", "knee", "ankle")):
            pose[:, slot(f"{leg}_{joint}")] = leg_rotations[:, k]
    joint_rows, columns, weight_columns, normal_columns = [], [], [], []
    for hand in hands:
        side = "L" if hand == "left" else "R"
        h = targets[hand]
        joint_rows += [JOINT_INDEX[f"{hand}_middle1"], JOINT_INDEX[f"{hand}_wrist"]]
        joint_rows += [skeleton.extra_index[f"finger{k}-1.{side}"] for k in (2, 5)]
        columns += [h["middle1"], h["wrist"], h["palm_point"], h["palm_point"]]
        held = np.isfinite(h["middle1"][:, 0]) * 1.0
        weight_columns += [held, held, h["palm_weight"], h["palm_weight"]]
        normal_columns += [np.zeros((n_frames, 3))] * 2 + [h["palm_normal"]] * 2
    for hand in free_hands:  # a free hand hangs where the idle pose puts it under the pelvis
        j_other = JOINT_INDEX[f"{hand}_wrist"]
        joint_rows.append(j_other)
        columns.append(np.einsum("tij,j->ti", heading_rotation(heading), rest_joints[j_other]) + transl)
        weight_columns.append(np.full(n_frames, scenario.other_hand_weight))
        normal_columns.append(np.zeros((n_frames, 3)))
    joint_rows = np.array(joint_rows)
    points = np.stack(columns, axis=1)
    weights = np.stack(weight_columns, axis=1)
    normals = np.stack(normal_columns, axis=1)
    sequence = SequenceTargets(
        joints=joint_rows, points=np.nan_to_num(points), weights=weights, normals=normals
    )
    is_plane = np.abs(normals).sum(axis=2) > 0
    active = slice(timeline.reach_start, timeline.idle_again)
    pose = solve_sequence(
        skeleton, transl, orient, pose, sequence, is_plane, free, idle, slot_weights, active, scenario.ik
    )
    return RigidMotion(
        transl=transl, global_orient=orient, pose=pose, phenotype=np.asarray(phenotype, np.float64),
        plan=plan,
        timeline=timeline, phases=phases, hands=tuple(hands), primary=primary,
        targets={h: {k: targets[h][k] for k in ("middle1", "wrist", "grasp_points", "grasp_normals")}
                 for h in hands},
        foot_targets=feet, foot_planted=planted, ik_seconds=time.perf_counter() - start,
    )  # fmt: skip
