"""Body models: one interface from parameters to vertices and joints with canonical joint names.

The toolkit computes every method's human vertices and joints itself, through the body model a result
names, so all methods are measured the same way. Built in: ``"mesh"``, a mesh sequence given explicitly
(for adapters of methods that output meshes, such as CHOIS, and for test fixtures); ``"anny"``
(:mod:`arthoi_bench.body.anny_model`, offline); ``"smplx"``, ``"smplx-male"``, ``"smplx-female"``
(:mod:`arthoi_bench.body.smplx_model`, with the user's model files). The Anny and SMPL-X modules (and
torch) are imported only when such a model is asked for (docs/body-models.md).

Joints are returned in :data:`CANONICAL_JOINTS` order: the 22 SMPL-X body joints, then the middle-finger
bases, heels and big toes the metrics need. Frames: world, z-up, metres (docs/conventions.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.method import suggest
from arthoi_bench.api.validation import check_array

#: Canonical joint names (SMPL-X names): the 22 body joints in SMPL-X order, then extras.
CANONICAL_JOINTS: tuple[str, ...] = (
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
    "left_middle1", "right_middle1", "left_heel", "right_heel", "left_big_toe", "right_big_toe",
)  # fmt: skip
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(CANONICAL_JOINTS)}
#: The four foot joints of the foot-sliding metrics (ankles and toe bases: SMPL-X 7, 8, 10, 11).
FOOT_JOINTS: tuple[str, ...] = ("left_ankle", "left_foot", "right_ankle", "right_foot")


class BodyModel(Protocol):
    """A body model: parameters → vertices and canonical joints."""

    name: str

    def faces(self, constants: Mapping[str, np.ndarray]) -> np.ndarray:
        """(F, 3) int triangle indices."""

    def forward(
        self, params: Mapping[str, np.ndarray], constants: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Vertices (T, V, 3) and joints (T, len(CANONICAL_JOINTS), 3), world z-up metres."""


class MeshSequenceBody:
    """The ``"mesh"`` body model: vertices and joints are given explicitly.

    ``params``: ``vertices`` (T, V, 3) and ``joints`` (T, 28, 3) in :data:`CANONICAL_JOINTS` order;
    ``constants``: ``faces`` (F, 3).
    """

    name = "mesh"

    def faces(self, constants: Mapping[str, np.ndarray]) -> np.ndarray:
        """The ``faces`` constant, checked."""
        if "faces" not in constants:
            raise ValidationError("body model 'mesh': human_motion.constants needs 'faces' (F, 3)")
        return check_array(
            "body model 'mesh'", "constants.faces", np.asarray(constants["faces"]), (None, 3), "iu"
        )

    def forward(
        self, params: Mapping[str, np.ndarray], constants: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Return the given vertices and joints after checking them."""
        for key in ("vertices", "joints"):
            if key not in params:
                raise ValidationError(f"body model 'mesh': human_motion.params needs '{key}'")
        sizes: dict[str, int] = {}
        where = "body model 'mesh'"
        vertices = check_array(where, "params.vertices", params["vertices"], ("T", None, 3), "f", sizes)
        joints = check_array(
            where, "params.joints", params["joints"], ("T", len(CANONICAL_JOINTS), 3), "f", sizes
        )
        faces = self.faces(constants)
        if len(faces) and faces.max() >= vertices.shape[1]:
            raise ValidationError(f"{where}: constants.faces index past the {vertices.shape[1]} vertices")
        return vertices, joints


def _anny_body() -> BodyModel:
    from arthoi_bench.body.anny_model import AnnyBody

    return AnnyBody()


def _smplx_body(gender: str) -> Callable[[], BodyModel]:
    def factory() -> BodyModel:
        from arthoi_bench.body.smplx_model import SMPLXBody

        return SMPLXBody(gender=gender)

    return factory


_BODY_MODELS: dict[str, Callable[[], BodyModel]] = {
    "mesh": MeshSequenceBody,
    "anny": _anny_body,
    "smplx": _smplx_body("neutral"),
    "smplx-male": _smplx_body("male"),
    "smplx-female": _smplx_body("female"),
}


def register_body_model(name: str, factory: Callable[[], BodyModel]) -> None:
    """Register a body model factory under ``name`` (called lazily by :func:`get_body_model`)."""
    _BODY_MODELS[name] = factory


def get_body_model(name: str) -> BodyModel:
    """The body model registered as ``name``.

    Raises:
        ValidationError: unknown name (with suggestions).
        BodyModelError: the model's package is not installed (with the ``pip install`` to run) or its
            files are missing.
    """
    if name not in _BODY_MODELS:
        raise ValidationError(f"unknown body model '{name}'{suggest(name, _BODY_MODELS)}")
    return _BODY_MODELS[name]()
