"""Conversions into the toolkit's body conventions: the y-up → z-up frame change and SMPL-X joint layouts.

This is the one place for the y-up → z-up change (docs/conventions.md): points with :func:`y_up_to_z_up`,
SMPL-X root parameters with :func:`smplx_params_y_up_to_z_up` (and any rigid change of frame, e.g. camera →
world, with :func:`smplx_params_rigid_transform`). Loaders and adapters call these; the body models and
metrics assume z-up.

SMPL-X joint layouts (indices from ``smplx.joint_names.JOINT_NAMES`` of smplx 0.1.28, whose order is the
output of ``smplx.SMPLX.forward``: the 55 ``J_regressor`` joints, then the vertex keypoints that
``smplx.vertex_joint_selector.VertexJointSelector`` appends — nose, eyes, ears, then left big toe, small
toe, heel, right big toe, small toe, heel — then the fingertips and the face landmarks):

===============  ===================================================================================
joints per frame  layout
===============  ===================================================================================
22               the SMPL-X body joints 0–21 (pelvis … right_wrist)
24               CHOIS ``global_jpos``: the 22 body joints, then SMPL-X 28 and 43 (left/right middle1)
55               the SMPL-X ``J_regressor`` joints (body, jaw, eyes, 2 × 15 finger joints)
127 / 144        ``smplx.SMPLX`` output without / with the 17 face-contour landmarks
===============  ===================================================================================
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.validation import check_array

#: y-up (x left of the body, y up, z forward: SMPL-X, LINGO, TRUMANS) → z-up: (x, y, z) ↦ (x, −z, y).
#: A +90° rotation about x; a y-up body facing +z then faces −y, like Anny.
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

#: SMPL-X output index of each canonical joint (:data:`arthoi_bench.body.CANONICAL_JOINTS` order):
#: body joints 0–21, left/right middle1 28/43, left/right heel 62/65, left/right big toe 60/63.
SMPLX_CANONICAL_INDEX: tuple[int, ...] = (*range(22), 28, 43, 62, 65, 60, 63)

#: Canonical joint index → joint index in each supported layout, keyed by joints per frame; canonical
#: joints a layout lacks are absent (NaN after conversion).
_LAYOUTS: dict[int, dict[int, int]] = {
    22: {k: k for k in range(22)},
    24: {**{k: k for k in range(22)}, 22: 22, 23: 23},
    55: {k: SMPLX_CANONICAL_INDEX[k] for k in range(24)},
    127: dict(enumerate(SMPLX_CANONICAL_INDEX)),
    144: dict(enumerate(SMPLX_CANONICAL_INDEX)),
}
_N_CANONICAL = len(SMPLX_CANONICAL_INDEX)


def y_up_to_z_up(points: np.ndarray) -> np.ndarray:
    """Convert (..., 3) points from a y-up frame to the toolkit's z-up frame (the one place for it)."""
    return np.asarray(points) @ Y_UP_TO_Z_UP.T


def smplx_params_rigid_transform(
    global_orient: np.ndarray,
    transl: np.ndarray,
    pelvis_rest: np.ndarray,
    rotation: np.ndarray,
    translation: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """SMPL-X root parameters of the same body moved by the rigid transform ``x ↦ R x + c``.

    SMPL-X rotates the body about its rest pelvis ``J0`` (which depends on the shape), not about the origin:
    ``v = R_g (v_local − J0) + J0 + t``. Moving the output by ``(R, c)`` therefore needs ``R_g' = R R_g``
    and ``t' = R (t + J0) + c − J0``; the pose, shape and hands are unchanged.

    Args:
        global_orient: (T, 3) axis-angle root orientation (radians) in the source frame.
        transl: (T, 3) root translation (metres) in the source frame.
        pelvis_rest: (3,) or (T, 3) the rest pelvis ``J0`` for the sequence's betas (and expression), in
            the model's own frame (:meth:`arthoi_bench.body.smplx_model.SMPLXBody.rest_pelvis`).
        rotation: (3, 3) the rotation R (source → target axes).
        translation: (3,) the offset c, metres; None is zero.

    Returns:
        ``(global_orient, transl)`` in the target frame, (T, 3) each.

    Raises:
        ValidationError: bad shapes.
    """
    where = "smplx_params_rigid_transform"
    sizes: dict[str, int] = {}
    global_orient = check_array(where, "global_orient", np.asarray(global_orient), ("T", 3), "f", sizes)
    transl = check_array(where, "transl", np.asarray(transl), ("T", 3), "f", sizes)
    rotation = check_array(where, "rotation", np.asarray(rotation), (3, 3), "f")
    offset = np.zeros(3)
    if translation is not None:
        offset = check_array(where, "translation", np.asarray(translation), (3,), "f")
    pelvis_rest = np.asarray(pelvis_rest, dtype=np.float64)
    if pelvis_rest.shape not in ((3,), (sizes["T"], 3)):
        raise ValidationError(
            f"{where}: field 'pelvis_rest' has shape {pelvis_rest.shape}, expected (3,) or (T, 3)"
        )
    rot = Rotation.from_matrix(rotation) * Rotation.from_rotvec(global_orient.astype(np.float64))
    moved = (transl + pelvis_rest) @ np.asarray(rotation, dtype=np.float64).T + offset - pelvis_rest
    return rot.as_rotvec(), moved


def smplx_params_y_up_to_z_up(
    global_orient: np.ndarray, transl: np.ndarray, pelvis_rest: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """SMPL-X root parameters that put the body where :func:`y_up_to_z_up` would move its y-up output.

    :func:`smplx_params_rigid_transform` with ``R`` = :data:`Y_UP_TO_Z_UP` (``t' = R (t + J0) − J0``).

    Args:
        global_orient: (T, 3) axis-angle root orientation (radians), y-up.
        transl: (T, 3) root translation (metres), y-up.
        pelvis_rest: (3,) or (T, 3) the rest pelvis ``J0`` in the model's own frame.

    Returns:
        ``(global_orient, transl)`` for the z-up world, (T, 3) each.
    """
    return smplx_params_rigid_transform(global_orient, transl, pelvis_rest, Y_UP_TO_Z_UP)


def smplx_joints_to_canonical(joints: np.ndarray, up_axis: str = "z") -> np.ndarray:
    """Map SMPL-X-style joint arrays onto :data:`arthoi_bench.body.CANONICAL_JOINTS` (for adapters).

    The layout is recognised by the joint count (module docstring: 22, 24, 55, 127 or 144). Canonical
    joints a layout does not have are NaN: heels and big toes for 22, 24 and 55 joints, the middle-finger
    bases for 22. A consumer must handle them (the ``"mesh"`` body model rejects non-finite joints, so an
    adapter fills them, e.g. from the mesh, before writing a result).

    Args:
        joints: (T, J, 3) joint positions, metres.
        up_axis: ``"z"`` (already in the toolkit's frame) or ``"y"`` (converted with :func:`y_up_to_z_up`).

    Returns:
        (T, 28, 3) float64 canonical joints, z-up.

    Raises:
        ValidationError: an unknown joint count or up axis, or a bad shape.
    """
    where = "smplx_joints_to_canonical"
    joints = check_array(where, "joints", np.asarray(joints), (None, None, 3), "f", finite=False)
    if joints.shape[1] not in _LAYOUTS:
        raise ValidationError(
            f"{where}: field 'joints' has {joints.shape[1]} joints per frame; known SMPL-X layouts have "
            f"{', '.join(str(n) for n in _LAYOUTS)}"
        )
    if up_axis not in ("y", "z"):
        raise ValidationError(f"{where}: up_axis must be 'y' or 'z', got {up_axis!r}")
    layout = _LAYOUTS[joints.shape[1]]
    canonical = np.full((joints.shape[0], _N_CANONICAL, 3), np.nan)
    canonical[:, list(layout)] = joints[:, list(layout.values())]
    return y_up_to_z_up(canonical) if up_axis == "y" else canonical


__all__ = [
    "SMPLX_CANONICAL_INDEX",
    "Y_UP_TO_Z_UP",
    "smplx_joints_to_canonical",
    "smplx_params_rigid_transform",
    "smplx_params_y_up_to_z_up",
    "y_up_to_z_up",
]
