"""X-CLIP score: how well a video of the synthesized interaction matches the sample's text prompt.

Paper §4.1: X-CLIP similarity between 8 frames sampled at frame sample rate 1.0 and the text prompts;
the score is the softmax probability of the ground-truth description (higher is better). What the
paper leaves open is fixed here and written down in ``docs/metrics.md``:

- **Model**: Hugging Face ``XCLIPModel`` + ``XCLIPProcessor`` loaded with ``local_files_only=True`` from a
  local folder (param ``model_path``, else ``$ARTHOI_XCLIP_MODEL``, else the Hugging Face cache entry of
  ``microsoft/xclip-base-patch32``). Nothing is ever downloaded; without weights, or without
  ``transformers``/``torch``, the record is ``"unavailable"`` with the reason, never a number.
- **Video**: the result's own ``render`` when it has one, else the result's human and posed object drawn
  from the sample's camera (:func:`arthoi_bench.render.mesh_video.render_sequence`), so that X-CLIP scores
  the synthesized motion and never the input video.
- **Frames**: ``n_frames`` = 8 frames ``start + ⌊k · frame_sample_rate⌋``, k = 0…7 (rate 1.0: 8
  consecutive frames), in a deterministic window (:func:`clip_frame_indices`): ``"start"`` (frames
  0…7, the default), ``"center"`` or ``"multi"`` (``n_windows`` windows spread evenly, probabilities
  averaged). Frames past the end of a short video repeat its last frame.
- **Candidates**: param ``candidates``, else ``sample.provenance["candidate_prompts"]`` (a dataset's
  prompts), else :data:`GENERIC_PROMPTS`; the sample's own prompt is always added if missing. The set is
  stored in the record's params so scores can be checked for comparability.

``torch`` and ``transformers`` are imported inside functions: this module is imported whenever metrics
are listed.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np

from arthoi_bench.api.metric import MetricRecord, MetricSpec, Status
from arthoi_bench.api.result import HOIResult
from arthoi_bench.api.sample import Sample

__all__ = [
    "DEFAULT_MODEL_ID",
    "GENERIC_PROMPTS",
    "MODEL_ENV",
    "XCLIP_SCORE",
    "XCLIPUnavailable",
    "aggregate_xclip",
    "candidate_prompts",
    "clip_frame_indices",
    "evaluate_xclip",
    "hf_cache_dir",
    "load_xclip",
    "prompt_probabilities",
    "resolve_model_path",
]

Window = Literal["start", "center", "multi"]
WINDOWS: tuple[str, ...] = ("start", "center", "multi")

#: The checkpoint the paper's X-CLIP score is computed with (ViT-B/32, 8 frames).
DEFAULT_MODEL_ID = "microsoft/xclip-base-patch32"
#: Environment variable naming a local model folder (or a Hub id to look up in the local cache).
MODEL_ENV = "ARTHOI_XCLIP_MODEL"

#: Built-in candidate prompts, used when neither the caller nor the dataset gives any: everyday
#: interactions with the articulated objects of our datasets, plus two rigid and one object-free one.
GENERIC_PROMPTS: tuple[str, ...] = (
    "a person opening a door",
    "a person opening a drawer",
    "a person opening a fridge",
    "a person opening a cabinet",
    "a person opening a microwave",
    "a person opening a laptop",
    "a person lifting a box",
    "a person pushing a chair",
    "a person sitting on a chair",
    "a person walking",
)

# Files of which at least one must sit beside config.json for a folder to count as holding weights.
_WEIGHT_FILES = (
    "model.safetensors",
    "model.safetensors.index.json",
    "pytorch_model.bin",
    "pytorch_model.bin.index.json",
)


class XCLIPUnavailable(RuntimeError):
    """X-CLIP cannot run here; ``str(error)`` is the record's reason (``"X-CLIP: unavailable, …"``)."""


# --------------------------------------------------------------------------------------- model lookup
def hf_cache_dir() -> Path:
    """The Hugging Face hub cache folder, resolved from the environment *now* (not at import).

    Order (that of ``huggingface_hub``): ``$HF_HUB_CACHE``, ``$HUGGINGFACE_HUB_CACHE``, ``$HF_HOME/hub``,
    ``$XDG_CACHE_HOME/huggingface/hub``, ``~/.cache/huggingface/hub``.
    """
    env = os.environ
    for name in ("HF_HUB_CACHE", "HUGGINGFACE_HUB_CACHE"):
        if env.get(name):
            return Path(env[name]).expanduser()
    if env.get("HF_HOME"):
        return Path(env["HF_HOME"]).expanduser() / "hub"
    xdg = Path(env["XDG_CACHE_HOME"]).expanduser() if env.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    return xdg / "huggingface" / "hub"


def _cached_snapshot(repo_id: str, cache_dir: Path) -> Path | None:
    """The cached snapshot folder of a Hub model (its ``main`` revision), looked up offline."""
    try:
        from huggingface_hub import try_to_load_from_cache
    except ImportError:
        return None
    # try_to_load_from_cache only reads the cache (refs/main → snapshots/<commit>), whatever
    # HF_HUB_OFFLINE says; it returns a path string only when the file is there.
    found = try_to_load_from_cache(repo_id, "config.json", cache_dir=str(cache_dir))
    return Path(found).parent if isinstance(found, str) else None


def _has_weights(folder: Path) -> bool:
    return (folder / "config.json").is_file() and any((folder / name).is_file() for name in _WEIGHT_FILES)


def resolve_model_path(model_path: str | os.PathLike[str] | None = None) -> Path:
    """The local folder holding X-CLIP weights, found without any network access.

    Args:
        model_path: a folder, or a Hub id (``owner/name``) to look up in the local Hugging Face cache.
            None or "": ``$ARTHOI_XCLIP_MODEL``, else :data:`DEFAULT_MODEL_ID` in the cache.

    Returns:
        A folder with ``config.json`` and a weights file (the processor files are checked on load).

    Raises:
        XCLIPUnavailable: nothing usable there; the message names where it looked.
    """
    wanted = str(model_path) if model_path else os.environ.get(MODEL_ENV) or DEFAULT_MODEL_ID
    folder = Path(wanted).expanduser()
    where = str(folder)
    if not folder.is_dir():
        parts = wanted.split("/")
        is_hub_id = len(parts) == 2 and all(parts) and not wanted.startswith((".", "~"))
        if is_hub_id:
            cache = hf_cache_dir()
            where = str(cache / f"models--{parts[0]}--{parts[1]}")
            snapshot = _cached_snapshot(wanted, cache)
            if snapshot is not None:
                folder, where = snapshot, str(snapshot)
    if not (folder.is_dir() and _has_weights(folder)):
        raise XCLIPUnavailable(f"X-CLIP: unavailable, no weights at {where}")
    return folder


def _check_backend() -> None:
    """Raise :class:`XCLIPUnavailable` unless transformers and torch import."""
    try:
        import transformers  # noqa: F401
    except ImportError:
        raise XCLIPUnavailable("X-CLIP: unavailable, transformers not installed") from None
    try:
        import torch  # noqa: F401
    except ImportError:
        raise XCLIPUnavailable("X-CLIP: unavailable, torch not installed") from None


@functools.lru_cache(maxsize=2)
def _load_cached(folder: str) -> tuple[Any, Any]:
    from transformers import XCLIPModel, XCLIPProcessor

    # local_files_only: even with HF_HUB_OFFLINE unset, a metric never reaches the network.
    model = XCLIPModel.from_pretrained(folder, local_files_only=True)
    processor = XCLIPProcessor.from_pretrained(folder, local_files_only=True)
    return model.eval(), processor


def load_xclip(model_path: str | os.PathLike[str] | None = None) -> tuple[Any, Any, Path]:
    """Load (once per process and folder) the X-CLIP model and processor.

    Args:
        model_path: see :func:`resolve_model_path`.

    Returns:
        ``(model, processor, folder)``: an eval-mode ``XCLIPModel``, its ``XCLIPProcessor`` and the folder.

    Raises:
        XCLIPUnavailable: torch/transformers missing, no weights, or the folder does not load.
    """
    _check_backend()
    folder = resolve_model_path(model_path)
    try:
        model, processor = _load_cached(str(folder.resolve()))
    except (OSError, ValueError) as error:  # missing processor files, corrupt or foreign checkpoints
        raise XCLIPUnavailable(f"X-CLIP: unavailable, cannot load {folder}: {error}") from None
    return model, processor, folder


# --------------------------------------------------------------------------------------------- frames
def clip_frame_indices(
    n_video_frames: int,
    window: Window = "start",
    n_frames: int = 8,
    frame_sample_rate: float = 1.0,
    n_windows: int = 4,
) -> np.ndarray:
    """Frame indices of the clips X-CLIP sees, chosen deterministically.

    A clip starting at frame s holds frames ``s + ⌊k · frame_sample_rate⌋`` for k = 0 … n_frames − 1,
    spanning ``L = ⌊(n_frames − 1) · rate⌋ + 1`` frames (rate 1.0: 8 consecutive frames, L = 8). Starts:

    - ``"start"``: s = 0 (frames 0 … 7 at the defaults);
    - ``"center"``: s = ⌊(T − L) / 2⌋, the window centred in the video;
    - ``"multi"``: ``n_windows`` starts ``round(linspace(0, T − L, n_windows))``, duplicates removed
      (short videos have fewer distinct windows).

    When T < L every start is 0 and indices past the end repeat the last frame T − 1.

    Args:
        n_video_frames: T, frames in the video.
        window: ``"start"``, ``"center"`` or ``"multi"``.
        n_frames: frames per clip (the model's ``vision_config.num_frames``: 8 for X-CLIP base).
        frame_sample_rate: stride between sampled frames, in frames (> 0).
        n_windows: number of windows for ``"multi"`` (≥ 1).

    Returns:
        (W, n_frames) int64 indices in [0, T); W = 1 except for ``"multi"``.
    """
    if n_video_frames < 1:
        raise ValueError(f"the video has no frames ({n_video_frames})")
    if window not in WINDOWS:
        raise ValueError(f"window must be one of {WINDOWS}, got '{window}'")
    if n_frames < 1 or not frame_sample_rate > 0 or n_windows < 1:
        raise ValueError(
            f"need n_frames ≥ 1, frame_sample_rate > 0, n_windows ≥ 1; got {n_frames}, "
            f"{frame_sample_rate}, {n_windows}"
        )
    offsets = np.floor(np.arange(n_frames) * float(frame_sample_rate)).astype(np.int64)
    slack = max(n_video_frames - int(offsets[-1] + 1), 0)  # T − L, the room the window can move in
    if window == "start":
        starts = np.array([0])
    elif window == "center":
        starts = np.array([slack // 2])
    else:
        starts = np.unique(np.round(np.linspace(0, slack, int(n_windows))).astype(np.int64))
    return np.minimum(starts[:, None] + offsets[None, :], n_video_frames - 1)


def candidate_prompts(
    prompt: str, candidates: Sequence[str] | None, provenance: Mapping[str, Any]
) -> tuple[list[str], str]:
    """The candidate set the sample's prompt competes in, and where it came from.

    Args:
        prompt: the sample's own prompt (always in the returned set).
        candidates: explicit candidates (the metric's ``candidates`` param), or None.
        provenance: the sample's provenance; its ``"candidate_prompts"`` list is the dataset's set.

    Returns:
        ``(prompts, source)``: the candidates in order without duplicates, the sample's prompt appended
        when missing; source ``"param"``, ``"provenance"`` or ``"builtin"``.
    """
    if candidates:
        listed, source = list(candidates), "param"
    elif provenance.get("candidate_prompts"):
        listed, source = list(provenance["candidate_prompts"]), "provenance"
    else:
        listed, source = list(GENERIC_PROMPTS), "builtin"
    # A duplicate would split one prompt's probability mass in two.
    unique = list(dict.fromkeys(str(p) for p in listed))
    if prompt not in unique:
        unique.append(prompt)
    return unique, source


# ---------------------------------------------------------------------------------------------- score
def prompt_probabilities(
    clips: np.ndarray, candidates: Sequence[str], model_path: str | os.PathLike[str] | None = None
) -> np.ndarray:
    """Softmax over the candidate prompts of X-CLIP's video–text logits, per clip.

    Args:
        clips: (W, n_frames, H, W_img, 3) uint8 RGB clips (n_frames = the model's ``num_frames``).
        candidates: N text prompts.
        model_path: see :func:`resolve_model_path`.

    Returns:
        (W, N) float64 probabilities; each row sums to 1.

    Raises:
        XCLIPUnavailable: see :func:`load_xclip`.
    """
    import torch

    model, processor, _ = load_xclip(model_path)
    clips = np.asarray(clips)
    if clips.ndim != 5 or clips.shape[-1] != 3 or clips.dtype != np.uint8:
        raise ValueError(f"clips must be (W, n_frames, H, W, 3) uint8, got {clips.dtype} {clips.shape}")
    expected = int(model.config.vision_config.num_frames)
    if clips.shape[1] != expected:
        raise ValueError(f"the model takes {expected} frames per clip, got {clips.shape[1]}")
    inputs = processor(
        text=list(candidates),
        videos=[list(clip) for clip in clips],
        return_tensors="pt",
        padding=True,
        truncation=True,
        max_length=int(model.config.text_config.max_position_embeddings),
    )
    with torch.inference_mode():
        logits = model(**inputs).logits_per_video  # (W, N), already scaled by the learnt temperature
    return torch.softmax(logits.double(), dim=-1).numpy()


def _video_frames(result: HOIResult, sample: Sample, indices: np.ndarray) -> tuple[np.ndarray, str]:
    """(W, n, H, W, 3) uint8 clips at ``indices`` (W, n), and the video's source."""
    if result.render is not None:
        return np.asarray(result.render)[indices], "result.render"
    from arthoi_bench.metrics.sequence import build_sequence
    from arthoi_bench.render.mesh_video import render_sequence

    # Render only the frames the clips use: a new BVH per frame is the cost of this path.
    needed, inverse = np.unique(indices, return_inverse=True)
    sequence = build_sequence(result, sample)
    frames = render_sequence(sequence, sample.camera, frames=needed.tolist())
    return frames[inverse.reshape(indices.shape)], "rendered"


def evaluate_xclip(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """X-CLIP probability of the sample's prompt among the candidate prompts, for one result.

    Args:
        result: the method's output; its ``render`` (T, H, W, 3) is scored, else its human motion (and
            object motion) is rendered from the sample's camera.
        sample: gives the prompt, the camera, the canonical object and the candidate prompts.
        params: overrides of :data:`XCLIP_SCORE` ``.params`` (``model_path``, ``window``, ``n_windows``,
            ``n_frames``, ``frame_sample_rate``, ``candidates``).

    Returns:
        An ``"ok"`` record with values ``xclip`` (probability of the prompt, averaged over windows),
        ``top1`` (1 if the prompt has the highest averaged probability), ``chance`` (1/N),
        ``n_candidates`` and ``n_windows``; its params hold the resolved ``model_path``, ``candidates``,
        ``candidate_source``, ``frame_indices`` and ``video_source``. ``"not_applicable"`` without a
        prompt or without anything to render; ``"unavailable"`` (no values) without weights or packages.
    """
    spec = XCLIP_SCORE
    used: dict[str, Any] = {**spec.params, **params}
    prompt = sample.prompt

    def record(status: Status, reason: str, values: Mapping[str, float | None] | None = None) -> MetricRecord:
        return MetricRecord(
            spec.name, spec.version, sample.id, used, dict(values or {}), status=status, reason=reason
        )

    if not prompt.strip():
        return record("not_applicable", "sample has no prompt")
    if result.render is None and result.human_motion is None:
        return record("not_applicable", "result has no human motion and no render")
    candidates, source = candidate_prompts(prompt, used.get("candidates"), sample.provenance)
    used.update(candidates=candidates, candidate_source=source)
    # Bad window parameters are the caller's error: raise them even where the weights are missing.
    indices = clip_frame_indices(
        result.n_frames,
        used["window"],
        int(used["n_frames"]),
        float(used["frame_sample_rate"]),
        int(used["n_windows"]),
    )
    try:
        _, _, folder = load_xclip(used.get("model_path"))
    except XCLIPUnavailable as error:
        return record("unavailable", str(error))
    clips, video_source = _video_frames(result, sample, indices)
    probabilities = prompt_probabilities(clips, candidates, folder).mean(axis=0)  # mean over windows
    truth = candidates.index(prompt)
    used.update(model_path=str(folder), frame_indices=indices.tolist(), video_source=video_source)
    values = {
        "xclip": float(probabilities[truth]),
        "top1": float(np.argmax(probabilities) == truth),
        "chance": 1.0 / len(candidates),
        "n_candidates": float(len(candidates)),
        "n_windows": float(len(indices)),
    }
    return record("ok", "", values)


def aggregate_xclip(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Means over the ``"ok"`` records of a run (the paper's average X-CLIP score).

    Args:
        records: the run's records (any status).

    Returns:
        ``{xclip, top1, chance}`` means (ratios) and ``n_samples``; None where no record is ok.
    """
    ok = [r for r in records if r.status == "ok"]

    def mean(key: str) -> float | None:
        return float(np.mean([r.values[key] for r in ok])) if ok else None

    return {
        "xclip": mean("xclip"),
        "top1": mean("top1"),
        "chance": mean("chance"),
        "n_samples": float(len(ok)),
    }


XCLIP_SCORE = MetricSpec(
    name="xclip",
    version=1,
    description=(
        "X-CLIP (microsoft/xclip-base-patch32 from a local folder) softmax probability of the sample's "
        "prompt among the candidate prompts (param, else the dataset's, else a built-in list), from 8 "
        "frames at frame sample rate 1.0 of the result's video or of its human and object rendered from "
        "the sample camera; window 'start' (frames 0-7), 'center' or 'multi' (mean). Mean over samples; "
        "'unavailable' without weights."
    ),
    unit="ratio",
    higher_is_better=True,
    requires=("result.human_motion or result.render", "sample.prompt", "sample.camera"),
    params={
        "model_path": None,
        "window": "start",
        "n_windows": 4,
        "n_frames": 8,
        "frame_sample_rate": 1.0,
        "candidates": None,
    },
    evaluate=evaluate_xclip,
    aggregate=aggregate_xclip,
    headline=("xclip",),
    value_units={"n_samples": "count", "n_candidates": "count", "n_windows": "count"},
)
