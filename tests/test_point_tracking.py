"""Point trackers: LK accuracy on a known shift, forward-backward rejection, tracks files."""

from __future__ import annotations

import numpy as np
import pytest

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.methods.common.point_tracking import (
    LucasKanadeTracker,
    OccluderAwareTracker,
    TracksFileTracker,
    dilate_masks,
    frame_range,
    normalise_contrast,
    sample_track_points,
    save_tracks_file,
)

HEIGHT, WIDTH = 96, 128
SHIFT = np.array([0.7, -0.4])  # pixels per frame (u, v)


def _texture(u: np.ndarray, v: np.ndarray, seed: int = 0) -> np.ndarray:
    """Band-limited grey texture (plane waves, wavelengths 6–24 px) as uint8 RGB: shifts are exact."""
    rng = np.random.default_rng(seed)
    image = np.zeros(u.shape)
    for _ in range(40):
        direction = rng.standard_normal(2)
        k = 2 * np.pi / rng.uniform(6.0, 24.0) * direction / np.linalg.norm(direction)
        image += np.sin(k[0] * u + k[1] * v + rng.uniform(0, 2 * np.pi))
    grey = np.clip(128 + 110 * np.tanh(image / np.sqrt(20.0)), 0, 255).astype(np.uint8)
    return np.repeat(grey[..., None], 3, axis=-1)


def _shifted_video(n_frames: int) -> np.ndarray:
    v, u = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    return np.stack([_texture(u - t * SHIFT[0], v - t * SHIFT[1]) for t in range(n_frames)])


@pytest.fixture(scope="module")
def video() -> np.ndarray:
    return _shifted_video(6)


@pytest.fixture(scope="module")
def query_points(video) -> np.ndarray:
    inner = np.zeros((HEIGHT, WIDTH), dtype=bool)
    inner[15:-15, 15:-15] = True
    return sample_track_points(inner, video[0], 150, min_distance=5)


def test_frame_range():
    assert frame_range(2, 5).tolist() == [2, 3, 4, 5]
    assert frame_range(5, 2).tolist() == [5, 4, 3, 2]
    assert frame_range(3, 3).tolist() == [3]


def test_lk_recovers_known_shift(video, query_points):
    tracks, visible = LucasKanadeTracker().track(video, query_points, 0, 5)
    assert tracks.shape == (6, len(query_points), 2) and visible.shape == (6, len(query_points))
    assert visible.mean() > 0.95
    expected = query_points[None] + np.arange(6)[:, None, None] * SHIFT
    error = np.linalg.norm(tracks - expected, axis=-1)[visible]
    assert error.max() < 0.1, error.max()


def test_normalise_contrast_cancels_a_brightness_gain(video):
    gray = video[0, :, :, 0]
    darker = np.clip(0.7 * gray.astype(np.float64) + 10, 0, 255).astype(np.uint8)
    a, b = normalise_contrast(gray, 2.0), normalise_contrast(darker, 2.0)
    inner = (slice(8, -8), slice(8, -8))
    assert np.abs(a[inner].astype(int) - b[inner].astype(int)).mean() < 2.0
    raw = np.abs(gray[inner].astype(int) - darker[inner].astype(int)).mean()
    assert raw > 20


def test_normalised_strided_tracks_follow_a_brightening_shift():
    n_frames = 21
    plain = _shifted_video(n_frames).astype(np.float64)
    gain = np.linspace(1.0, 0.6, n_frames)  # the scene darkens by 40 % while it moves
    video = np.clip(plain * gain[:, None, None, None], 0, 255).astype(np.uint8)
    inner = np.zeros((HEIGHT, WIDTH), dtype=bool)
    inner[25:-25, 25:-25] = True
    points = sample_track_points(inner, video[0], 80, min_distance=5)
    expected = points + (n_frames - 1) * SHIFT
    errors = {}
    for name, tracker in {
        "plain": LucasKanadeTracker(win_size=9),
        "normalised": LucasKanadeTracker(win_size=9, normalise_sigma_px=2.0),
        "normalised, stride 5": LucasKanadeTracker(win_size=9, normalise_sigma_px=2.0, keyframe_stride=5),
    }.items():
        tracks, visible = tracker.track(video, points, 0, n_frames - 1)
        assert visible[-1].mean() > 0.9, name
        errors[name] = np.median(np.linalg.norm(tracks[-1] - expected, axis=-1)[visible[-1]])
    # when written: plain 1.86 px, normalised 0.012 px, normalised with stride 5 0.006 px
    assert errors["plain"] > 0.5, errors
    assert errors["normalised"] < 0.1 and errors["normalised, stride 5"] < 0.1, errors
    with pytest.raises(ValidationError, match="keyframe_stride"):
        LucasKanadeTracker(keyframe_stride=0).track(video, points, 0, 3)


def test_lk_tracks_backwards(video, query_points):
    start = query_points + 5 * SHIFT
    tracks, visible = LucasKanadeTracker().track(video, start, 5, 0)
    expected = start[None] - np.arange(6)[:, None, None] * SHIFT
    assert visible[-1].mean() > 0.95
    assert np.linalg.norm(tracks - expected, axis=-1)[visible].max() < 0.1


def test_forward_backward_check_drops_changed_region(video, query_points):
    changed = video[:2].copy()
    box = (slice(30, 70), slice(40, 90))  # rows, columns
    v, u = np.mgrid[box[0], box[1]].astype(np.float64)
    changed[1][box] = _texture(u, v, seed=7)  # new, unrelated content in frame 1
    _, visible = LucasKanadeTracker().track(changed, query_points, 0, 1)
    margin = 8  # the LK window of points near the edge sees both contents
    u0, v0 = query_points[:, 0], query_points[:, 1]
    inside = (v0 > 30 + margin) & (v0 < 70 - margin) & (u0 > 40 + margin) & (u0 < 90 - margin)
    outside = (v0 < 30 - margin) | (v0 > 70 + margin) | (u0 < 40 - margin) | (u0 > 90 + margin)
    assert inside.sum() >= 5 and outside.sum() >= 20
    assert not visible[1, inside].any()
    assert visible[1, outside].mean() > 0.95


def test_dilate_masks_grows_by_a_disc():
    masks = np.zeros((2, 21, 21), dtype=bool)
    masks[0, 10, 10] = True
    grown = dilate_masks(masks, 3.0)
    rows, cols = np.nonzero(grown[0])
    assert np.hypot(rows - 10, cols - 10).max() <= 3.0 + 1e-9 and grown[0].sum() > 25
    assert grown[0, 10, 13] and grown[0, 13, 10] and not grown[0, 10, 14]
    assert not grown[1].any()
    np.testing.assert_array_equal(dilate_masks(masks, 0.0), masks)


def test_occluder_aware_tracker_ends_tracks_that_come_near_the_occluder(video, query_points):
    """A box covers the middle of frames 2–3 only: points that pass near it are lost from then on."""
    occluders = np.zeros(video.shape[:3], dtype=bool)
    occluders[2:4, 40:56, 50:78] = True  # rows 40–55, columns 50–77
    inner = LucasKanadeTracker()
    tracks, visible = inner.track(video, query_points, 0, 5)
    wrapped = OccluderAwareTracker(inner, occluders, margin_px=2.0)
    tracks_o, visible_o = wrapped.track(video, query_points, 0, 5)
    np.testing.assert_array_equal(tracks_o, tracks)  # positions untouched
    # Expected: lost from the first of frames 2, 3 where the tracked position is on the grown box.
    first_near = np.full(len(query_points), 99)
    for t in (3, 2):
        u, v = np.rint(tracks[t, :, 0]).astype(int), np.rint(tracks[t, :, 1]).astype(int)
        gap_u, gap_v = np.maximum.reduce([50 - u, 0 * u, u - 77]), np.maximum.reduce([40 - v, 0 * v, v - 55])
        on_box = (np.hypot(gap_u, gap_v) <= 2.0) & visible[t]
        first_near[on_box] = t
    near = first_near < 99
    assert near.sum() >= 5 and (~near).sum() >= 50
    expected = visible & (np.arange(6)[:, None] < first_near[None])
    np.testing.assert_array_equal(visible_o, expected)  # and never back, though the box left
    # Backwards tracking reads the occluders of the frames it answers (5, 4, 3, 2, …).
    _, back = wrapped.track(video, tracks[5], 5, 0)
    _, back_inner = inner.track(video, tracks[5], 5, 0)
    assert not back[3:, near].any() and back_inner[3:, near].mean() > 0.8
    assert wrapped.win_size == inner.win_size  # the wrapped tracker's settings show through
    with pytest.raises(ValidationError, match="occluder masks for a video"):
        wrapped.track(video[:4], query_points, 0, 3)
    with pytest.raises(ValidationError, match=r"\(T, H, W\)"):
        OccluderAwareTracker(inner, occluders[0], 2.0)


def test_points_leaving_the_image_stay_lost():
    video = _shifted_video(12)
    points = np.array([[WIDTH - 4.0, 48.0], [60.0, 3.0], [60.0, 48.0], [-1.0, 10.0], [np.nan, 5.0]])
    tracks, visible = LucasKanadeTracker().track(video, points, 0, 11)
    assert not visible[:, 3:].any()  # outside or NaN from the start
    assert visible[:, 2].all()
    for i in (0, 1):  # leaves through the right / top edge
        lost = np.flatnonzero(~visible[:, i])
        assert len(lost) and (np.diff(visible[:, i].astype(int)) <= 0).all()  # never comes back
        assert (tracks[visible[:, i], i, 0] <= WIDTH - 1).all() and (tracks[visible[:, i], i, 1] >= 0).all()
    assert np.isfinite(tracks).all()


def test_sample_track_points_respects_mask_and_spacing(video):
    mask = np.zeros((HEIGHT, WIDTH), dtype=bool)
    mask[20:60, 30:90] = True
    points = sample_track_points(mask, video[0], 200, min_distance=3, erode_px=2)
    assert 50 < len(points) <= 200
    u, v = points[:, 0], points[:, 1]
    assert (u >= 32).all() and (u <= 87).all() and (v >= 22).all() and (v <= 57).all()  # eroded by 2
    gaps = np.linalg.norm(points[:, None] - points[None], axis=-1) + np.eye(len(points)) * 1e9
    assert gaps.min() >= 3 - 1e-9
    again = sample_track_points(mask, video[0], 200, min_distance=3, erode_px=2)
    np.testing.assert_array_equal(points, again)
    drawn = sample_track_points(mask, video[0], 40, 3, rng=np.random.default_rng(1))
    assert len(drawn) == 40
    again = sample_track_points(mask, video[0], 40, 3, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(drawn, again)
    assert sample_track_points(np.zeros_like(mask), video[0], 10).shape == (0, 2)


def test_tracks_file_round_trip(tmp_path, video, query_points):
    tracks, visible = LucasKanadeTracker().track(video, query_points, 0, 5)
    path = tmp_path / "tracks.npz"
    save_tracks_file(path, tracks, visible, query_points, query_frame=0)
    served = TracksFileTracker(path)
    got_tracks, got_visible = served.track(video, query_points[::3], 0, 5)
    np.testing.assert_allclose(got_tracks, tracks[:, ::3], atol=1e-4)  # stored as float32
    np.testing.assert_array_equal(got_visible, visible[:, ::3])
    # A query at another frame is matched against the file's positions there; backwards works too.
    alive = np.flatnonzero(visible[3])[:10]
    back_tracks, back_visible = served.track(video, tracks[3, alive], 3, 1)
    np.testing.assert_allclose(back_tracks, tracks[[3, 2, 1]][:, alive], atol=1e-4)
    np.testing.assert_array_equal(back_visible, visible[[3, 2, 1]][:, alive])


def test_tracks_file_errors(tmp_path, video, query_points):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"not a zip file")
    with pytest.raises(ValidationError, match="corrupt.npz"):
        TracksFileTracker(corrupt)
    missing = tmp_path / "missing.npz"
    np.savez(missing, tracks=np.zeros((6, 3, 2)), visible=np.ones((6, 3), bool), query_frame=np.int64(0))
    with pytest.raises(ValidationError, match="missing.npz.*'query_points'"):
        TracksFileTracker(missing)
    mismatched = tmp_path / "mismatched.npz"
    np.savez(
        mismatched,
        tracks=np.zeros((6, 3, 2)),
        visible=np.ones((6, 4), bool),
        query_points=np.zeros((3, 2)),
        query_frame=np.int64(0),
    )
    with pytest.raises(ValidationError, match="mismatched.npz.*'visible'"):
        TracksFileTracker(mismatched)
    bad_frame = tmp_path / "bad_frame.npz"
    np.savez(
        bad_frame,
        tracks=np.zeros((6, 3, 2)),
        visible=np.ones((6, 3), bool),
        query_points=np.zeros((3, 2)),
        query_frame=np.int64(9),
    )
    with pytest.raises(ValidationError, match="'query_frame'"):
        TracksFileTracker(bad_frame)
    pickled = tmp_path / "pickled.npz"
    np.savez(
        pickled,
        tracks=np.array([object()]),
        visible=np.ones((6, 3), bool),
        query_points=np.zeros((3, 2)),
        query_frame=np.int64(0),
    )
    with pytest.raises(ValidationError, match="pickled.npz"):
        TracksFileTracker(pickled)

    good = tmp_path / "good.npz"
    save_tracks_file(
        good, np.repeat(query_points[None], 4, axis=0), np.ones((4, len(query_points)), bool), query_points, 0
    )
    with pytest.raises(ValidationError, match="covers 4 frames, the video has 6"):
        TracksFileTracker(good).track(video, query_points, 0, 3)
    with pytest.raises(ValidationError, match="no track within"):
        TracksFileTracker(good).track(video[:4], query_points[:2] + 3.0, 0, 3)
