"""Articulated objects for synth-hoi: synth-artic assets at human scale, with a grasp point per object.

A human opens single-moving-part assets of synth-artic (the procedural cabinet, fridge, drawer chest and
microwave, the Gymnasium-Robotics kitchen microwave, the Meta-World drawer) and a procedural room door
built here. Low objects stand on a **stand** (a plain box merged into the static base, so it belongs to
the object and its mask) that lifts their handle to a comfortable height.

**Grasp point** (where the hand holds the moving part, documented in docs/datasets.md): the asset's own
handle point (the front of a procedural handle bar, the MJCF handle site or geom centre), pushed along
the part's outward normal onto the outermost surface of the moving part there: a ray cast from 0.5 m in
front of the handle point back along the normal hits the part's mesh, and the first hit is the grasp
point. For a procedural bar it is the bar's front face; for an MJCF site inside the handle geometry it is
the handle's surface. The **grasp normal** is the part's outward normal in the closed state (the asset's
``front``, -y); both move with the part (:meth:`HOIObject.grasp_at`).

Frames: world, z-up, metres; the object's front faces -y and it stands on the floor z = 0.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import trimesh

from arthoi_bench.api.errors import DatasetError
from arthoi_bench.datasets.synth_artic.assets import (
    ArticulatedAsset,
    AssetPart,
    grid_box,
    load_asset,
    place_asset,
)

#: Assets a human opens in synth-hoi (one moving part each).
HOI_ASSETS: tuple[str, ...] = (
    "proc-door",
    "proc-fridge",
    "proc-cabinet",
    "proc-drawer",
    "proc-microwave",
    "kitchen-microwave",
    "metaworld-drawer",
)
#: A stand lifts the grasp point of an object to this height below the person's shoulders, metres…
STAND_BELOW_SHOULDER_M = (0.30, 0.42)
#: … when the grasp point is lower than that by more than this, metres.
STAND_TOLERANCE_M = 0.10
#: Categories that stand on the floor whatever the person's height (no stand).
FLOOR_STANDING: tuple[str, ...] = ("door", "fridge")
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class HOIObject:
    """An articulated asset prepared for a human: one moving part (index 1) and its grasp point.

    Attributes:
        asset: the asset in the normalised pose (front -y, on the floor; the stand merged into part 0).
        grasp_point: (3,) world, metres: where the hand holds the moving part, closed state.
        grasp_normal: (3,) unit outward normal of the moving part at the grasp point, closed state.
        stand_height: height of the stand under the object, metres (0 without a stand).
    """

    asset: ArticulatedAsset
    grasp_point: np.ndarray
    grasp_normal: np.ndarray
    stand_height: float

    @property
    def part(self) -> AssetPart:
        """The moving part."""
        return self.asset.parts[1]

    def grasp_at(self, opening: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Grasp point and normal at one or more openings.

        Args:
            opening: scalar or (N,) radians (revolute) or metres (prismatic) from closed.

        Returns:
            points (N, 3) and unit normals (N, 3), world (N = 1 for a scalar).
        """
        openings = np.atleast_1d(np.asarray(opening, dtype=np.float64))
        points, normals = np.empty((len(openings), 3)), np.empty((len(openings), 3))
        for i, value in enumerate(openings):
            closed2open = self.asset.part_transform(1, float(value))
            points[i] = closed2open[:3, :3] @ self.grasp_point + closed2open[:3, 3]
            normals[i] = closed2open[:3, :3] @ self.grasp_normal
        return points, normals


def _procedural_door(rng: np.random.Generator) -> ArticulatedAsset:
    """A room door in its frame: leaf 0.75-0.90 × 1.95-2.05 m, lever handle at 0.95-1.05 m, opens to -y.

    The frame (two jambs and a header, 8 cm wide, 12 cm deep) is the static base; the leaf (3.5-4.5 cm
    thick, 1 cm above the floor) swings about its hinge edge towards -y (a "pull" door), hinged on a
    random side. The lever is a 12 cm bar 6 cm in front of the leaf on a 2 cm post, 7 cm from the free edge.
    """
    width, height = rng.uniform(0.75, 0.90), rng.uniform(1.95, 2.05)
    thick = rng.uniform(0.035, 0.045)
    jamb, depth, gap = 0.08, 0.12, 0.004
    paint = np.clip(np.array([0.88, 0.87, 0.84]) + rng.uniform(-0.08, 0.04, 3), 0, 1)
    woods = [(0.55, 0.38, 0.24), (0.72, 0.56, 0.38), (0.40, 0.27, 0.18), (0.62, 0.64, 0.66)]
    leaf_color = np.clip(np.array(woods[int(rng.integers(len(woods)))]) + rng.uniform(-0.05, 0.05), 0, 1)
    metal = np.clip(np.array([0.70, 0.70, 0.72]) + rng.uniform(-0.1, 0.1), 0, 1)
    hinge_on_left = bool(rng.random() < 0.5)
    handle_z = rng.uniform(0.95, 1.05)
    x0, x1 = -width / 2.0, width / 2.0
    frame = [
        grid_box([jamb, depth, height + jamb], [x0 - gap - jamb / 2, 0.0, (height + jamb) / 2], paint),
        grid_box([jamb, depth, height + jamb], [x1 + gap + jamb / 2, 0.0, (height + jamb) / 2], paint),
        grid_box([width + 2 * gap, depth, jamb], [0.0, 0.0, height + gap + jamb / 2], paint),
    ]
    # The leaf sits in the frame, its outer face flush with the frame's front (y = -depth / 2).
    y_front, y_back = -depth / 2, -depth / 2 + thick
    leaf = [
        grid_box([width, thick, height - 0.01], [0.0, (y_front + y_back) / 2, 0.01 + height / 2], leaf_color)
    ]
    lever_x = x1 - 0.07 if hinge_on_left else x0 + 0.07
    inward = -1.0 if hinge_on_left else 1.0  # the lever points from its post towards the hinge
    leaf.append(grid_box([0.02, 0.06, 0.02], [lever_x, y_front - 0.03, handle_z], metal))
    leaf.append(grid_box([0.12, 0.02, 0.02], [lever_x + inward * 0.05, y_front - 0.07, handle_z], metal))
    handle = np.array([lever_x + inward * 0.05, y_front - 0.08, handle_z])
    # Hinge on the leaf's front edge: a rotation about -z (left hinge) swings the leaf towards -y.
    pivot = np.array([x0 if hinge_on_left else x1, y_front, height / 2])
    axis = -_Z if hinge_on_left else _Z.copy()
    base = AssetPart("frame", trimesh.util.concatenate(frame), "fixed", np.zeros(3), np.zeros(3), 0.0, paint)
    door = AssetPart("door", trimesh.util.concatenate(leaf), "revolute", axis, pivot, 1.7, leaf_color)
    asset = ArticulatedAsset(
        name="proc-door",
        category="door",
        parts=(base, door),
        front=np.array([0.0, -1.0, 0.0]),
        source="procedural (synth-hoi)",
        handle_points=handle[None],
    )
    return place_asset(asset)


def _on_stand(asset: ArticulatedAsset, height: float, color: np.ndarray) -> ArticulatedAsset:
    """The asset lifted by ``height`` metres onto a box stand (2 cm wider than its footprint) in part 0."""
    lift = np.eye(4)
    lift[2, 3] = height
    parts = []
    for index, part in enumerate(asset.parts):
        mesh = part.mesh.copy()
        mesh.apply_transform(lift)
        pivot = part.pivot + (lift[:3, 3] if index > 0 else 0.0)
        parts.append(dataclasses.replace(part, mesh=mesh, pivot=pivot))
    low, high = (
        np.concatenate([p.mesh.bounds for p in asset.parts]).min(0),
        np.concatenate([p.mesh.bounds for p in asset.parts]).max(0),
    )
    extents = [high[0] - low[0] + 0.04, high[1] - low[1] + 0.04, height]
    stand = grid_box(extents, [(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, height / 2], color)
    base = dataclasses.replace(parts[0], mesh=trimesh.util.concatenate([parts[0].mesh, stand]))
    return dataclasses.replace(
        asset, parts=(base, *parts[1:]), handle_points=asset.handle_points + lift[:3, 3]
    )


def _grasp_surface_point(part: AssetPart, handle: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The outermost surface point of ``part`` on the line through ``handle`` along ``normal``."""
    origin = handle + 0.5 * normal
    hits, _, _ = part.mesh.ray.intersects_location(origin[None], -normal[None], multiple_hits=False)
    if len(hits) == 0:  # the handle point is outside the part's silhouette along the normal
        return handle.copy()
    return np.asarray(hits[0], dtype=np.float64)


def load_hoi_object(name: str, rng: np.random.Generator, shoulder_height: float) -> HOIObject:
    """Load an asset of :data:`HOI_ASSETS`, lift it onto a stand when its grasp point is low.

    The stand puts the grasp point :data:`STAND_BELOW_SHOULDER_M` below the person's shoulders (drawn
    uniformly), when the asset's own grasp point is lower than that by more than
    :data:`STAND_TOLERANCE_M`; doors and fridges (:data:`FLOOR_STANDING`) never get one.

    Args:
        name: one of :data:`HOI_ASSETS`.
        rng: source of procedural dimensions and colours, and of the stand height and colour.
        shoulder_height: the person's shoulder height above the floor in the idle pose, metres.

    Returns:
        The prepared object.

    Raises:
        DatasetError: unknown name, or an asset with more than one moving part.
    """
    if name not in HOI_ASSETS:
        raise DatasetError(f"synth-hoi: unknown asset {name!r} (known: {', '.join(HOI_ASSETS)})")
    asset = _procedural_door(rng) if name == "proc-door" else load_asset(name, rng=rng)
    if asset.num_moving != 1:
        raise DatasetError(f"synth-hoi: asset {name!r} has {asset.num_moving} moving parts, needs one")
    normal = np.asarray(asset.front, dtype=np.float64)
    grasp = _grasp_surface_point(asset.parts[1], asset.handle_points[0], normal)
    stand_height = 0.0
    stand_color = np.clip(np.array([0.45, 0.42, 0.40]) + rng.uniform(-0.12, 0.12, 3), 0.0, 1.0)
    target = shoulder_height - rng.uniform(*STAND_BELOW_SHOULDER_M)
    if grasp[2] < target - STAND_TOLERANCE_M and asset.category not in FLOOR_STANDING:
        stand_height = float(target - grasp[2])
        asset = _on_stand(asset, stand_height, stand_color)
        grasp = grasp + np.array([0.0, 0.0, stand_height])
    return HOIObject(asset=asset, grasp_point=grasp, grasp_normal=normal, stand_height=stand_height)
