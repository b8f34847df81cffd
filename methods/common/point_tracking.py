"""Point trackers (DESIGN.md §5): the ``PointTracker`` interface and its offline defaults.

Coordinates are OpenCV image coordinates ``(u, v)`` = (column, row) with pixel centres at integers, so a
point inside the image satisfies ``0 ≤ u ≤ W − 1`` and ``0 ≤ v ≤ H − 1``. A tracker answers for the
frames ``t_src, t_src ± 1, …, t_tgt`` in that order, so ``t_tgt < t_src`` tracks backwards in time.

Two implementations:

- :class:`LucasKanadeTracker`: OpenCV pyramidal Lucas–Kanade chained frame to frame with a per-step
  forward–backward check; the default that runs anywhere.
- :class:`TracksFileTracker`: serves tracks precomputed by another tracker (e.g. CoTracker) from an
  ``.npz`` file (format in its docstring), written for example by :func:`save_tracks_file`.

:class:`OccluderAwareTracker` wraps either: a point is lost from the first frame it comes near an
occluder (the human's mask), since a tracker whose window covers a passing hand follows the hand.

OpenCV is imported inside the functions that need it, so importing this module stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn, Protocol

import numpy as np

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.fileio import atomic_save_npz, load_npz

__all__ = [
    "LucasKanadeTracker",
    "OccluderAwareTracker",
    "PointTracker",
    "TracksFileTracker",
    "dilate_masks",
    "frame_range",
    "sample_track_points",
    "save_tracks_file",
    "to_gray",
]


class PointTracker(Protocol):
    """Track 2D points through a video (DESIGN.md §5)."""

    def track(
        self, video: np.ndarray, points: np.ndarray, t_src: int, t_tgt: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Track ``points`` given at frame ``t_src`` to every frame up to ``t_tgt``.

        Args:
            video: (T, H, W, 3) uint8 RGB frames.
            points: (N, 2) float pixel coordinates (u, v) at frame ``t_src``.
            t_src: query frame.
            t_tgt: last frame; may be smaller than ``t_src`` (backward tracking).

        Returns:
            ``tracks`` (T', N, 2) float64 pixel coordinates for frames ``t_src … t_tgt`` in that order
            (T' = |t_tgt − t_src| + 1; row 0 is frame ``t_src``), and ``visible`` (T', N) bool. Where a
            point is not visible its coordinates carry no information.
        """
        ...


def frame_range(t_src: int, t_tgt: int) -> np.ndarray:
    """The frames ``t_src, t_src ± 1, …, t_tgt`` (inclusive, in tracking order) as an int array."""
    step = 1 if t_tgt >= t_src else -1
    return np.arange(t_src, t_tgt + step, step)


def to_gray(frames: np.ndarray) -> np.ndarray:
    """RGB frames to 8-bit luminance.

    Args:
        frames: (..., H, W, 3) uint8 RGB, or (..., H, W) uint8 already grey (returned as is).

    Returns:
        (..., H, W) uint8.
    """
    import cv2

    frames = np.asarray(frames)
    if frames.ndim >= 3 and frames.shape[-1] == 3:
        flat = frames.reshape((-1,) + frames.shape[-3:])
        gray = np.stack([cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2GRAY) for f in flat])
        return gray.reshape(frames.shape[:-1])
    return frames


def normalise_contrast(gray: np.ndarray, sigma_px: float) -> np.ndarray:
    """Local zero-mean, unit-contrast version of a grey image, as uint8 for OpenCV's Lucas–Kanade.

    ``z = (g − G_σ * g) / sqrt(G_σ * (g − G_σ * g)² + 4)``, stored as ``128 + 40 z`` clipped to 0–255. A
    brightness gain or offset that is smooth over σ cancels (Lucas–Kanade assumes constant brightness;
    a part that turns towards the light brightens by 25 % on the metaworld door, and the chained tracks
    lagged the true motion by 6 %); the + 4 (grey levels²) keeps flat regions from amplifying noise.

    Args:
        gray: (H, W) uint8 grey image.
        sigma_px: σ of the local mean and contrast, pixels.

    Returns:
        (H, W) uint8.
    """
    import cv2

    image = np.asarray(gray, dtype=np.float32)
    mean = cv2.GaussianBlur(image, (0, 0), sigma_px)
    centred = image - mean
    contrast = np.sqrt(cv2.GaussianBlur(centred * centred, (0, 0), sigma_px) + 4.0)
    return np.clip(128.0 + 40.0 * centred / contrast, 0, 255).astype(np.uint8)


def _check_query(video: np.ndarray, points: np.ndarray, t_src: int, t_tgt: int) -> np.ndarray:
    """Validate a ``track`` call; return the points as (N, 2) float64."""
    is_video = isinstance(video, np.ndarray) and video.ndim == 4 and video.shape[-1] == 3
    if not is_video or video.dtype != np.uint8:
        shape = getattr(video, "shape", None)
        raise ValidationError(f"point tracker: 'video' must be (T, H, W, 3) uint8, got {shape}")
    n_frames = video.shape[0]
    for name, t in (("t_src", t_src), ("t_tgt", t_tgt)):
        if not 0 <= int(t) < n_frames:
            raise ValidationError(f"point tracker: '{name}'={t} outside the video's {n_frames} frames")
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValidationError(f"point tracker: 'points' must be (N, 2), got {points.shape}")
    return points


def _inside_image(points: np.ndarray, width: int, height: int) -> np.ndarray:
    """(N,) bool: finite and within the pixel-centre rectangle [0, W−1] × [0, H−1]."""
    finite = np.isfinite(points).all(axis=1)
    with np.errstate(invalid="ignore"):
        return (
            finite
            & (points[:, 0] >= 0) & (points[:, 0] <= width - 1)
            & (points[:, 1] >= 0) & (points[:, 1] <= height - 1)
        )  # fmt: skip


@dataclass(frozen=True)
class LucasKanadeTracker:
    """Pyramidal Lucas–Kanade (OpenCV) chained frame to frame, with a forward–backward check per step.

    At every step t → t ± 1 each still-visible point is tracked forward and the result tracked back;
    the point is lost when either pass fails, the round trip misses its start by more than
    ``fb_threshold_px``, the forward photometric error exceeds ``max_error``, or it leaves the image.
    A lost point stays invisible for the rest of the call (no re-detection here; callers re-seed).

    Two options make long tracks drift less (both off by default):

    - ``normalise_sigma_px``: track on :func:`normalise_contrast` images, so smooth brightness changes
      (shading of a turning part) do not bias the solve;
    - ``keyframe_stride``: frame t is tracked from frame t − stride (the point's position there, the
      initial guess extrapolated from t − 1 and t − 2) instead of from t − 1, so a track is a chain of
      T / stride long steps rather than T short ones; the forward–backward check runs on that step.

    Measured on the metaworld door (ground-truth depth used only to score), tracks on the moving part at
    frame 60 (window 9): median error 1.54 px plain, 0.69 px normalised (σ = 2), 0.54 px normalised with
    stride 10 (90th percentile 4.9 / 4.4 / 3.5 px).

    Attributes:
        win_size: side of the square LK window, pixels.
        levels: pyramid levels including the full-resolution image (OpenCV ``maxLevel = levels − 1``).
        fb_threshold_px: largest forward–backward round-trip error kept, pixels.
        max_error: largest forward LK error kept (OpenCV's mean absolute grey-level difference over the
            window, 0–255 scale); None disables the test.
        max_iterations: LK iterations per pyramid level.
        epsilon: LK stopping threshold on the update, pixels.
        min_eig_threshold: OpenCV ``minEigThreshold``: rejects textureless windows.
        normalise_sigma_px: σ of :func:`normalise_contrast` applied to every frame, pixels; None: raw grey.
        keyframe_stride: frames per tracking step (1: frame to frame).
    """

    win_size: int = 15
    levels: int = 3
    fb_threshold_px: float = 1.0
    max_error: float | None = 30.0
    max_iterations: int = 30
    epsilon: float = 0.01
    min_eig_threshold: float = 1e-4
    normalise_sigma_px: float | None = None
    keyframe_stride: int = 1

    def _flow(
        self, gray_a: np.ndarray, gray_b: np.ndarray, points: np.ndarray, guess: np.ndarray | None = None
    ) -> tuple[np.ndarray, ...]:
        import cv2

        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, self.max_iterations, self.epsilon)
        start = points.astype(np.float32).reshape(-1, 1, 2)
        initial = None if guess is None else guess.astype(np.float32).reshape(-1, 1, 2)
        moved, status, error = cv2.calcOpticalFlowPyrLK(
            gray_a, gray_b, start, initial, winSize=(self.win_size, self.win_size),
            maxLevel=max(self.levels - 1, 0), criteria=criteria, minEigThreshold=self.min_eig_threshold,
            flags=0 if guess is None else cv2.OPTFLOW_USE_INITIAL_FLOW,
        )  # fmt: skip
        return moved.reshape(-1, 2).astype(np.float64), status.reshape(-1).astype(bool), error.reshape(-1)

    def prepare(self, frame: np.ndarray) -> np.ndarray:
        """The image the tracker works on: grey, contrast-normalised when ``normalise_sigma_px`` is set."""
        gray = to_gray(frame)
        return gray if self.normalise_sigma_px is None else normalise_contrast(gray, self.normalise_sigma_px)

    def step(
        self, gray_a: np.ndarray, gray_b: np.ndarray, points: np.ndarray, guess: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Track points one step, from image ``gray_a`` to image ``gray_b``.

        Args:
            gray_a: (H, W) uint8 image the points lie in.
            gray_b: (H, W) uint8 next image (in tracking order).
            points: (N, 2) float pixel coordinates in ``gray_a``.
            guess: (N, 2) initial positions in ``gray_b`` (non-finite rows: start from ``points``), or None.

        Returns:
            (N, 2) float64 positions in ``gray_b`` and (N,) bool: the step passed every check.
        """
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if len(points) == 0:
            return points.copy(), np.zeros(0, dtype=bool)
        height, width = gray_a.shape
        start_ok = _inside_image(points, width, height)
        safe = np.where(start_ok[:, None], points, 0.0)  # OpenCV must not see NaNs
        if guess is not None:
            guess = np.asarray(guess, dtype=np.float64).reshape(-1, 2)
            guess = np.where(_inside_image(guess, width, height)[:, None], guess, safe)
        forward, ok_f, error = self._flow(gray_a, gray_b, safe, guess)
        backward, ok_b, _ = self._flow(gray_b, gray_a, forward, None if guess is None else safe)
        round_trip = np.linalg.norm(backward - safe, axis=1)
        ok = start_ok & ok_f & ok_b & (round_trip <= self.fb_threshold_px)
        ok &= _inside_image(forward, width, height)
        if self.max_error is not None:
            ok &= error <= self.max_error
        return forward, ok

    def track(
        self, video: np.ndarray, points: np.ndarray, t_src: int, t_tgt: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Track ``points`` from frame ``t_src`` to ``t_tgt`` (see :meth:`PointTracker.track`).

        A lost point keeps its last visible position in ``tracks`` (never NaN) and ``visible`` is False
        from the step that lost it on. Points outside the image at ``t_src`` are invisible throughout.
        """
        points = _check_query(video, points, t_src, t_tgt)
        if self.keyframe_stride < 1:
            raise ValidationError(f"LucasKanadeTracker: keyframe_stride {self.keyframe_stride} < 1")
        frames = frame_range(int(t_src), int(t_tgt))
        height, width = video.shape[1:3]
        tracks = np.empty((len(frames), len(points), 2))
        visible = np.zeros((len(frames), len(points)), dtype=bool)
        visible[0] = _inside_image(points, width, height)
        tracks[0] = np.where(visible[0][:, None], points, 0.0)
        images = {0: self.prepare(video[frames[0]])}
        for i in range(1, len(frames)):
            images[i] = self.prepare(video[frames[i]])
            tracks[i] = tracks[i - 1]
            alive = np.flatnonzero(visible[i - 1])
            if len(alive):
                source = max(0, i - self.keyframe_stride)
                guess = None
                if source < i - 1:  # a long step: start from the last position, extrapolated once
                    previous = tracks[max(i - 2, 0), alive]
                    guess = 2 * tracks[i - 1, alive] - previous
                moved, ok = self.step(images[source], images[i], tracks[source, alive], guess)
                tracks[i, alive[ok]] = moved[ok]
                visible[i, alive[ok]] = True
            images.pop(i - self.keyframe_stride, None)  # keep only the frames later steps start from
        return tracks, visible


def dilate_masks(masks: np.ndarray, radius_px: float) -> np.ndarray:
    """Grow every (H, W) mask of a stack by a disc of ``radius_px`` pixels.

    Args:
        masks: (T, H, W) bool.
        radius_px: disc radius, pixels (≤ 0: a bool copy).

    Returns:
        (T, H, W) bool.
    """
    import cv2

    masks = np.asarray(masks, dtype=bool)
    radius = int(np.ceil(radius_px))
    if radius <= 0:
        return masks.copy()
    offsets = np.arange(-radius, radius + 1)
    disc = (np.hypot(offsets[:, None], offsets[None, :]) <= radius_px).astype(np.uint8)
    return np.stack([cv2.dilate(m.astype(np.uint8), disc).astype(bool) for m in masks])


class OccluderAwareTracker:
    """A :class:`PointTracker` whose points are lost from the first frame they come near an occluder.

    Beyond the paper, for videos with a person in front of the object. The object's tracks start on
    the observed object mask, but a hand or arm that passes over a point takes the tracker's window
    with it: the point then follows the hand, and on the way back nothing tells where on the object it
    was. So a point is visible only while it has stayed at least ``margin_px`` from every occluder pixel
    (the occluder masks grown by ``margin_px``) in every answered frame since ``t_src``; from the first
    frame it comes closer it is invisible for the rest of the call, like a point the tracker lost.
    Callers re-seed (:class:`~arthoi_bench.methods.arthoi.track_refresh.TrackRefresher`) as for any loss.

    Args:
        tracker: the tracker wrapped.
        occluders: (T, H, W) bool occluder masks of the whole video (e.g. ``sample.masks.human``).
        margin_px: clearance a point keeps from the occluders, pixels. Half the tracker's window would
            keep the window clear of them, but ends too many tracks on a small object a person stands
            in front of; the method's default is 3 px (``FlowSegmentationConfig.occluder_margin_px``).
    """

    def __init__(self, tracker: PointTracker, occluders: np.ndarray, margin_px: float) -> None:
        occluders = np.asarray(occluders, dtype=bool)
        if occluders.ndim != 3:
            raise ValidationError(f"OccluderAwareTracker: occluders must be (T, H, W), got {occluders.shape}")
        self.tracker = tracker
        self.margin_px = float(margin_px)
        self.blocked = dilate_masks(occluders, self.margin_px)

    def __getattr__(self, name: str) -> object:  # win_size, prepare, … of the wrapped tracker
        if name == "tracker":
            raise AttributeError(name)
        return getattr(self.tracker, name)

    def near_occluder(self, tracks: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """(T', N) bool: each tracked position lies on the grown occluder mask of its frame.

        Args:
            tracks: (T', N, 2) pixel positions (u, v) in ``frames``; non-finite rows count as not near.
            frames: (T',) frame index of each row.
        """
        tracks = np.asarray(tracks, dtype=np.float64)
        height, width = self.blocked.shape[1:]
        finite = np.isfinite(tracks).all(axis=-1)
        pixel = np.rint(np.where(finite[..., None], tracks, 0.0)).astype(np.int64)
        cols = np.clip(pixel[..., 0], 0, width - 1)
        rows = np.clip(pixel[..., 1], 0, height - 1)
        return finite & self.blocked[np.asarray(frames)[:, None], rows, cols]

    def track(
        self, video: np.ndarray, points: np.ndarray, t_src: int, t_tgt: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Track with the wrapped tracker, then drop each point from its first frame near an occluder."""
        if len(self.blocked) != len(video):
            raise ValidationError(
                f"OccluderAwareTracker: {len(self.blocked)} occluder masks for a video of {len(video)} frames"
            )
        tracks, visible = self.tracker.track(video, points, t_src, t_tgt)
        near = self.near_occluder(tracks, frame_range(int(t_src), int(t_tgt)))
        return tracks, visible & ~np.logical_or.accumulate(near & visible, axis=0)


def sample_track_points(
    mask: np.ndarray,
    image: np.ndarray,
    max_points: int,
    min_distance: float = 3.0,
    rng: np.random.Generator | None = None,
    erode_px: int = 2,
    quality_level: float = 0.01,
    block_size: int = 3,
    fill: bool = True,
) -> np.ndarray:
    """Points worth tracking inside a mask: ``cv2.goodFeaturesToTrack`` restricted to the mask.

    The mask is eroded by ``erode_px`` first so that points do not sit on the silhouette, where the LK
    window straddles two surfaces; if the erosion leaves nothing (a thin part) the mask is used as is.
    The detector only keeps local maxima of the Shi–Tomasi response, which on smooth texture at low
    resolution yields far fewer points than the region can carry; with ``fill`` the rest is topped up
    greedily with the strongest remaining pixels of the same response (min eigenvalue of the structure
    tensor, which is what conditions the LK solve), still ``min_distance`` apart.

    Args:
        mask: (H, W) bool region.
        image: (H, W, 3) uint8 RGB or (H, W) uint8 grey.
        max_points: at most this many points.
        min_distance: smallest distance between returned points, pixels.
        rng: None → the ``max_points`` strongest points (deterministic). A generator → up to
            4 × ``max_points`` points are detected and ``max_points`` of them drawn at random, which
            spreads points over weaker texture too (reproducible for a seeded generator).
        erode_px: erosion radius of the mask, pixels.
        quality_level: OpenCV ``qualityLevel``: weakest response kept, as a fraction of the strongest.
        block_size: OpenCV ``blockSize`` of the structure tensor.
        fill: top up with non-maximal pixels when the detector finds too few.

    Returns:
        (N, 2) float64 pixel coordinates (u, v), N ≤ ``max_points`` (0 when the mask is empty or flat);
        detector corners first, strongest first.
    """
    import cv2

    mask = np.asarray(mask, dtype=bool)
    gray = to_gray(np.asarray(image))
    if gray.shape != mask.shape:
        raise ValidationError(f"sample_track_points: image {gray.shape} and mask {mask.shape} differ in size")
    if max_points <= 0 or not mask.any():
        return np.zeros((0, 2))
    region = mask.astype(np.uint8)
    if erode_px > 0:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * erode_px + 1, 2 * erode_px + 1))
        eroded = cv2.erode(region, kernel)
        region = eroded if eroded.any() else region
    n_detect = max_points if rng is None else 4 * max_points
    corners = cv2.goodFeaturesToTrack(
        gray, maxCorners=int(n_detect), qualityLevel=quality_level, minDistance=float(min_distance),
        mask=region, blockSize=block_size,
    )  # fmt: skip
    corners = np.zeros((0, 2)) if corners is None else corners.reshape(-1, 2).astype(np.float64)
    if fill and len(corners) < n_detect:
        corners = _fill_points(
            gray, region.astype(bool), corners, n_detect, min_distance, quality_level, block_size
        )
    if rng is not None and len(corners) > max_points:
        corners = corners[np.sort(rng.choice(len(corners), size=max_points, replace=False))]
    return corners


def _fill_points(
    gray: np.ndarray,
    region: np.ndarray,
    corners: np.ndarray,
    n_max: int,
    min_distance: float,
    quality_level: float,
    block_size: int,
) -> np.ndarray:
    """Greedily add the strongest pixels of ``region`` at least ``min_distance`` from every chosen point."""
    import cv2

    response = cv2.cornerMinEigenVal(gray, block_size, ksize=3)
    if not region.any() or response[region].max() <= 0:
        return corners
    height, width = gray.shape
    reach = max(int(np.ceil(min_distance)) - 1, 0)
    offsets = np.arange(-reach, reach + 1)
    disk = np.hypot(offsets[:, None], offsets[None, :]) < min_distance  # pixels too close to a point
    blocked = np.zeros((height + 2 * reach, width + 2 * reach), dtype=bool)  # padded by ``reach``

    def block(u: int, v: int) -> None:
        blocked[v : v + 2 * reach + 1, u : u + 2 * reach + 1] |= disk

    for u, v in np.rint(corners).astype(int):
        block(u, v)
    threshold = quality_level * response[region].max()
    candidates = np.flatnonzero(region & (response >= threshold))
    candidates = candidates[np.argsort(-response.reshape(-1)[candidates], kind="stable")]
    added = []
    for index in candidates:
        if len(corners) + len(added) >= n_max:
            break
        v, u = divmod(int(index), width)
        if blocked[v + reach, u + reach]:
            continue
        added.append((u, v))
        block(u, v)
    if not added:
        return corners
    return np.concatenate([corners, np.asarray(added, dtype=np.float64)])


def save_tracks_file(
    path: Path, tracks: np.ndarray, visible: np.ndarray, query_points: np.ndarray, query_frame: int
) -> None:
    """Write tracks in the format :class:`TracksFileTracker` reads (atomic, compressed ``.npz``).

    Args:
        path: output ``.npz`` path.
        tracks: (T, N, 2) float pixel coordinates for every frame of the video.
        visible: (T, N) bool.
        query_points: (N, 2) float pixel coordinates at ``query_frame``.
        query_frame: frame index of the queries.
    """
    atomic_save_npz(
        Path(path),
        {
            "tracks": np.asarray(tracks, dtype=np.float32),
            "visible": np.asarray(visible, dtype=bool),
            "query_points": np.asarray(query_points, dtype=np.float32),
            "query_frame": np.asarray(int(query_frame), dtype=np.int64),
        },
    )


class TracksFileTracker:
    """Serve precomputed tracks (e.g. CoTracker's) from an ``.npz`` file.

    File format (``np.load(..., allow_pickle=False)``; extra arrays are ignored):

    - ``tracks``: (T, N, 2) float, pixel coordinates (u, v) with integer pixel centres, for **every**
      frame of the video; may be NaN where the point is not visible.
    - ``visible``: (T, N) bool (or 0/1 integers).
    - ``query_points``: (N, 2) float, where each point was queried, at frame ``query_frame``.
    - ``query_frame``: integer scalar in [0, T).

    :meth:`track` matches each requested point to a file point: at ``t_src == query_frame`` against
    ``query_points``, otherwise against the file's visible positions at ``t_src``; the nearest one within
    ``match_tolerance_px`` is served, and a point without a match raises :class:`ValidationError` (a
    file cannot answer a query it was not computed for).
    """

    def __init__(self, path: Path | str, match_tolerance_px: float = 0.5) -> None:
        """Read and check the file.

        Args:
            path: the ``.npz`` file.
            match_tolerance_px: largest distance between a requested point and the file's point, pixels.

        Raises:
            ValidationError: missing, corrupt or inconsistent file (the message names file and field).
        """
        self.path = Path(path)
        self.match_tolerance_px = float(match_tolerance_px)
        arrays = load_npz(self.path)
        for name in ("tracks", "visible", "query_points", "query_frame"):
            if name not in arrays:
                raise ValidationError(f"{self.path}: tracks file lacks field '{name}' (has {sorted(arrays)})")
        tracks, visible = arrays["tracks"], arrays["visible"]
        query_points, query_frame = arrays["query_points"], arrays["query_frame"]
        if tracks.ndim != 3 or tracks.shape[2] != 2 or tracks.dtype.kind != "f":
            self._fail("tracks", f"must be (T, N, 2) float, got {tracks.shape} {tracks.dtype}")
        n_frames, n_points = tracks.shape[:2]
        if visible.shape != (n_frames, n_points) or visible.dtype.kind not in "biu":
            self._fail("visible", f"must be (T, N) = {(n_frames, n_points)} bool, got {visible.shape}")
        if query_points.shape != (n_points, 2) or query_points.dtype.kind != "f":
            self._fail("query_points", f"must be (N, 2) = {(n_points, 2)} float, got {query_points.shape}")
        if not np.isfinite(query_points).all():
            self._fail("query_points", "contains non-finite values")
        scalar_int = query_frame.ndim == 0 and query_frame.dtype.kind in "iu"
        if not scalar_int or not 0 <= int(query_frame) < n_frames:
            self._fail("query_frame", f"must be an integer scalar in [0, {n_frames}), got {query_frame!r}")
        visible = visible.astype(bool)
        if not np.isfinite(tracks[visible]).all():
            self._fail("tracks", "has non-finite coordinates where 'visible' is true")
        # Invisible coordinates carry no information; zero them so no NaN reaches a caller.
        self.tracks = np.where(visible[..., None] & np.isfinite(tracks), tracks, 0.0).astype(np.float64)
        self.visible = visible
        self.query_points = query_points.astype(np.float64)
        self.query_frame = int(query_frame)

    def _fail(self, name: str, problem: str) -> NoReturn:
        raise ValidationError(f"{self.path}: field '{name}' {problem}")

    @property
    def n_frames(self) -> int:
        """Number of frames T the file covers."""
        return int(self.tracks.shape[0])

    def track(
        self, video: np.ndarray, points: np.ndarray, t_src: int, t_tgt: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Serve the file's tracks of ``points`` for frames ``t_src … t_tgt`` (see ``PointTracker.track``).

        Raises:
            ValidationError: the video's frame count differs from the file's, or a point has no match.
        """
        from scipy.spatial import cKDTree

        points = _check_query(video, points, t_src, t_tgt)
        if video.shape[0] != self.n_frames:
            raise ValidationError(
                f"{self.path}: field 'tracks' covers {self.n_frames} frames, the video has {video.shape[0]}"
            )
        if int(t_src) == self.query_frame:
            candidates = np.arange(len(self.query_points))
            reference = self.query_points
        else:
            candidates = np.flatnonzero(self.visible[t_src])
            reference = self.tracks[t_src, candidates]
        if len(points) == 0:
            index = np.zeros(0, dtype=int)
        else:
            if len(candidates) == 0:
                raise ValidationError(f"{self.path}: no track is visible at frame {t_src} to match the query")
            distance, nearest = cKDTree(reference).query(points)
            missing = np.flatnonzero(distance > self.match_tolerance_px)
            if len(missing):
                raise ValidationError(
                    f"{self.path}: {len(missing)} of {len(points)} requested points at frame {t_src} have "
                    f"no track within {self.match_tolerance_px} px (first: {points[missing[0]].tolist()})"
                )
            index = candidates[nearest]
        frames = frame_range(int(t_src), int(t_tgt))
        return self.tracks[frames][:, index].copy(), self.visible[frames][:, index].copy()
