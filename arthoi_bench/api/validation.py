"""Array contract checks that name the offending field (and file) in their messages."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from arthoi_bench.api.errors import ValidationError

# A shape spec entry: an int (exact), None (any size) or a str (a named size that must agree across fields).
ShapeSpec = Sequence[int | str | None]


def check_array(
    where: str,
    name: str,
    value: object,
    shape: ShapeSpec,
    kind: str,
    sizes: dict[str, int] | None = None,
    finite: bool = True,
) -> np.ndarray:
    """Check one array against its contract and return it.

    Args:
        where: what holds the field (e.g. ``"sample 'door-00'"`` or a file path), used in messages.
        name: the field's name.
        value: the array to check.
        shape: expected shape; named sizes (``"T"``) are bound in ``sizes`` on first use and must match after.
        kind: numpy dtype kind letters accepted, e.g. ``"f"`` (float), ``"iu"`` (integer), ``"b"``, ``"u"``.
        sizes: shared named sizes (mutated: new names are bound).
        finite: reject NaN / inf in float arrays.

    Returns:
        ``value`` as an ndarray.

    Raises:
        ValidationError: naming ``where`` and ``name``.
    """
    if not isinstance(value, np.ndarray):
        raise ValidationError(f"{where}: field '{name}' must be a numpy array, got {type(value).__name__}")
    if value.ndim != len(shape):
        raise ValidationError(
            f"{where}: field '{name}' has shape {value.shape}, expected {len(shape)} dims {tuple(shape)}"
        )
    sizes = {} if sizes is None else sizes
    for axis, (got, want) in enumerate(zip(value.shape, shape, strict=True)):
        if want is None:
            continue
        if isinstance(want, str):
            if want in sizes and sizes[want] != got:
                raise ValidationError(
                    f"{where}: field '{name}' has {want}={got} on axis {axis}, but other fields have "
                    f"{want}={sizes[want]} (mismatched {'frame counts' if want == 'T' else 'sizes'})"
                )
            sizes.setdefault(want, got)
        elif got != want:
            raise ValidationError(f"{where}: field '{name}' has shape {value.shape}, expected {tuple(shape)}")
    if value.dtype.kind not in kind:
        raise ValidationError(f"{where}: field '{name}' has dtype {value.dtype}, expected kind '{kind}'")
    if finite and value.dtype.kind == "f" and not np.isfinite(value).all():
        bad = int((~np.isfinite(value)).sum())
        raise ValidationError(f"{where}: field '{name}' contains {bad} non-finite values (NaN or inf)")
    return value


def check_rigid(where: str, name: str, transforms: np.ndarray, tol: float = 1e-4) -> None:
    """Check that (..., 4, 4) matrices are rigid transforms (orthonormal rotation, last row 0 0 0 1)."""
    rot = transforms[..., :3, :3]
    err = np.abs(rot @ np.swapaxes(rot, -1, -2) - np.eye(3)).max(initial=0.0)
    if err > tol or (np.linalg.det(rot) < 0).any():
        raise ValidationError(
            f"{where}: field '{name}' holds non-rigid rotations (orthonormality error {err:.2e})"
        )
    if np.abs(transforms[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(initial=0.0) > tol:
        raise ValidationError(f"{where}: field '{name}' has a last row other than [0, 0, 0, 1]")
