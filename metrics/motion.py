"""Motion metrics of the human: smoothness and foot sliding (paper §4.1), and CHOIS's foot sliding.

Each metric is a pure function on arrays (``smoothness``, ``foot_sliding``, ``foot_sliding_chois``), a
function on an :class:`~arthoi_bench.metrics.sequence.InteractionSequence` and a :class:`MetricSpec`.
Inputs are world z-up metres (docs/conventions.md). The paper measures at 30 fps and its sliding
threshold is per frame, so every metric here first resamples the joints to ``target_fps`` (30) by
linear interpolation in time; records hold SI values (m, m/s, m/s², ratios, counts).

Displacement accounting (both foot-sliding metrics, as CHOIS does it): displacement ``t`` is the
horizontal (xy) move of a joint from frame ``t`` to ``t + 1`` (``t = 0 … T−2``), and it counts as a
contact displacement when the joint's height above the floor *at frame t* is strictly below the
joint's threshold. Counts are over (joint, displacement) pairs of the four :data:`FOOT_JOINTS`.
See docs/metrics.md for the definitions and their sources.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from arthoi_bench.api import HOIResult, MetricRecord, MetricSpec, Sample, ValidationError
from arthoi_bench.body import CANONICAL_JOINTS, FOOT_JOINTS
from arthoi_bench.metrics.sequence import InteractionSequence, build_sequence

#: The paper evaluates motion at 30 fps (§4.1, "Motion Smoothness").
PAPER_FPS = 30.0
#: Contact heights of the foot joints (CHOIS's H_ankle / H_toe; the paper gives none), metres.
ANKLE_CONTACT_HEIGHT_M = 0.08
TOE_CONTACT_HEIGHT_M = 0.04
#: The paper's sliding threshold: a contact displacement longer than this slides (m per frame at 30 fps).
SLIDING_THRESHOLD_M = 0.001
#: Toe bases whose low heights estimate the floor when ``floor="estimate"``.
TOE_JOINTS: tuple[str, ...] = ("left_foot", "right_foot")


# --------------------------------------------------------------------------------------- resampling
def resample_to_fps(positions: np.ndarray, fps: float, target_fps: float | None) -> np.ndarray:
    """Resample a trajectory to ``target_fps`` by linear interpolation in time.

    Output frame ``k`` lies at time ``k / target_fps`` (frame 0 stays at time 0) for every ``k`` whose
    time is within the input's span ``(T − 1) / fps``; the last input frame is kept only when it falls
    on the new grid.

    Args:
        positions: (T, ...) float positions sampled at ``fps`` (frame t at time t / fps).
        fps: input frame rate (frames per second).
        target_fps: output frame rate; None (or equal to ``fps``) returns the input unchanged.

    Returns:
        (T', ...) float64 positions at ``target_fps``.
    """
    positions = np.asarray(positions, dtype=np.float64)
    n_frames = positions.shape[0]
    if target_fps is None or abs(fps - target_fps) < 1e-9 or n_frames < 2:
        return positions
    duration = (n_frames - 1) / fps
    # The epsilon keeps a last frame that lands on the grid up to rounding (e.g. 60 → 30 fps).
    n_out = int(np.floor(duration * target_fps + 1e-9)) + 1
    source = np.minimum(np.arange(n_out) * (fps / target_fps), n_frames - 1)
    lower = np.minimum(np.floor(source).astype(np.int64), n_frames - 2)
    frac = (source - lower).reshape((-1,) + (1,) * (positions.ndim - 1))
    return positions[lower] * (1.0 - frac) + positions[lower + 1] * frac


def _effective_fps(fps: float, target_fps: float | None) -> float:
    return float(fps if target_fps is None else target_fps)


# --------------------------------------------------------------------------------------- smoothness
def smoothness(
    joints: np.ndarray, fps: float, target_fps: float | None = PAPER_FPS
) -> dict[str, float | None]:
    """Standard deviation of joint speeds and mean acceleration magnitude (paper §4.1).

    Speeds are ``‖x_j(t+1) − x_j(t)‖ · fps`` for every joint j and frame pair t after resampling; the
    standard deviation (population, ddof = 0) is taken over all (frame, joint) speeds together.

    Args:
        joints: (T, J, 3) float joint positions, metres.
        fps: frame rate of ``joints``.
        target_fps: resample to this rate first (paper: 30); None keeps ``fps``.

    Returns:
        ``speed_std`` (m/s), ``mean_speed`` (m/s), ``mean_acceleration`` (m/s², mean of
        ``‖x(t+1) − 2x(t) + x(t−1)‖ · fps²``; None with fewer than 3 frames) and ``n_frames`` (T' after
        resampling). ``speed_std`` and ``mean_speed`` are None with fewer than 2 frames.
    """
    positions = resample_to_fps(joints, fps, target_fps)
    rate = _effective_fps(fps, target_fps)
    n_frames = positions.shape[0]
    out: dict[str, float | None] = {
        "speed_std": None, "mean_speed": None, "mean_acceleration": None, "n_frames": float(n_frames)
    }  # fmt: skip
    if n_frames >= 2:
        speeds = np.linalg.norm(np.diff(positions, axis=0), axis=-1) * rate
        out["speed_std"] = float(speeds.std())
        out["mean_speed"] = float(speeds.mean())
    if n_frames >= 3:
        second = positions[2:] - 2.0 * positions[1:-1] + positions[:-2]
        out["mean_acceleration"] = float(np.linalg.norm(second, axis=-1).mean() * rate**2)
    return out


# ------------------------------------------------------------------------------------- foot sliding
def _foot_thresholds(contact_heights: Sequence[float]) -> np.ndarray:
    thresholds = np.asarray(contact_heights, dtype=np.float64)
    if thresholds.shape != (len(FOOT_JOINTS),):
        raise ValidationError(
            f"foot sliding: {thresholds.shape} contact heights, need one per foot joint {FOOT_JOINTS}"
        )
    return thresholds


def _foot_displacements(
    foot_positions: np.ndarray, fps: float, floor_height: float, target_fps: float | None
) -> tuple[np.ndarray, np.ndarray, int]:
    """Horizontal displacements (T'−1, 4), heights at each displacement's start (T'−1, 4), and T'."""
    positions = resample_to_fps(foot_positions, fps, target_fps)
    if positions.ndim != 3 or positions.shape[1:] != (len(FOOT_JOINTS), 3):
        raise ValidationError(f"foot sliding: foot positions have shape {positions.shape}, need (T, 4, 3)")
    displacement = np.linalg.norm(positions[1:, :, :2] - positions[:-1, :, :2], axis=-1)
    height = positions[:-1, :, 2] - floor_height
    return displacement, height, positions.shape[0]


def foot_sliding(
    foot_positions: np.ndarray,
    fps: float,
    floor_height: float,
    contact_heights: Sequence[float] = (ANKLE_CONTACT_HEIGHT_M, TOE_CONTACT_HEIGHT_M) * 2,
    sliding_threshold: float = SLIDING_THRESHOLD_M,
    target_fps: float | None = PAPER_FPS,
) -> dict[str, float | None]:
    """The paper's foot sliding: (sliding / contact displacements) × mean sliding distance (§4.1).

    A (joint, displacement) pair is in contact when the joint's height above the floor at the
    displacement's first frame is below its contact height; a contact pair slides when its horizontal
    displacement exceeds ``sliding_threshold``. The value equals the summed sliding distance divided by
    the number of contact pairs; it is 0 when no pair slides, including when no foot touches the floor
    (``n_contact_pairs`` says which).

    Args:
        foot_positions: (T, 4, 3) float positions of :data:`FOOT_JOINTS` (left ankle, left toe base,
            right ankle, right toe base), world z-up metres.
        fps: frame rate of ``foot_positions``.
        floor_height: the floor plane z, metres.
        contact_heights: (4,) contact height of each foot joint, metres (default 0.08 ankles, 0.04 toes).
        sliding_threshold: metres per (resampled) frame; the paper's 0.001.
        target_fps: resample to this rate first (the paper's threshold is per frame at 30 fps).

    Returns:
        ``foot_sliding`` (m), ``sliding_ratio`` (sliding / contact pairs, None without contact),
        ``mean_sliding_distance`` (m, None without sliding), ``contact_ratio`` (contact / all pairs),
        ``n_pairs``, ``n_contact_pairs``, ``n_sliding_pairs`` (counts).
    """
    thresholds = _foot_thresholds(contact_heights)
    displacement, height, _ = _foot_displacements(foot_positions, fps, floor_height, target_fps)
    contact = height < thresholds
    sliding = contact & (displacement > sliding_threshold)
    n_pairs, n_contact, n_sliding = displacement.size, int(contact.sum()), int(sliding.sum())
    mean_sliding = float(displacement[sliding].mean()) if n_sliding else None
    ratio = n_sliding / n_contact if n_contact else None
    return {
        "foot_sliding": ratio * mean_sliding if (ratio is not None and mean_sliding is not None) else 0.0,
        "sliding_ratio": ratio,
        "mean_sliding_distance": mean_sliding,
        "contact_ratio": n_contact / n_pairs if n_pairs else None,
        "n_pairs": float(n_pairs),
        "n_contact_pairs": float(n_contact),
        "n_sliding_pairs": float(n_sliding),
    }


def chois_contact_weight(height: np.ndarray | float, contact_height: float) -> np.ndarray:
    """CHOIS's height weight ``2 − 2^(h / H)``: 1 on the floor, 0 at ``H``, above 1 below the floor."""
    return 2.0 - np.power(2.0, np.asarray(height, dtype=np.float64) / contact_height)


def foot_sliding_chois(
    foot_positions: np.ndarray,
    fps: float,
    floor_height: float,
    contact_heights: Sequence[float] = (ANKLE_CONTACT_HEIGHT_M, TOE_CONTACT_HEIGHT_M) * 2,
    target_fps: float | None = PAPER_FPS,
) -> dict[str, float | None]:
    """CHOIS's foot sliding: height-weighted horizontal displacement per frame, mean over four joints.

    Per joint j: ``FS_j = (1 / T') Σ_t d_j(t) · (2 − 2^(h_j(t)/H_j)) · [h_j(t) < H_j]`` over the
    displacements t = 0 … T'−2, with h_j(t) the height at frame t. CHOIS divides by the frame count T'
    (not T'−1) and prints millimetres; here the value stays in metres per frame.

    Args:
        foot_positions: (T, 4, 3) float positions of :data:`FOOT_JOINTS`, world z-up metres.
        fps: frame rate of ``foot_positions``.
        floor_height: the floor plane z, metres.
        contact_heights: (4,) H of each foot joint, metres (CHOIS: 0.08 ankles, 0.04 toes).
        target_fps: resample to this rate first (CHOIS data is 30 fps).

    Returns:
        ``foot_sliding`` (m per frame, the mean over the four joints) and one value per foot joint
        name (m per frame).
    """
    thresholds = _foot_thresholds(contact_heights)
    displacement, height, n_frames = _foot_displacements(foot_positions, fps, floor_height, target_fps)
    contact = height < thresholds
    weighted = np.where(contact, displacement * chois_contact_weight(height, thresholds), 0.0)
    per_joint = weighted.sum(axis=0) / n_frames
    out: dict[str, float | None] = {"foot_sliding": float(per_joint.mean())}
    out.update({name: float(v) for name, v in zip(FOOT_JOINTS, per_joint, strict=True)})
    return out


def estimate_floor_height(toe_positions: np.ndarray, percentile: float = 5.0) -> float:
    """Floor height from the toe bases: a low percentile of their heights over all frames.

    A planted toe base is the lowest joint of a standing body and is still most of the time, so a low
    percentile finds its resting height while ignoring a few frames that dip through the floor. The
    toe joint sits a few cm above the sole, so heights measured from this floor start at 0 for a
    planted toe (ours; CHOIS clusters toe heights instead).

    Args:
        toe_positions: (T, N, 3) float positions of the toe joints, world z-up metres.
        percentile: in [0, 100].

    Returns:
        The floor z, metres.
    """
    return float(np.percentile(np.asarray(toe_positions)[..., 2], percentile))


# ------------------------------------------------------------------------- on an InteractionSequence
def _joint_indices(sequence: InteractionSequence, names: Sequence[str]) -> list[int]:
    missing = [n for n in names if n not in sequence.joint_names]
    if missing:
        raise ValidationError(f"interaction sequence has no joints {missing}")
    return [sequence.joint_names.index(n) for n in names]


def sequence_floor_height(
    sequence: InteractionSequence, floor: str = "given", percentile: float = 5.0
) -> float:
    """The floor the foot metrics use: ``"given"`` (``sequence.floor_height``) or ``"estimate"``."""
    if floor == "given":
        return float(sequence.floor_height)
    if floor == "estimate":
        return estimate_floor_height(sequence.joints[:, _joint_indices(sequence, TOE_JOINTS)], percentile)
    raise ValidationError(f"foot sliding: param floor must be 'given' or 'estimate', got {floor!r}")


def sequence_smoothness(
    sequence: InteractionSequence, target_fps: float | None = PAPER_FPS
) -> dict[str, float | None]:
    """:func:`smoothness` of all canonical joints of a sequence."""
    joints = sequence.joints[:, _joint_indices(sequence, CANONICAL_JOINTS)]
    return smoothness(joints, sequence.fps, target_fps)


def sequence_foot_sliding(
    sequence: InteractionSequence, params: Mapping[str, Any], variant: str = "paper"
) -> dict[str, float | None]:
    """:func:`foot_sliding` (``variant="paper"``) or :func:`foot_sliding_chois` (``"chois"``) of a sequence.

    Args:
        sequence: the interaction sequence.
        params: ``ankle_height_m``, ``toe_height_m``, ``target_fps``, ``floor`` (``"given"`` or
            ``"estimate"``), ``floor_percentile`` and, for the paper variant, ``sliding_threshold_m``.
        variant: ``"paper"`` or ``"chois"``.

    Returns:
        The pure function's values plus ``floor_height`` (m, the floor used).
    """
    floor = sequence_floor_height(sequence, params["floor"], params["floor_percentile"])
    feet = sequence.joints[:, _joint_indices(sequence, FOOT_JOINTS)]
    heights = (params["ankle_height_m"], params["toe_height_m"]) * 2  # FOOT_JOINTS: ankle, toe, ankle, toe
    if variant == "paper":
        out = foot_sliding(
            feet, sequence.fps, floor, heights, params["sliding_threshold_m"], params["target_fps"]
        )
    elif variant == "chois":
        out = foot_sliding_chois(feet, sequence.fps, floor, heights, params["target_fps"])
    else:
        raise ValueError(f"unknown foot-sliding variant {variant!r}")
    out["floor_height"] = floor
    return out


# ------------------------------------------------------------------------------------- metric specs
def _sequence_or_record(
    spec: MetricSpec, result: HOIResult, sample: Sample, params: Mapping[str, Any]
) -> InteractionSequence | MetricRecord:
    if result.human_motion is None:
        return MetricRecord(
            spec.name, spec.version, sample.id, dict(params), status="not_applicable",
            reason="result has no human motion",
        )  # fmt: skip
    return build_sequence(result, sample)


def _sample_means(records: Sequence[MetricRecord], keys: Sequence[str]) -> dict[str, float | None]:
    """Mean over the ``"ok"`` records of each per-sample value (records where it is None are skipped)."""
    out: dict[str, float | None] = {}
    for key in keys:
        values = [r.values[key] for r in records if r.status == "ok" and r.values.get(key) is not None]
        out[key] = float(np.mean(values)) if values else None
    return out


def evaluate_smoothness(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """Smoothness of the result's human motion (all canonical joints, resampled to ``target_fps``).

    Args:
        result: the method's output (needs ``human_motion``).
        sample: the sample (object, floor, fps).
        params: ``target_fps`` (default 30; None keeps the result's rate).

    Returns:
        A record with the values of :func:`smoothness`; not applicable without human motion or with
        fewer than 2 frames at ``target_fps``.
    """
    params = {**SMOOTHNESS.params, **params}
    sequence = _sequence_or_record(SMOOTHNESS, result, sample, params)
    if isinstance(sequence, MetricRecord):
        return sequence
    values = sequence_smoothness(sequence, params["target_fps"])
    if values["speed_std"] is None:
        return MetricRecord(
            SMOOTHNESS.name, SMOOTHNESS.version, sample.id, params, status="not_applicable",
            reason=f"fewer than 2 frames at {params['target_fps']} fps",
        )  # fmt: skip
    return MetricRecord(SMOOTHNESS.name, SMOOTHNESS.version, sample.id, params, values)


def aggregate_smoothness(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Mean over samples of the per-sample values (each sequence counts once, whatever its length).

    Args:
        records: the run's records (only ``"ok"`` ones count).

    Returns:
        {speed_std (m/s), mean_speed (m/s), mean_acceleration (m/s²)}, None when no record is ok.
    """
    return _sample_means(records, ("speed_std", "mean_speed", "mean_acceleration"))


def _evaluate_foot(
    spec: MetricSpec, variant: str, result: HOIResult, sample: Sample, params: Mapping[str, Any]
) -> MetricRecord:
    params = {**spec.params, **params}
    sequence = _sequence_or_record(spec, result, sample, params)
    if isinstance(sequence, MetricRecord):
        return sequence
    values = sequence_foot_sliding(sequence, params, variant)
    return MetricRecord(spec.name, spec.version, sample.id, params, values)


def evaluate_foot_sliding(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """The paper's foot sliding of the result's human motion (:func:`foot_sliding`).

    Args:
        result: the method's output (needs ``human_motion``).
        sample: the sample (floor, object).
        params: see :data:`FOOT_SLIDING` ``.params``.

    Returns:
        A record with the values of :func:`foot_sliding` and ``floor_height``.
    """
    return _evaluate_foot(FOOT_SLIDING, "paper", result, sample, params)


def evaluate_foot_sliding_chois(result: HOIResult, sample: Sample, params: Mapping[str, Any]) -> MetricRecord:
    """CHOIS's foot sliding of the result's human motion (:func:`foot_sliding_chois`).

    Args:
        result: the method's output (needs ``human_motion``).
        sample: the sample (floor, object).
        params: see :data:`FOOT_SLIDING_CHOIS` ``.params``.

    Returns:
        A record with the values of :func:`foot_sliding_chois` and ``floor_height``.
    """
    return _evaluate_foot(FOOT_SLIDING_CHOIS, "chois", result, sample, params)


def aggregate_foot_sliding(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Mean over samples of the per-sample values (each sequence counts once).

    Per-sample means rather than pooling all contact pairs of the run: the paper reports one number per
    sequence averaged over sequences, and pooling would let long, mostly standing sequences dominate.

    Args:
        records: the run's records (only ``"ok"`` ones count).

    Returns:
        {foot_sliding (m), sliding_ratio (ratio), mean_sliding_distance (m), contact_ratio (ratio)};
        a value is None when no record defines it.
    """
    return _sample_means(records, ("foot_sliding", "sliding_ratio", "mean_sliding_distance", "contact_ratio"))


def aggregate_foot_sliding_chois(records: Sequence[MetricRecord]) -> dict[str, float | None]:
    """Mean over samples of the per-sample values (CHOIS averages per sequence too).

    Args:
        records: the run's records (only ``"ok"`` ones count).

    Returns:
        {foot_sliding, left_ankle, left_foot, right_ankle, right_foot} in metres per frame.
    """
    return _sample_means(records, ("foot_sliding", *FOOT_JOINTS))


_FOOT_PARAMS: dict[str, Any] = {
    "ankle_height_m": ANKLE_CONTACT_HEIGHT_M,
    "toe_height_m": TOE_CONTACT_HEIGHT_M,
    "target_fps": PAPER_FPS,
    "floor": "given",
    "floor_percentile": 5.0,
}

SMOOTHNESS = MetricSpec(
    name="smoothness",
    version=1,
    description=(
        "Standard deviation of the speeds ‖Δx‖·fps of all canonical body joints over all frames, after "
        "linear resampling to 30 fps (paper §4.1); also the mean acceleration ‖Δ²x‖·fps² in m/s². Mean over "
        "samples."
    ),
    unit="m/s",
    higher_is_better=False,
    requires=("result.human_motion",),
    params={"target_fps": PAPER_FPS},
    evaluate=evaluate_smoothness,
    aggregate=aggregate_smoothness,
    headline=("speed_std", "mean_acceleration"),
    value_units={"mean_acceleration": "m/s^2", "n_frames": "count"},
)

FOOT_SLIDING = MetricSpec(
    name="foot_sliding",
    version=1,
    description=(
        "Paper §4.1 on ankles and toe bases at 30 fps: a joint's displacement from frame t to t+1 is in "
        "contact when its height at t is below 0.08 m (ankle) / 0.04 m (toe) (ours, CHOIS's heights) and "
        "slides when its horizontal length exceeds 0.001 m; value = (sliding / contact joint-displacements) "
        "× mean sliding distance, in m. Mean over samples."
    ),
    unit="m",
    higher_is_better=False,
    requires=("result.human_motion",),
    params={**_FOOT_PARAMS, "sliding_threshold_m": SLIDING_THRESHOLD_M},
    evaluate=evaluate_foot_sliding,
    aggregate=aggregate_foot_sliding,
    headline=("foot_sliding",),
    value_units={
        "sliding_ratio": "ratio",
        "contact_ratio": "ratio",
        "n_pairs": "count",
        "n_contact_pairs": "count",
        "n_sliding_pairs": "count",
    },  # fmt: skip
)

FOOT_SLIDING_CHOIS = MetricSpec(
    name="foot_sliding_chois",
    version=1,
    description=(
        "CHOIS's foot sliding at 30 fps: per foot joint, Σ_t d(t)·(2 − 2^(h(t)/H)) over displacements whose "
        "start height h is below H = 0.08 m (ankle) / 0.04 m (toe), divided by the frame count; mean over "
        "the four joints, in metres per frame (CHOIS prints mm). Mean over samples."
    ),
    unit="m",
    higher_is_better=False,
    requires=("result.human_motion",),
    params=dict(_FOOT_PARAMS),
    evaluate=evaluate_foot_sliding_chois,
    aggregate=aggregate_foot_sliding_chois,
    headline=("foot_sliding",),
)

__all__ = [
    "FOOT_SLIDING",
    "FOOT_SLIDING_CHOIS",
    "SMOOTHNESS",
    "chois_contact_weight",
    "estimate_floor_height",
    "foot_sliding",
    "foot_sliding_chois",
    "resample_to_fps",
    "sequence_foot_sliding",
    "sequence_smoothness",
    "smoothness",
]
