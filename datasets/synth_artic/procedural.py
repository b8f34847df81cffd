"""Procedural articulated assets: cabinets, fridges, drawers, microwaves, laptops, two-door cabinets.

Every asset is built from boxes (:func:`~arthoi_bench.datasets.synth_artic.assets.grid_box`, edges
<= 5 cm so that per-vertex colouring has enough samples). Carcasses are hollow, made of panels,
so an opening door or drawer reveals an interior instead of a solid block. Objects are built
directly in the normalised frame: front towards -y, standing on z = 0, x spanning the width.

All randomness comes from the ``rng`` argument, drawn in a fixed order, so the same generator state
gives the same asset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from arthoi_bench.datasets.synth_artic.assets import (
    PROCEDURAL_KINDS,
    ArticulatedAsset,
    AssetPart,
    ProceduralKind,
    grid_box,
    place_asset,
)

__all__ = ["build_procedural_asset"]

# Gaps and sizes that are not worth randomising (metres).
_GAP = 0.003  # clearance between a door or drawer front and the carcass
_HANDLE_DEPTH = 0.025  # how far a handle bar stands off its door
_HANDLE_THICK = 0.02

_Z_UP = np.array([0.0, 0.0, 1.0])


@dataclass
class _PartBuilder:
    """Boxes of one part before they are merged into a mesh."""

    name: str
    color: np.ndarray
    boxes: list[trimesh.Trimesh] = field(default_factory=list)

    def box(self, low: np.ndarray, high: np.ndarray, color: np.ndarray | None = None) -> None:
        """Add the axis-aligned box spanning corners ``low``..``high`` (world, metres)."""
        low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
        self.boxes.append(grid_box(high - low, 0.5 * (low + high), self.color if color is None else color))

    def mesh(self) -> trimesh.Trimesh:
        """All boxes concatenated (not watertight as a whole, seams merged per box)."""
        return trimesh.util.concatenate(self.boxes)


def _jitter(rng: np.random.Generator, color: tuple[float, float, float], amount: float = 0.06) -> np.ndarray:
    # Mostly a brightness change, with a little hue: independent per-channel noise would tint greys.
    shift = rng.uniform(-amount, amount) + rng.uniform(-amount / 4, amount / 4, 3)
    return np.clip(np.asarray(color) + shift, 0.0, 1.0)


def _pick(rng: np.random.Generator, palette: list[tuple[float, float, float]]) -> np.ndarray:
    return _jitter(rng, palette[int(rng.integers(len(palette)))])


_WOODS = [(0.55, 0.38, 0.24), (0.72, 0.56, 0.38), (0.40, 0.27, 0.18), (0.85, 0.80, 0.70)]
_PAINTS = [(0.92, 0.92, 0.90), (0.35, 0.45, 0.55), (0.55, 0.60, 0.50), (0.25, 0.25, 0.28)]
_METALS = [(0.70, 0.70, 0.72), (0.55, 0.56, 0.58), (0.20, 0.20, 0.22)]


def _carcass(
    part: _PartBuilder,
    width: float,
    depth: float,
    height: float,
    thick: float,
    z0: float = 0.0,
    interior: np.ndarray | None = None,
) -> None:
    """Add an open-front box of panels: bottom, top, two sides and a back.

    It spans x ∈ ±width/2, y ∈ ±depth/2 (open at -depth/2), z ∈ [z0, z0 + height] (metres);
    ``interior`` colours the back panel.
    """
    w2, d2, z1 = width / 2.0, depth / 2.0, z0 + height
    part.box([-w2, -d2, z0], [w2, d2, z0 + thick])
    part.box([-w2, -d2, z1 - thick], [w2, d2, z1])
    part.box([-w2, -d2, z0 + thick], [-w2 + thick, d2, z1 - thick])
    part.box([w2 - thick, -d2, z0 + thick], [w2, d2, z1 - thick])
    part.box([-w2 + thick, d2 - thick, z0 + thick], [w2 - thick, d2, z1 - thick], interior)


def _shelves(
    part: _PartBuilder,
    rng: np.random.Generator,
    width: float,
    depth: float,
    z_low: float,
    z_high: float,
    thick: float,
    count: int,
    color: np.ndarray,
) -> None:
    """``count`` shelves evenly spread (with jitter) between interior heights z_low and z_high."""
    w2, d2 = width / 2.0, depth / 2.0
    for k in range(count):
        z = z_low + (z_high - z_low) * (k + 1) / (count + 1) + rng.uniform(-0.02, 0.02)
        part.box([-w2 + thick, -d2 + 0.02, z - thick / 2], [w2 - thick, d2 - thick, z + thick / 2], color)


@dataclass
class _Door:
    """A hinged door part with its joint (world axis, pivot; radians) and handle point."""

    part: _PartBuilder
    axis: np.ndarray
    pivot: np.ndarray
    handle: np.ndarray
    open_range: float


def _hinged_door(
    name: str,
    color: np.ndarray,
    handle_color: np.ndarray,
    x_low: float,
    x_high: float,
    z_low: float,
    z_high: float,
    y_back: float,
    thick: float,
    hinge_on_left: bool,
    handle_z: float,
    handle_length: float,
    open_range: float,
) -> _Door:
    """Door slab x ∈ [x_low, x_high], z ∈ [z_low, z_high], its back face at y = y_back (front -y).

    The hinge line is the slab's front outer edge, so the door swings outwards without cutting
    into the carcass side. A vertical handle bar sits 4 cm from the free edge.
    """
    part = _PartBuilder(name, color)
    y_front = y_back - thick
    part.box([x_low, y_front, z_low], [x_high, y_back, z_high])
    inset = min(0.04, 0.15 * (x_high - x_low))
    bar_x = x_high - inset if hinge_on_left else x_low + inset
    bar_low = [bar_x - _HANDLE_THICK / 2, y_front - _HANDLE_DEPTH, handle_z - handle_length / 2]
    bar_high = [bar_x + _HANDLE_THICK / 2, y_front, handle_z + handle_length / 2]
    part.box(bar_low, bar_high, handle_color)
    # Leaf extends +x from a left hinge: a rotation about -z swings it towards -y (outwards), and
    # about +z for a right hinge.
    axis = -_Z_UP if hinge_on_left else _Z_UP
    pivot = np.array([x_low if hinge_on_left else x_high, y_front, 0.5 * (z_low + z_high)])
    handle = np.array([bar_x, y_front - _HANDLE_DEPTH, handle_z])
    return _Door(part, axis.copy(), pivot, handle, open_range)


def _assemble(
    kind: str,
    category: str,
    base: _PartBuilder,
    movers: list[tuple[_PartBuilder, str, np.ndarray, np.ndarray, float]],
    handles: list[np.ndarray],
) -> ArticulatedAsset:
    """Turn builders into an :class:`ArticulatedAsset` and place it (front = -y by construction)."""
    parts = [AssetPart(base.name, base.mesh(), "fixed", np.zeros(3), np.zeros(3), 0.0, base.color)]
    for builder, joint_type, axis, pivot, open_range in movers:
        parts.append(
            AssetPart(builder.name, builder.mesh(), joint_type, axis, pivot, open_range, builder.color)
        )
    asset = ArticulatedAsset(
        name=f"proc-{kind}",
        category=category,
        parts=tuple(parts),
        front=np.array([0.0, -1.0, 0.0]),
        source="procedural",
        handle_points=np.array(handles),
    )
    return place_asset(asset)


def _door_mover(door: _Door) -> tuple[_PartBuilder, str, np.ndarray, np.ndarray, float]:
    return door.part, "revolute", door.axis, door.pivot, door.open_range


def _cabinet(rng: np.random.Generator) -> ArticulatedAsset:
    width, depth, height = rng.uniform(0.40, 0.60), rng.uniform(0.35, 0.50), rng.uniform(0.65, 0.95)
    thick = rng.uniform(0.015, 0.02)
    body_color, door_color = _pick(rng, _WOODS), _pick(rng, _WOODS + _PAINTS)
    handle_color, interior = _pick(rng, _METALS), _jitter(rng, (0.85, 0.80, 0.70))
    hinge_on_left = bool(rng.random() < 0.5)
    open_range = rng.uniform(1.4, 1.9)
    base = _PartBuilder("carcass", body_color)
    _carcass(base, width, depth, height, thick, interior=interior)
    _shelves(base, rng, width, depth, thick, height - thick, thick, int(rng.integers(1, 3)), interior)
    door = _hinged_door(
        "door",
        door_color,
        handle_color,
        -width / 2 + _GAP,
        width / 2 - _GAP,
        _GAP,
        height - _GAP,
        -depth / 2 - _GAP,
        thick,
        hinge_on_left,
        height * rng.uniform(0.6, 0.8),
        rng.uniform(0.10, 0.20),
        open_range,
    )
    return _assemble("cabinet", "cabinet", base, [_door_mover(door)], [door.handle])


def _fridge(rng: np.random.Generator) -> ArticulatedAsset:
    width, depth, height = rng.uniform(0.55, 0.70), rng.uniform(0.55, 0.70), rng.uniform(1.45, 1.80)
    thick, door_thick = rng.uniform(0.03, 0.05), rng.uniform(0.04, 0.06)
    shell = _pick(rng, [(0.93, 0.93, 0.92), (0.75, 0.76, 0.78), (0.20, 0.20, 0.22)])
    handle_color, interior = _pick(rng, _METALS), _jitter(rng, (0.95, 0.95, 0.97), 0.03)
    hinge_on_left = bool(rng.random() < 0.5)
    open_range = rng.uniform(1.5, 2.0)
    plinth = rng.uniform(0.03, 0.08)  # recessed toe kick under the body
    base = _PartBuilder("body", shell)
    base.box(
        [-width / 2 + 0.03, -depth / 2 + 0.05, 0.0],
        [width / 2 - 0.03, depth / 2, plinth],
        _jitter(rng, (0.1, 0.1, 0.1)),
    )
    _carcass(base, width, depth, height - plinth, thick, z0=plinth, interior=interior)
    _shelves(
        base, rng, width, depth, plinth + thick, height - thick, 0.008, int(rng.integers(2, 5)), interior
    )
    door = _hinged_door(
        "door",
        shell,
        handle_color,
        -width / 2 + _GAP,
        width / 2 - _GAP,
        plinth + _GAP,
        height - _GAP,
        -depth / 2 - _GAP,
        door_thick,
        hinge_on_left,
        height * rng.uniform(0.55, 0.7),
        rng.uniform(0.30, 0.50),
        open_range,
    )
    return _assemble("fridge", "fridge", base, [_door_mover(door)], [door.handle])


def _microwave(rng: np.random.Generator) -> ArticulatedAsset:
    width, depth, height = rng.uniform(0.45, 0.55), rng.uniform(0.32, 0.40), rng.uniform(0.26, 0.32)
    thick, door_thick = rng.uniform(0.012, 0.018), rng.uniform(0.02, 0.03)
    body_color = _pick(rng, [(0.15, 0.15, 0.16), (0.80, 0.80, 0.82), (0.92, 0.92, 0.90)])
    window, handle_color = _jitter(rng, (0.08, 0.09, 0.10), 0.03), _pick(rng, _METALS)
    interior = _jitter(rng, (0.75, 0.75, 0.72))
    panel_width = width * rng.uniform(0.22, 0.30)  # control panel on the right, as on most ovens
    open_range = rng.uniform(1.5, 1.9)
    feet = rng.uniform(0.008, 0.015)
    base = _PartBuilder("body", body_color)
    for sx in (-1, 1):
        for sy in (-1, 1):
            cx, cy = sx * (width / 2 - 0.04), sy * (depth / 2 - 0.04)
            base.box(
                [cx - 0.015, cy - 0.015, 0.0], [cx + 0.015, cy + 0.015, feet], _jitter(rng, (0.1, 0.1, 0.1))
            )
    _carcass(base, width, depth, height, thick, z0=feet, interior=interior)
    x_div = width / 2 - panel_width
    base.box(
        [x_div - thick, -depth / 2, feet + thick], [x_div, depth / 2 - thick, feet + height - thick], interior
    )
    base.box(
        [x_div, -depth / 2, feet + thick], [width / 2 - thick, -depth / 2 + thick, feet + height - thick]
    )
    for k in range(2):  # two knobs on the control panel
        z = feet + height * (0.65 - 0.3 * k)
        x = x_div + panel_width / 2 - thick / 2
        base.box([x - 0.015, -depth / 2 - 0.012, z - 0.015], [x + 0.015, -depth / 2, z + 0.015], handle_color)
    door = _hinged_door(
        "door",
        body_color,
        handle_color,
        -width / 2 + _GAP,
        x_div - _GAP,
        feet + _GAP,
        feet + height - _GAP,
        -depth / 2 - _GAP,
        door_thick,
        True,
        feet + height / 2,
        height * 0.6,
        open_range,
    )
    # A dark window panel proud of the door face by 1 mm (avoids coplanar faces for a ray caster).
    y_front = -depth / 2 - _GAP - door_thick
    margin = 0.035
    door.part.box(
        [-width / 2 + margin, y_front - 0.001, feet + margin],
        [x_div - margin - 0.04, y_front, feet + height - margin],
        window,
    )
    return _assemble("microwave", "microwave", base, [_door_mover(door)], [door.handle])


def _two_door_cabinet(rng: np.random.Generator) -> ArticulatedAsset:
    width, depth, height = rng.uniform(0.70, 1.00), rng.uniform(0.35, 0.50), rng.uniform(0.70, 1.00)
    thick = rng.uniform(0.015, 0.02)
    body_color, door_color = _pick(rng, _WOODS), _pick(rng, _WOODS + _PAINTS)
    handle_color, interior = _pick(rng, _METALS), _jitter(rng, (0.85, 0.80, 0.70))
    open_left, open_right = rng.uniform(1.4, 1.8), rng.uniform(1.4, 1.8)
    handle_z, handle_length = height * rng.uniform(0.6, 0.8), rng.uniform(0.10, 0.20)
    base = _PartBuilder("carcass", body_color)
    _carcass(base, width, depth, height, thick, interior=interior)
    _shelves(base, rng, width, depth, thick, height - thick, thick, int(rng.integers(1, 3)), interior)
    common = dict(
        z_low=_GAP,
        z_high=height - _GAP,
        y_back=-depth / 2 - _GAP,
        thick=thick,
        handle_z=handle_z,
        handle_length=handle_length,
    )
    left = _hinged_door(
        "left_door",
        door_color,
        handle_color,
        -width / 2 + _GAP,
        -_GAP / 2,
        hinge_on_left=True,
        open_range=open_left,
        **common,
    )
    right = _hinged_door(
        "right_door",
        door_color,
        handle_color,
        _GAP / 2,
        width / 2 - _GAP,
        hinge_on_left=False,
        open_range=open_right,
        **common,
    )
    return _assemble(
        "two_door_cabinet",
        "two_door_cabinet",
        base,
        [_door_mover(left), _door_mover(right)],
        [left.handle, right.handle],
    )


def _drawer(rng: np.random.Generator) -> ArticulatedAsset:
    width, depth, height = rng.uniform(0.40, 0.60), rng.uniform(0.40, 0.55), rng.uniform(0.22, 0.40)
    thick, tray_thick = rng.uniform(0.015, 0.02), 0.012
    legs = rng.uniform(0.04, 0.12)
    body_color, front_color = _pick(rng, _WOODS), _pick(rng, _WOODS + _PAINTS)
    handle_color, interior = _pick(rng, _METALS), _jitter(rng, (0.85, 0.80, 0.70))
    base = _PartBuilder("carcass", body_color)
    for sx in (-1, 1):
        for sy in (-1, 1):
            cx, cy = sx * (width / 2 - 0.025), sy * (depth / 2 - 0.025)
            base.box([cx - 0.02, cy - 0.02, 0.0], [cx + 0.02, cy + 0.02, legs])
    _carcass(base, width, depth, height, thick, z0=legs, interior=interior)

    drawer = _PartBuilder("drawer", front_color)
    y_back_of_front = -depth / 2 - _GAP
    y_front = y_back_of_front - thick
    drawer.box(
        [-width / 2 + _GAP, y_front, legs + _GAP], [width / 2 - _GAP, y_back_of_front, legs + height - _GAP]
    )
    # Tray inside the carcass, hanging from the front panel with a clearance all round.
    clear = 0.006
    x0, x1 = -width / 2 + thick + clear, width / 2 - thick - clear
    z0, z1 = legs + thick + clear, legs + height - thick - 0.02
    tray_depth = depth - thick - 0.02
    y0, y1 = -depth / 2, -depth / 2 + tray_depth
    drawer.box([x0, y0, z0], [x1, y1, z0 + tray_thick], interior)
    drawer.box([x0, y0, z0 + tray_thick], [x0 + tray_thick, y1, z1], interior)
    drawer.box([x1 - tray_thick, y0, z0 + tray_thick], [x1, y1, z1], interior)
    drawer.box([x0 + tray_thick, y1 - tray_thick, z0 + tray_thick], [x1 - tray_thick, y1, z1], interior)
    bar_half = rng.uniform(0.05, 0.10)
    bar_z = legs + height / 2
    drawer.box(
        [-bar_half, y_front - _HANDLE_DEPTH, bar_z - _HANDLE_THICK / 2],
        [bar_half, y_front, bar_z + _HANDLE_THICK / 2],
        handle_color,
    )
    open_range = tray_depth * rng.uniform(0.6, 0.8)
    pivot = np.array([0.0, y_front, bar_z])
    handle = np.array([0.0, y_front - _HANDLE_DEPTH, bar_z])
    return _assemble(
        "drawer",
        "drawer",
        base,
        [(drawer, "prismatic", np.array([0.0, -1.0, 0.0]), pivot, open_range)],
        [handle],
    )


def _laptop(rng: np.random.Generator) -> ArticulatedAsset:
    width, depth = rng.uniform(0.30, 0.36), rng.uniform(0.20, 0.24)
    base_height, lid_thick = rng.uniform(0.014, 0.02), rng.uniform(0.005, 0.008)
    shell = _pick(rng, [(0.75, 0.76, 0.78), (0.25, 0.25, 0.27), (0.55, 0.56, 0.60)])
    dark = _jitter(rng, (0.06, 0.06, 0.07), 0.03)
    open_range = rng.uniform(1.7, 2.1)
    bumper = 0.002  # the closed lid rests on rubber bumpers, not on the keys

    base = _PartBuilder("base", shell)
    base.box([-width / 2, -depth / 2, 0.0], [width / 2, depth / 2, base_height])
    # Keyboard: a dark patch proud of the deck by 0.5 mm.
    kx, ky0, ky1 = width * 0.42, -depth / 2 + depth * 0.42, depth / 2 - 0.015
    base.box([-kx, ky0, base_height], [kx, ky1, base_height + 0.0005], dark)
    base.box(
        [-0.05, -depth / 2 + 0.015, base_height], [0.05, ky0 - 0.01, base_height + 0.0005], dark
    )  # touchpad

    lid = _PartBuilder("lid", shell)
    z_lid = base_height + bumper
    screen_margin = 0.012
    lid.box(
        [-width / 2 + screen_margin, -depth / 2 + screen_margin, z_lid],
        [width / 2 - screen_margin, depth / 2 - screen_margin, z_lid + 0.001],
        dark,
    )
    lid.box([-width / 2, -depth / 2, z_lid + 0.001], [width / 2, depth / 2, z_lid + lid_thick])
    # Hinge along the lid's back bottom edge; about -x the front edge (at -y) rises and swings back.
    pivot = np.array([0.0, depth / 2, z_lid])
    handle = np.array([0.0, -depth / 2, z_lid + lid_thick / 2])
    return _assemble(
        "laptop", "laptop", base, [(lid, "revolute", np.array([-1.0, 0.0, 0.0]), pivot, open_range)], [handle]
    )


_BUILDERS = {
    "cabinet": _cabinet,
    "fridge": _fridge,
    "drawer": _drawer,
    "microwave": _microwave,
    "laptop": _laptop,
    "two_door_cabinet": _two_door_cabinet,
}


def build_procedural_asset(kind: ProceduralKind, rng: np.random.Generator) -> ArticulatedAsset:
    """Build one procedural articulated asset with dimensions and colours drawn from ``rng``.

    Sizes (metres): cabinet 0.40-0.60 × 0.35-0.50 × 0.65-0.95 with one door hinged on a random side;
    fridge 0.55-0.70 × 0.55-0.70 × 1.45-1.80 with one full-height door and shelves; drawer chest
    0.40-0.60 × 0.40-0.55 × 0.22-0.40 on legs with one drawer (front panel + tray) that slides out by
    60-80 % of its depth; microwave 0.45-0.55 × 0.32-0.40 × 0.26-0.32 with a left-hinged door and a
    control panel; laptop base 0.30-0.36 × 0.20-0.24 with a lid hinged at the back edge opening
    1.7-2.1 rad; two-door cabinet 0.70-1.00 × 0.35-0.50 × 0.70-1.00 with doors hinged at the outer
    edges. Doors open 1.4-2.0 rad. Every moving part except the laptop lid carries a handle bar.

    Args:
        kind: One of :data:`~arthoi_bench.datasets.synth_artic.assets.PROCEDURAL_KINDS`.
        rng: Random generator; the same state gives the same asset.

    Returns:
        The asset (name ``"proc-<kind>"``, source ``"procedural"``) in the normalised pose.

    Raises:
        ValueError: unknown kind.
    """
    if kind not in _BUILDERS:
        raise ValueError(f"unknown procedural kind {kind!r}; known: {', '.join(PROCEDURAL_KINDS)}")
    return _BUILDERS[kind](rng)
