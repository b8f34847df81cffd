"""The ``"smplx"`` body models (``smplx``, ``smplx-male``, ``smplx-female``) through PyPI ``smplx`` ≥ 0.1.28.

The SMPL-X model files are licensed and never shipped: point ``model_dir`` or ``$SMPLX_MODEL_DIR`` at the
folder holding ``SMPLX_NEUTRAL.npz`` (``SMPLX_MALE.npz``, ``SMPLX_FEMALE.npz``), or at its parent with a
``smplx/`` sub-folder (the layout ``smplx.create`` expects).

Parameters (``HumanMotion.params``; float, per frame), SMPL-X's own, but in the toolkit's **z-up** world:
    transl: (T, 3) metres; global_orient: (T, 3) axis-angle, radians; body_pose: (T, 63) axis-angle of the 21
    body joints; optional left_hand_pose / right_hand_pose: (T, 45) axis-angle of the 15 finger joints
    (no PCA; added to the model's mean hand pose unless ``flat_hand_mean``); optional jaw_pose, leye_pose,
    reye_pose: (T, 3); optional expression: (T, E).

Constants: betas: optional (S,) shape coefficients (zeros(10) when absent).

Frames: SMPL-X is y-up (the body faces +z). Parameters written y-up (LINGO, TRUMANS, GVHMR) are converted
once, by the adapter, with :meth:`SMPLXBody.params_from_y_up` (which calls
:func:`arthoi_bench.body.conversion.smplx_params_y_up_to_z_up`: ``R_g' = R R_g``,
``t' = R (t + J0) − J0``); the body model then evaluates them as they are.

Joints: :data:`arthoi_bench.body.conversion.SMPLX_CANONICAL_INDEX` of the ``smplx`` output (body joints
0–21, middle1 28/43, heels 62/65 and big toes 60/63, which smplx takes from single vertices).

Vertex sets (:meth:`SMPLXBody.vertex_sets`): vertices whose largest skinning weight is a hand joint (wrist
and its 15 finger joints) or a foot joint (ankle and foot).

The model files are ``np.load``-ed by ``smplx`` with ``allow_pickle=True`` (the official files hold
pickled dicts): load only files from the SMPL-X site.
"""

from __future__ import annotations

import functools
import importlib.util
import os
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from arthoi_bench.api.errors import BodyModelError, ValidationError
from arthoi_bench.api.validation import check_array
from arthoi_bench.body.conversion import SMPLX_CANONICAL_INDEX, smplx_params_y_up_to_z_up

if TYPE_CHECKING:
    import torch

INSTALL_HINT = "pip install 'smplx>=0.1.28' (or pip install -e '.[body]'; install torch==2.13.0 first)"
MODEL_DIR_ENV = "SMPLX_MODEL_DIR"
N_VERTICES = 10475
GENDERS: tuple[str, ...] = ("neutral", "male", "female")
#: Optional per-frame parameters and their widths (zeros when absent).
OPTIONAL_POSES: dict[str, int] = {
    "left_hand_pose": 45, "right_hand_pose": 45, "jaw_pose": 3, "leye_pose": 3, "reye_pose": 3,
}  # fmt: skip
DEFAULT_BETAS = 10
DEFAULT_EXPRESSION = 10
#: SMPL-X joints whose skinning claims the vertex sets: wrists + fingers (25–39 left, 40–54 right),
#: ankles + feet.
VERTEX_SET_JOINTS: dict[str, tuple[int, ...]] = {
    "left_hand": (20, *range(25, 40)),
    "right_hand": (21, *range(40, 55)),
    "left_foot": (7, 10),
    "right_foot": (8, 11),
}
_CHUNK_FRAMES = 256


def smplx_model_file(model_dir: str | os.PathLike[str] | None, gender: str = "neutral") -> Path:
    """The ``SMPLX_<GENDER>.npz`` in ``model_dir`` (default ``$SMPLX_MODEL_DIR``) or its ``smplx/`` folder.

    Raises:
        BodyModelError: no folder given, or no such file (naming the paths tried).
    """
    if gender not in GENDERS:
        raise BodyModelError(f"body model 'smplx': gender must be one of {GENDERS}, got {gender!r}")
    if model_dir is None:
        model_dir = os.environ.get(MODEL_DIR_ENV) or None
    if model_dir is None:
        raise BodyModelError(
            f"body model 'smplx' needs the SMPL-X model files: set {MODEL_DIR_ENV} to the folder holding "
            "SMPLX_NEUTRAL.npz (licensed, from https://smpl-x.is.tue.mpg.de)"
        )
    folder = Path(model_dir).expanduser()
    name = f"SMPLX_{gender.upper()}.npz"
    candidates = (folder / name, folder / "smplx" / name)
    for path in candidates:
        if path.is_file():
            return path
    raise BodyModelError(
        f"body model 'smplx': no {name} at {candidates[0]} or {candidates[1]} "
        f"(set {MODEL_DIR_ENV} or model_dir to the folder with the SMPL-X .npz files)"
    )


@functools.lru_cache(maxsize=8)
def load_smplx(path: str, num_betas: int, num_expression: int, flat_hand_mean: bool) -> Any:
    """The ``smplx.SMPLX`` module for one model file, float64, built once per process and argument set."""
    try:
        import smplx
        import torch
    except ImportError as error:
        raise BodyModelError(
            f"body model 'smplx' needs the smplx package ({error}); {INSTALL_HINT}"
        ) from error
    gender = Path(path).stem.split("_", 1)[1].lower()
    model = smplx.SMPLX(
        path, gender=gender, num_betas=num_betas, num_expression_coeffs=num_expression, use_pca=False,
        flat_hand_mean=flat_hand_mean, ext="npz", dtype=torch.float64, batch_size=1,
    )  # fmt: skip
    return model.requires_grad_(False)


class SMPLXBody:
    """An SMPL-X body model (module docstring: files, parameters, frames, joints, vertex sets).

    Args:
        model_dir: folder with the ``SMPLX_*.npz`` files; default ``$SMPLX_MODEL_DIR``.
        gender: ``"neutral"``, ``"male"`` or ``"female"``.
        flat_hand_mean: zero hand poses mean a flat hand (True) or the model's mean, relaxed hand (False,
            smplx's default).

    Raises:
        BodyModelError: smplx/torch missing, or no model file (naming the paths tried).
    """

    def __init__(
        self,
        model_dir: str | os.PathLike[str] | None = None,
        gender: str = "neutral",
        flat_hand_mean: bool = False,
    ) -> None:
        missing = [pkg for pkg in ("torch", "smplx") if importlib.util.find_spec(pkg) is None]
        if missing:
            raise BodyModelError(f"body model 'smplx' needs {', '.join(missing)}: {INSTALL_HINT}")
        self.model_file = smplx_model_file(model_dir, gender)
        self.gender = gender
        self.flat_hand_mean = flat_hand_mean
        self.name = "smplx" if gender == "neutral" else f"smplx-{gender}"

    def model(self, num_betas: int = DEFAULT_BETAS, num_expression: int = DEFAULT_EXPRESSION) -> Any:
        """The shared ``smplx.SMPLX`` module for these coefficient counts (read-only).

        Raises:
            ValidationError: the model file has fewer shape or expression components than asked for.
        """
        model = load_smplx(str(self.model_file), num_betas, num_expression, self.flat_hand_mean)
        for what, asked, has in (("betas", num_betas, model.num_betas),
                                 ("expression", num_expression, model.num_expression_coeffs)):  # fmt: skip
            if has < asked:
                raise ValidationError(
                    f"body model '{self.name}': {asked} {what} coefficients given, "
                    f"{self.model_file} has {has}"
                )
        return model

    def faces(self, constants: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
        """(20908, 3) int64 triangles."""
        return np.asarray(self.model().faces, dtype=np.int64)

    def vertex_sets(self) -> dict[str, np.ndarray]:
        """``left_hand``, ``right_hand``, ``left_foot``, ``right_foot`` → sorted int64 vertex indices."""
        dominant = self.model().lbs_weights.argmax(dim=1).cpu().numpy()
        return {
            name: np.flatnonzero(np.isin(dominant, joints)).astype(np.int64)
            for name, joints in VERTEX_SET_JOINTS.items()
        }

    def rest_pelvis(
        self, betas: np.ndarray | None = None, expression: np.ndarray | None = None
    ) -> np.ndarray:
        """The rest pelvis ``J0`` (metres, the model's own y-up frame) for shape ``betas`` (S,).

        Args:
            betas: (S,) shape coefficients; None = zeros.
            expression: optional (E,) or (T, E) expression coefficients (they move J0 only slightly).

        Returns:
            (3,), or (T, 3) for per-frame expressions.
        """
        import torch

        betas = np.zeros(DEFAULT_BETAS) if betas is None else np.asarray(betas, np.float64).reshape(-1)
        expr = np.zeros((1, DEFAULT_EXPRESSION)) if expression is None else np.atleast_2d(expression)
        model = self.model(len(betas), expr.shape[1])
        coeffs = torch.from_numpy(np.concatenate([np.broadcast_to(betas, (len(expr), len(betas))), expr], 1))
        dirs = torch.cat([model.shapedirs, model.expr_dirs], dim=-1)
        shaped = model.v_template[None] + torch.einsum("tl,vdl->tvd", coeffs.to(dirs.dtype), dirs)
        pelvis = torch.einsum("v,tvd->td", model.J_regressor[0], shaped).numpy()
        return pelvis[0] if expression is None or np.ndim(expression) == 1 else pelvis

    def params_from_y_up(
        self, params: Mapping[str, np.ndarray], constants: Mapping[str, np.ndarray]
    ) -> dict[str, np.ndarray]:
        """Parameters written in SMPL-X's y-up frame → the same body in the toolkit's z-up world.

        Only ``global_orient`` and ``transl`` change (the frame change rotates about the shape's rest
        pelvis; :func:`~arthoi_bench.body.conversion.smplx_params_y_up_to_z_up`). The output of
        :meth:`forward` on the result equals :func:`~arthoi_bench.body.conversion.y_up_to_z_up` of the
        y-up output.
        """
        betas = constants.get("betas")
        pelvis = self.rest_pelvis(betas, params.get("expression"))
        orient, transl = smplx_params_y_up_to_z_up(params["global_orient"], params["transl"], pelvis)
        return {**params, "global_orient": orient, "transl": transl}

    def forward_torch(
        self,
        transl: torch.Tensor,
        global_orient: torch.Tensor,
        body_pose: torch.Tensor,
        betas: torch.Tensor | None = None,
        **optional: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Differentiable forward pass (float64; gradients flow to every input).

        Args:
            transl: (T, 3) root translation, metres.
            global_orient: (T, 3) axis-angle root orientation, radians.
            body_pose: (T, 63) axis-angle of the 21 body joints, radians.
            betas: (S,) shape coefficients; None = zeros(10).
            **optional: any of :data:`OPTIONAL_POSES` (T, width) and ``expression`` (T, E).

        Returns:
            vertices (T, 10475, 3) and joints (T, 28, 3) in :data:`~arthoi_bench.body.CANONICAL_JOINTS` order,
            float64 tensors, in the frame of the parameters (the toolkit's z-up world for stored results).
        """
        import torch

        unknown = set(optional) - set(OPTIONAL_POSES) - {"expression"}
        if unknown:
            raise ValidationError(f"body model '{self.name}': unknown parameters {sorted(unknown)}")
        n_frames = transl.shape[0]
        expression = optional.get("expression")
        num_expression = DEFAULT_EXPRESSION if expression is None else int(expression.shape[1])
        num_betas = DEFAULT_BETAS if betas is None else int(betas.shape[-1])
        model = self.model(num_betas, num_expression)
        dtype = model.v_template.dtype

        def frames(value: torch.Tensor | None, width: int) -> torch.Tensor:
            if value is None:
                return torch.zeros(n_frames, width, dtype=dtype)
            return value.to(dtype)

        kwargs = {name: frames(optional.get(name), width) for name, width in OPTIONAL_POSES.items()}
        out = model(
            transl=transl.to(dtype),
            global_orient=global_orient.to(dtype),
            body_pose=body_pose.to(dtype),
            betas=frames(None if betas is None else betas.reshape(1, -1).expand(n_frames, -1), num_betas),
            expression=frames(expression, num_expression),
            return_shaped=False,
            **kwargs,
        )
        index = torch.tensor(SMPLX_CANONICAL_INDEX, dtype=torch.long)
        return out.vertices, out.joints[:, index]

    def forward(
        self, params: Mapping[str, np.ndarray], constants: Mapping[str, np.ndarray]
    ) -> tuple[np.ndarray, np.ndarray]:
        """The protocol's numpy forward: vertices (T, 10475, 3) and joints (T, 28, 3), float64, world z-up.

        Raises:
            ValidationError: a missing or unknown parameter, or a bad shape (naming the field).
        """
        import torch

        where = f"body model '{self.name}'"
        for key in ("transl", "global_orient", "body_pose"):
            if key not in params:
                raise ValidationError(f"{where}: human_motion.params needs '{key}'")
        unknown = set(params) - {"transl", "global_orient", "body_pose", "expression", *OPTIONAL_POSES}
        if unknown:
            raise ValidationError(f"{where}: unknown human_motion.params {sorted(unknown)}")
        sizes: dict[str, int] = {}
        specs = {"transl": 3, "global_orient": 3, "body_pose": 63, **OPTIONAL_POSES, "expression": None}
        arrays = {
            key: check_array(where, f"params.{key}", params[key], ("T", width), "f", sizes)
            for key, width in specs.items()
            if key in params
        }
        betas = None
        if "betas" in constants:
            betas = check_array(where, "constants.betas", np.asarray(constants["betas"]), (None,), "fiu")
            betas = torch.from_numpy(betas.astype(np.float64))
        vertices, joints = [], []
        with torch.no_grad():
            for start in range(0, sizes["T"], _CHUNK_FRAMES):
                part = {
                    key: torch.from_numpy(np.asarray(value[start : start + _CHUNK_FRAMES], np.float64))
                    for key, value in arrays.items()
                }
                transl, orient = part.pop("transl"), part.pop("global_orient")
                v, j = self.forward_torch(transl, orient, part.pop("body_pose"), betas, **part)
                vertices.append(v.cpu().numpy())
                joints.append(j.cpu().numpy())
        return np.concatenate(vertices), np.concatenate(joints)


__all__ = [
    "GENDERS",
    "INSTALL_HINT",
    "MODEL_DIR_ENV",
    "N_VERTICES",
    "OPTIONAL_POSES",
    "VERTEX_SET_JOINTS",
    "SMPLXBody",
    "load_smplx",
    "smplx_model_file",
]
