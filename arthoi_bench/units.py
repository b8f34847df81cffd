"""The one place where SI values become display units (degrees, cm, %)."""

from __future__ import annotations

import math

#: SI unit → (display unit, factor).
DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "rad": ("deg", 180.0 / math.pi),
    "m": ("cm", 100.0),
    "ratio": ("%", 100.0),
}


def to_display(value: float | None, unit: str) -> tuple[float | None, str]:
    """Convert an SI value for reports: rad → deg, m → cm, ratio → %; other units unchanged."""
    display_unit, factor = DISPLAY_UNITS.get(unit, (unit, 1.0))
    return (None if value is None else value * factor), display_unit
