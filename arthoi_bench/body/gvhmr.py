"""GVHMR's saved results as a pose prior (the monocular estimator the paper uses; DESIGN.md §5).

GVHMR (``tools/demo/demo.py``) writes ``hmr4d_results.pt``: a ``torch.save``-d dict whose
``smpl_params_incam`` and ``smpl_params_global`` each hold SMPL-X parameters per frame —
``global_orient`` (L, 3) and ``body_pose`` (L, 63) axis-angle radians, ``betas`` (L, 10), ``transl`` (L, 3)
metres — and ``K_fullimg`` (L, 3, 3). ``incam`` is in the camera's frame (OpenCV axes: x right, y down,
z forward); ``global`` is gravity-aligned and y-up but with GVHMR's own origin and heading.

:func:`load_gvhmr_prior` turns either into a :class:`~arthoi_bench.api.sample.PosePrior` for the
``smplx`` body model in the toolkit's z-up world:

- ``frame="incam"`` (the default when the camera is given): the body is moved by the camera's
  cam → world transform, so it lands where the video shows it in the sample's world;
- ``frame="global"``: only the y-up → z-up change; heading and origin stay GVHMR's.

Both changes rotate about the shape's rest pelvis (:func:`~arthoi_bench.body.conversion.
smplx_params_rigid_transform`), which needs the SMPL-X model files (``$SMPLX_MODEL_DIR``). Per-frame betas
are averaged into one shape. GVHMR does not save foot contacts in this file, so the prior has none.

The file is read with ``torch.load(weights_only=True)``: tensors, dicts and lists only, no code.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.api.sample import PosePrior
from arthoi_bench.api.validation import check_array
from arthoi_bench.body.conversion import smplx_params_rigid_transform, smplx_params_y_up_to_z_up

__all__ = ["GVHMR_GROUPS", "load_gvhmr_prior", "read_gvhmr_results"]

#: The parameter groups of ``hmr4d_results.pt`` and their fields with per-frame widths.
GVHMR_GROUPS: dict[str, dict[str, int]] = {
    frame: {"global_orient": 3, "body_pose": 63, "betas": 10, "transl": 3}
    for frame in ("smpl_params_incam", "smpl_params_global")
}


def read_gvhmr_results(path: str | os.PathLike[str], frame: str) -> dict[str, np.ndarray]:
    """The SMPL-X parameters of one frame group of a GVHMR result file, checked.

    Args:
        path: ``hmr4d_results.pt``.
        frame: ``"incam"`` or ``"global"``.

    Returns:
        ``global_orient`` (L, 3), ``body_pose`` (L, 63), ``betas`` (L, 10), ``transl`` (L, 3) float64.

    Raises:
        ValidationError: missing or unreadable file, missing group or field, wrong shapes, NaNs; the
            message names the file and the field.
    """
    import torch

    path = Path(path)
    if frame not in ("incam", "global"):
        raise ValidationError(f"GVHMR prior: frame must be 'incam' or 'global', not '{frame}'")
    if not path.is_file():
        raise ValidationError(f"{path}: no such GVHMR result file")
    try:
        doc: Any = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt or unsafe files
        raise ValidationError(f"{path}: not a readable GVHMR result ({type(exc).__name__}: {exc})") from None
    group = f"smpl_params_{frame}"
    if not isinstance(doc, Mapping) or not isinstance(doc.get(group), Mapping):
        keys = sorted(doc) if isinstance(doc, Mapping) else type(doc).__name__
        raise ValidationError(f"{path}: no '{group}' in the GVHMR result (found {keys})")
    sizes: dict[str, int] = {}
    params: dict[str, np.ndarray] = {}
    for name, width in GVHMR_GROUPS[group].items():
        if name not in doc[group]:
            raise ValidationError(f"{path}: field '{group}.{name}' is missing")
        value = doc[group][name]
        array = value.detach().cpu().numpy() if isinstance(value, torch.Tensor) else np.asarray(value)
        if array.ndim == 3 and array.shape[0] == 1:  # a batch axis of one
            array = array[0]
        checked = check_array(str(path), f"{group}.{name}", array, ("L", width), "f", sizes)
        params[name] = checked.astype(np.float64)
    return params


def load_gvhmr_prior(
    path: str | os.PathLike[str],
    world2cam: np.ndarray | None = None,
    frame: str | None = None,
    n_frames: int | None = None,
    gender: str = "neutral",
    model_dir: str | os.PathLike[str] | None = None,
) -> PosePrior:
    """A pose prior from GVHMR's ``hmr4d_results.pt``, in the toolkit's z-up world.

    Args:
        path: the result file.
        world2cam: (4, 4) the sample camera's extrinsics (OpenCV axes); needed for ``frame="incam"``.
        frame: ``"incam"`` (default when ``world2cam`` is given) or ``"global"`` (default otherwise).
        n_frames: the video's frame count; the file must have as many frames.
        gender: SMPL-X model (``neutral``, ``male``, ``female``) GVHMR was run with.
        model_dir: the SMPL-X model folder (default ``$SMPLX_MODEL_DIR``).

    Returns:
        ``PosePrior(body_model="smplx[-gender]", params={transl, global_orient, body_pose},
        constants={"betas": (10,)})``, no foot contacts.

    Raises:
        ValidationError: bad file (see :func:`read_gvhmr_results`), a frame count that differs from
            ``n_frames``, ``frame="incam"`` without a camera.
        BodyModelError: the SMPL-X files are missing.
    """
    from arthoi_bench.body.smplx_model import SMPLXBody

    frame = frame or ("incam" if world2cam is not None else "global")
    if frame == "incam" and world2cam is None:
        raise ValidationError(f"{path}: the 'incam' GVHMR parameters need the sample's camera (world2cam)")
    params = read_gvhmr_results(path, frame)
    n_file = len(params["transl"])
    if n_frames is not None and n_file != n_frames:
        raise ValidationError(f"{path}: GVHMR result has {n_file} frames, the video {n_frames}")
    betas = params["betas"].mean(axis=0)
    body = SMPLXBody(gender=gender, model_dir=model_dir)
    pelvis = body.rest_pelvis(betas)
    if frame == "incam":
        world2cam = check_array(str(path), "world2cam", np.asarray(world2cam, dtype=np.float64), (4, 4), "f")
        cam2world = np.linalg.inv(world2cam)
        orient, transl = smplx_params_rigid_transform(
            params["global_orient"], params["transl"], pelvis, cam2world[:3, :3], cam2world[:3, 3]
        )
    else:
        orient, transl = smplx_params_y_up_to_z_up(params["global_orient"], params["transl"], pelvis)
    return PosePrior(
        body_model=body.name,
        params={"transl": transl, "global_orient": orient, "body_pose": params["body_pose"]},
        constants={"betas": betas},
    )
