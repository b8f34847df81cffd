"""Rigid objects of synth-rigid: procedural boxes and a chair with per-hand grasp points, and a table.

Three kinds (:data:`OBJECT_KINDS`), each one rigid body that only translates (so its motion is a
prismatic joint of the whole object, docs/datasets.md, synth-rigid):

- ``push-box``: a large box (0.45–0.8 × 0.4–0.7 m, its height set from the person: the hands rest on
  its face towards the person 7 cm below the top, 0.50–0.68 arm lengths (shoulder → middle-finger
  base, 0.54–0.66 m) below the shoulders), standing on the floor; both hands push it along +y.
- ``push-chair``: a chair (seat 0.42–0.5 × 0.40–0.48 m at 0.43–0.48 m, four legs, two back posts and a
  backrest panel; the back's top 0.50–0.65 arm lengths below the shoulders + 5 cm, within
  0.82–1.20 m); the
  chair faces +y, away from the person, who pushes the back of its backrest with one hand, 5 cm below
  the top.
- ``lift-box``: a small box (0.28–0.40 × 0.22–0.32 × 0.18–0.30 m) standing near the front edge of a
  table (1–3 cm from its front edge; the table is the **support**, scene geometry, not part of the
  object); the hands hold its two side faces 3.5 cm below its top, a quarter of its depth in front of
  its centre, fingers forward and thumbs over the top, and lift it along +z. The table top is set from
  the person: the grasp points lie 0.50–0.65 arm lengths below the shoulders.

**Grasps** (:class:`Grasp`): a point on the object's surface and the surface's outward normal, per
hand, in the canonical (frame-0) pose; they move with the object. The person stands on the -y side
facing +y (heading π), so their left is -x: the left hand takes the -x grasp.

Frames: world, z-up, metres; the object's horizontal centre at x = y = 0 in the canonical pose.
Meshes are synth-artic's :func:`~arthoi_bench.datasets.synth_artic.assets.grid_box` boxes (closed,
triangles of at most 5 cm), several overlapping boxes making one object (the penetration metric takes
the union of its closed shells).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from arthoi_bench.api.errors import DatasetError
from arthoi_bench.datasets.synth_artic.assets import grid_box

#: The object kinds (``<action>-<object>``).
OBJECT_KINDS: tuple[str, ...] = ("push-box", "push-chair", "lift-box")
#: Push-box: the hands this far below the box's top, metres.
PUSH_BOX_HAND_BELOW_TOP_M = 0.07
#: Push-box: the hands this far below the person's shoulders, in arm lengths (shoulder → middle-finger base).
PUSH_BOX_BELOW_SHOULDER = (0.50, 0.68)
#: Push-chair: the hand (5 cm below the back's top) this far below the person's shoulders, in arm lengths …
CHAIR_BELOW_SHOULDER = (0.50, 0.65)
#: … with the back's top kept within these heights, metres.
CHAIR_TOP_M = (0.82, 1.20)
#: Lift-box: the grasp points this far below the person's shoulders, in arm lengths.
LIFT_BELOW_SHOULDER = (0.50, 0.65)
#: Lift-box: the grasp points this far below the box's top, metres (the thumbs then lie over the top).
LIFT_GRASP_BELOW_TOP_M = 0.035
#: Lift-box: gap between the box and the table's front edge, metres.
LIFT_EDGE_GAP_M = (0.01, 0.03)
_BOX_COLORS = [
    (0.62, 0.46, 0.30),  # cardboard
    (0.70, 0.55, 0.38),
    (0.80, 0.78, 0.72),  # white-ish
    (0.30, 0.42, 0.62),  # blue
    (0.35, 0.55, 0.35),  # green
    (0.65, 0.30, 0.25),  # red
    (0.45, 0.45, 0.48),  # grey
]
_WOODS = [(0.55, 0.38, 0.24), (0.72, 0.56, 0.38), (0.40, 0.27, 0.18), (0.30, 0.30, 0.32)]


@dataclass(frozen=True, eq=False)
class Grasp:
    """Where one hand holds the object, canonical pose.

    Attributes:
        point: (3,) on the object's surface, world metres.
        normal: (3,) unit outward normal of the surface there.
    """

    point: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True, eq=False)
class RigidObject:
    """One rigid object and how a person moves it.

    Attributes:
        kind: one of :data:`OBJECT_KINDS`.
        category: the object's noun for the prompt (``"box"``, ``"chair"``).
        action: ``"push"`` or ``"lift"``.
        mesh: the object, canonical (frame-0) pose, world metres, face colours set.
        base_color: (3,) RGB in [0, 1], the colour its texture is drawn around.
        axis: (3,) unit direction of its motion (+y for a push, +z for a lift).
        grasps: per hand (``"left"``, ``"right"``) that may hold it, its :class:`Grasp`.
        two_handed: both hands hold it (else one, chosen by the stance plan).
        support: the static surface it stands on besides the floor (the lift's table), or None.
        support_color: (3,) base colour of the support.
        parameters: the drawn dimensions, metres (provenance).
    """

    kind: str
    category: str
    action: str
    mesh: trimesh.Trimesh
    base_color: np.ndarray
    axis: np.ndarray
    grasps: dict[str, Grasp]
    two_handed: bool
    support: trimesh.Trimesh | None = None
    support_color: np.ndarray = field(default_factory=lambda: np.full(3, 0.5))
    parameters: dict[str, float] = field(default_factory=dict)

    @property
    def centroid(self) -> np.ndarray:
        """(3,) centre of the canonical mesh's bounding box, world metres."""
        return self.mesh.bounds.mean(axis=0)

    def transform(self, displacement: float) -> np.ndarray:
        """(4, 4) canonical → world at ``displacement`` metres along :attr:`axis`."""
        out = np.eye(4)
        out[:3, 3] = float(displacement) * self.axis
        return out

    def posed_mesh(self, displacement: float) -> trimesh.Trimesh:
        """A copy of the mesh moved by ``displacement`` metres along the axis."""
        mesh = self.mesh.copy()
        mesh.apply_translation(float(displacement) * self.axis)
        return mesh

    def grasp_at(self, hand: str, displacement: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grasp points (N, 3) and normals (N, 3) of ``hand`` at one or more displacements (metres)."""
        values = np.atleast_1d(np.asarray(displacement, dtype=np.float64))
        grasp = self.grasps[hand]
        points = grasp.point[None] + values[:, None] * self.axis[None]
        return points, np.broadcast_to(grasp.normal, points.shape).copy()


def _color(rng: np.random.Generator, palette: list[tuple[float, float, float]]) -> np.ndarray:
    base = np.array(palette[int(rng.integers(len(palette)))])
    return np.clip(base + rng.uniform(-0.05, 0.05, 3), 0.0, 1.0)


def _push_box(rng: np.random.Generator, shoulder_height: float, arm: float) -> RigidObject:
    width, depth = rng.uniform(0.45, 0.8), rng.uniform(0.4, 0.7)
    hands_z = shoulder_height - arm * rng.uniform(*PUSH_BOX_BELOW_SHOULDER)
    height = hands_z + PUSH_BOX_HAND_BELOW_TOP_M
    color = _color(rng, _BOX_COLORS)
    mesh = grid_box([width, depth, height], [0.0, 0.0, height / 2], color)
    spread = min(0.16, width / 2 - 0.08)  # hands a little inside the shoulders
    normal = np.array([0.0, -1.0, 0.0])
    grasps = {
        hand: Grasp(np.array([sign * spread, -depth / 2, hands_z]), normal)
        for hand, sign in (("left", -1.0), ("right", 1.0))
    }
    return RigidObject(
        kind="push-box", category="box", action="push", mesh=mesh, base_color=color,
        axis=np.array([0.0, 1.0, 0.0]), grasps=grasps, two_handed=True,
        parameters={"width": width, "depth": depth, "height": height},
    )  # fmt: skip


def _chair(rng: np.random.Generator, shoulder_height: float, arm: float) -> RigidObject:
    """A chair facing +y: seat, four legs, two back posts and a backrest panel at its -y side."""
    width, depth = rng.uniform(0.42, 0.5), rng.uniform(0.40, 0.48)
    seat_z, seat_t = rng.uniform(0.43, 0.48), rng.uniform(0.035, 0.05)
    top = float(np.clip(shoulder_height - arm * rng.uniform(*CHAIR_BELOW_SHOULDER) + 0.05, *CHAIR_TOP_M))
    leg, back_t = rng.uniform(0.035, 0.045), rng.uniform(0.025, 0.035)
    color = _color(rng, _WOODS + [(0.25, 0.35, 0.55), (0.6, 0.2, 0.2)])
    x0, x1 = -width / 2 + leg / 2, width / 2 - leg / 2
    y0, y1 = -depth / 2 + leg / 2, depth / 2 - leg / 2
    boxes = [grid_box([width, depth, seat_t], [0.0, 0.0, seat_z - seat_t / 2], color)]
    for x in (x0, x1):
        boxes.append(grid_box([leg, leg, seat_z - seat_t], [x, y1, (seat_z - seat_t) / 2], color))
        boxes.append(grid_box([leg, leg, top], [x, y0, top / 2], color))  # back leg and post in one
    panel_low = seat_z + rng.uniform(0.12, 0.2)
    boxes.append(
        grid_box([width - 2 * leg, back_t, top - panel_low], [0.0, -depth / 2 + back_t / 2,
                 (top + panel_low) / 2], color)
    )  # fmt: skip
    mesh = trimesh.util.concatenate(boxes)
    normal = np.array([0.0, -1.0, 0.0])
    grasp_z = top - 0.05
    grasps = {
        hand: Grasp(np.array([sign * 0.06, -depth / 2, grasp_z]), normal)
        for hand, sign in (("left", -1.0), ("right", 1.0))
    }
    return RigidObject(
        kind="push-chair", category="chair", action="push", mesh=mesh, base_color=color,
        axis=np.array([0.0, 1.0, 0.0]), grasps=grasps, two_handed=False,
        parameters={"width": width, "depth": depth, "seat_height": seat_z, "height": top},
    )  # fmt: skip


def _table(
    rng: np.random.Generator, top_z: float, front_y: float
) -> tuple[trimesh.Trimesh, np.ndarray, dict[str, float]]:
    """A table (top 0.8–1.0 × 0.5–0.7 m, 4 cm thick, four legs) whose front edge is at y = ``front_y``."""
    width, depth, thick, leg = rng.uniform(0.8, 1.0), rng.uniform(0.5, 0.7), 0.04, 0.05
    color = _color(rng, _WOODS)
    centre_y = front_y + depth / 2
    boxes = [grid_box([width, depth, thick], [0.0, centre_y, top_z - thick / 2], color)]
    for x in (-width / 2 + 0.05, width / 2 - 0.05):
        for y in (front_y + 0.05, front_y + depth - 0.05):
            boxes.append(grid_box([leg, leg, top_z - thick], [x, y, (top_z - thick) / 2], color))
    return trimesh.util.concatenate(boxes), color, {"table_width": width, "table_depth": depth,
                                                    "table_height": top_z}  # fmt: skip


def _lift_box(rng: np.random.Generator, shoulder_height: float, arm: float) -> RigidObject:
    width, depth, height = rng.uniform(0.28, 0.40), rng.uniform(0.22, 0.32), rng.uniform(0.18, 0.30)
    grasp_z = shoulder_height - arm * rng.uniform(*LIFT_BELOW_SHOULDER)
    bottom = grasp_z + LIFT_GRASP_BELOW_TOP_M - height
    color = _color(rng, _BOX_COLORS)
    mesh = grid_box([width, depth, height], [0.0, 0.0, bottom + height / 2], color)
    grasps = {
        hand: Grasp(np.array([sign * width / 2, -0.25 * depth, grasp_z]), np.array([sign, 0.0, 0.0]))
        for hand, sign in (("left", -1.0), ("right", 1.0))
    }
    table, table_color, table_parameters = _table(rng, bottom, -depth / 2 - rng.uniform(*LIFT_EDGE_GAP_M))
    return RigidObject(
        kind="lift-box", category="box", action="lift", mesh=mesh, base_color=color,
        axis=np.array([0.0, 0.0, 1.0]), grasps=grasps, two_handed=True, support=table,
        support_color=table_color,
        parameters={"width": width, "depth": depth, "height": height, **table_parameters},
    )  # fmt: skip


def make_rigid_object(kind: str, rng: np.random.Generator, shoulder_height: float, arm: float) -> RigidObject:
    """Draw an object of ``kind`` (module docstring) for a person of this idle shoulder height and arm.

    Args:
        kind: one of :data:`OBJECT_KINDS`.
        rng: draws the dimensions and colours.
        shoulder_height: the person's shoulder height above the floor in the idle pose, metres.
        arm: the person's arm length, shoulder → middle-finger base, metres.

    Raises:
        DatasetError: unknown kind.
    """
    if kind == "push-box":
        return _push_box(rng, shoulder_height, arm)
    if kind == "push-chair":
        return _chair(rng, shoulder_height, arm)
    if kind == "lift-box":
        return _lift_box(rng, shoulder_height, arm)
    raise DatasetError(f"synth-rigid: unknown object kind {kind!r} (known: {', '.join(OBJECT_KINDS)})")
