"""Flow-based part segmentation: each stage on a case with a known answer, then the chain on synth-artic."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from arthoi_bench.api.errors import ValidationError
from arthoi_bench.methods.arthoi.flow_segmentation import (
    AMBIGUOUS,
    DYNAMIC,
    STATIC,
    backproject_mask,
    binding_pairs,
    classify_motion,
    kmeans_prompts,
    refine_connectivity,
    render_canonical,
    segment_parts,
    select_frames,
    unchanged_pixels,
)
from arthoi_bench.methods.arthoi.prompt_segmenter import (
    GrabCutSegmenter,
    SamSegmenter,
    SegmenterUnavailable,
    geodesic_segment,
    sam_point_prompts,
)

CAMERA = SimpleNamespace(K=np.array([[50.0, 0, 31.5], [0, 50.0, 23.5], [0, 0, 1]]), world2cam=np.eye(4))
HEIGHT, WIDTH = 48, 64


def test_classify_motion_thresholds():
    d = np.array([0.0, 2.0, 2.01, 5.0, 5.01, 30.0, np.nan])
    labels = classify_motion(d, tau_d=5.0, tau_s=2.0)
    assert labels.tolist() == [STATIC, STATIC, AMBIGUOUS, AMBIGUOUS, DYNAMIC, DYNAMIC, AMBIGUOUS]


def test_kmeans_prompts_centres_on_members():
    rng = np.random.default_rng(0)
    blobs = np.array([[10.0, 10.0], [50.0, 10.0], [10.0, 40.0], [50.0, 40.0]])
    points = np.concatenate([c + rng.normal(0, 1.0, (40, 2)) for c in blobs])
    labels = np.repeat([DYNAMIC, DYNAMIC, STATIC, STATIC], 40)
    labels[5] = AMBIGUOUS
    pos, neg = kmeans_prompts(points, labels, 2, 2, np.random.default_rng(1))
    assert pos.shape == (2, 2) and neg.shape == (2, 2)
    for prompts, centres in ((pos, blobs[:2]), (neg, blobs[2:])):
        nearest = np.linalg.norm(prompts[:, None] - centres[None], axis=-1).min(axis=0)
        assert nearest.max() < 1.5  # one prompt per blob, near its centre
        assert all((np.abs(points - p).sum(axis=1) == 0).any() for p in prompts)  # snapped to a point
    again = kmeans_prompts(points, labels, 2, 2, np.random.default_rng(1))
    assert np.array_equal(again[0], pos) and np.array_equal(again[1], neg)
    few_pos, no_neg = kmeans_prompts(points[:3], np.array([DYNAMIC] * 3), 8, 8, np.random.default_rng(0))
    assert len(few_pos) == 3 and no_neg.shape == (0, 2)


class _ScriptedTracker:
    """Moves the points with u > 32 by ``speed`` px per frame to the right; the rest stay."""

    def __init__(self, speed: float) -> None:
        self.speed = speed

    def track(self, video, points, t_src, t_tgt):
        step = 1 if t_tgt >= t_src else -1
        frames = np.arange(t_src, t_tgt + step, step)
        moving = points[:, 0] > 32
        offsets = self.speed * np.abs(frames - t_src)[:, None] * moving[None]
        tracks = np.repeat(points[None], len(frames), axis=0)
        tracks[..., 0] += offsets
        return tracks, np.ones(tracks.shape[:2], dtype=bool)


def test_select_frames_first_frame_past_three_tau():
    rng = np.random.default_rng(0)
    video = rng.integers(0, 255, (12, HEIGHT, WIDTH, 3), dtype=np.uint8)
    masks = np.zeros((12, HEIGHT, WIDTH), dtype=bool)
    masks[:, 8:40, 8:56] = True
    # Half the points move 2 px/frame: the 90th percentile passes 3·τ_d = 15 px first at frame 8.
    assert select_frames(video, masks, _ScriptedTracker(2.0), t_src=0, tau_d=5.0) == (0, 8)
    # Never enough motion: the frame of the most motion (the last), backwards from the last frame too.
    assert select_frames(video, masks, _ScriptedTracker(0.1), t_src=0) == (0, 11)
    assert select_frames(video, masks, _ScriptedTracker(0.1), t_src=11) == (11, 0)


def test_backproject_mask_halves_and_occlusion():
    # Two fronto-parallel sheets at z = 2 m: left half (x < 0) and right half; a hidden copy of the left
    # sheet at z = 3 m that projects onto the right half (x · 3/2), so it is occluded by the right sheet.
    xs, ys = np.meshgrid(np.arange(-0.6, 0.6, 0.04), np.arange(-0.4, 0.4, 0.04))
    sheet = np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, 2.0)], axis=1)
    hidden = sheet[sheet[:, 0] > 0.05] * np.array([1.5, 1.5, 1.5])
    hidden = hidden[hidden[:, 0] / hidden[:, 2] < 0.28]
    means = np.concatenate([sheet, hidden])
    mask = np.zeros((HEIGHT, WIDTH), dtype=bool)
    mask[:, : int(CAMERA.K[0, 2]) + 1] = True  # u ≤ 31.5: the x < 0 half
    s_d, s_s = backproject_mask(mask, means, np.full(len(means), 0.04), np.ones(len(means)), CAMERA, k=16)
    front = np.arange(len(sheet))
    uv_u = 50 * means[front, 0] / 2 + 31.5
    away = np.abs(uv_u - 31.5) > 2  # clear of the boundary
    seen = (s_d + s_s)[front] > 0.05
    assert np.array_equal((s_d > s_s)[front][away & seen], means[front, 0][away & seen] < 0)
    # σ = 1 px splats one pixel apart: each gets about a pixel's worth; the hidden ones nearly nothing.
    visible_weight = (s_d + s_s)[front]
    hidden_weight = (s_d + s_s)[len(sheet) :]
    assert np.median(visible_weight) > 0.3 and hidden_weight.max() < 0.1
    # Opacity 0: no weight at all; behind the camera: ignored.
    s_d0, s_s0 = backproject_mask(mask, means, 0.02, np.zeros(len(means)), CAMERA)
    assert not s_d0.any() and not s_s0.any()
    behind = backproject_mask(mask, means * np.array([1, 1, -1]), 0.02, 1.0, CAMERA)
    assert not behind[0].any() and not behind[1].any()


def test_refine_connectivity_islands_go_to_nearer_centroid():
    rng = np.random.default_rng(0)
    left = rng.uniform([0, 0, 0], [1, 1, 0.05], (400, 3))
    right = rng.uniform([1.3, 0, 0], [2.3, 1, 0.05], (400, 3))
    means = np.concatenate([left, right])
    is_dynamic = np.arange(800) >= 400
    noisy = is_dynamic.copy()
    island = np.flatnonzero(np.linalg.norm(left[:, :2] - [0.3, 0.5], axis=1) < 0.12)  # dynamic islet in left
    noisy[island] = True
    stray = 400 + np.flatnonzero(np.linalg.norm(right[:, :2] - [2.0, 0.5], axis=1) < 0.1)
    noisy[stray] = False
    assert len(island) > 3 and len(stray) > 3
    refined = refine_connectivity(means, noisy, k=8)
    assert np.array_equal(refined, is_dynamic)
    assert np.array_equal(refine_connectivity(means, np.zeros(800, bool)), np.zeros(800, bool))


def test_binding_pairs_quasi_static_to_nearest_static():
    # Gaussians: static at x = 0 (0..4), dynamic at x = 0.02 (5..9) and x = 0.5 (10..14).
    means = np.array([[x, y, 0.0] for x in (0.0, 0.02, 0.5) for y in np.arange(5) * 0.1])
    is_dynamic = np.arange(15) >= 5
    # 20 tracked dynamic points: 10 slow ones near the hinge (→ Gaussians 5..9), 10 fast ones (→ 10..14).
    motion = np.concatenate([np.linspace(0.2, 3.0, 10), np.linspace(10, 20, 10)])
    tracks = np.zeros((3, 20, 2))
    tracks[-1, :, 0] = motion
    tracks[1, :, 0] = motion / 2
    visible = np.ones((3, 20), dtype=bool)
    point_to_gaussian = np.concatenate([np.repeat(np.arange(5, 10), 2), np.repeat(np.arange(10, 15), 2)])
    # 10th percentile of the motion is ≈ 0.5 px < 1 px, so the threshold is 1 px: points 0..3 (0.2..1.13 px
    # → 0.2, 0.51, 0.82 and 1.13): the first three → Gaussians 5 and 6.
    pairs = binding_pairs(tracks, visible, point_to_gaussian, means, is_dynamic, 10.0, 1.0, 0.05)
    assert pairs.tolist() == [[5, 0], [6, 1]]
    # A lost point is skipped; a radius too small binds nothing; min_px 2.5 reaches Gaussian 7 too.
    visible[-1, 0] = False
    assert binding_pairs(tracks, visible, point_to_gaussian, means, is_dynamic).tolist() == [[5, 0], [6, 1]]
    assert len(binding_pairs(tracks, visible, point_to_gaussian, means, is_dynamic, radius=0.01)) == 0
    wide = binding_pairs(tracks, visible, point_to_gaussian, means, is_dynamic, min_px=2.5)
    assert wide.tolist() == [[5, 0], [6, 1], [7, 2], [8, 3]]  # motion ≤ 2.5 px: points 0..7


def _two_tone(seed: int = 0, noise: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    image = np.empty((HEIGHT, WIDTH, 3), dtype=np.float64)
    image[:, :32] = (200, 60, 60)
    image[:, 32:] = (60, 60, 200)
    image = np.clip(image + rng.normal(0, noise, image.shape), 0, 255).astype(np.uint8)
    region = np.zeros((HEIGHT, WIDTH), dtype=bool)
    region[4:44, 4:60] = True
    return image, region


def test_grabcut_segments_prompted_half_deterministically():
    image, region = _two_tone()
    pos = np.array([[10.0, 10.0], [20.0, 30.0], [12.0, 40.0]])
    neg = np.array([[45.0, 10.0], [55.0, 35.0]])
    segmenter = GrabCutSegmenter()
    mask, path = segmenter.segment_with_info(image, pos, neg, region)
    truth = region.copy()
    truth[:, 32:] = False
    # On this image GrabCut returns no foreground beyond the discs (its degenerate case, not understood
    # yet); the geodesic fallback then answers. Either path must give the prompted half.
    assert path in ("grabcut", "geodesic")
    assert (mask & truth).sum() / (mask | truth).sum() > 0.9  # 0.93 (geodesic) when written
    assert not (mask & ~region).any()
    assert np.array_equal(segmenter.segment(image, pos, neg, region), mask)
    assert not segmenter.segment(image, np.zeros((0, 2)), neg, region).any()


def test_geodesic_fallback_splits_at_colour_edge():
    image, region = _two_tone(noise=3.0)
    mask = geodesic_segment(
        image, np.array([[6.0, 6.0]]), np.array([[57.0, 41.0]]), region, colour_weight=0.2
    )
    truth = region.copy()
    truth[:, 32:] = False
    assert (mask & truth).sum() / (mask | truth).sum() > 0.9
    # Flat image: GrabCut has nothing to learn; the answer must still be a valid split of the region.
    flat = np.full((HEIGHT, WIDTH, 3), 128, dtype=np.uint8)
    mask, path = GrabCutSegmenter().segment_with_info(
        flat, np.array([[10.0, 24.0]]), np.array([[50.0, 24.0]]), region
    )
    assert not (mask & ~region).any() and mask[24, 10] and not mask[24, 50]
    if path == "geodesic":  # Voronoi split of the region between the two prompts
        assert mask[24, 29] and not mask[24, 31]


def test_sam_missing_checkpoint_and_package(tmp_path):
    image, region = _two_tone()
    with pytest.raises(SegmenterUnavailable, match="checkpoint"):
        SamSegmenter(tmp_path / "missing.pth").segment(
            image, np.array([[10.0, 10.0]]), np.zeros((0, 2)), region
        )
    checkpoint = tmp_path / "sam_vit_b.pth"
    checkpoint.write_bytes(b"not a checkpoint")
    try:
        import segment_anything  # noqa: F401

        pytest.skip("segment-anything imports here; the missing-package path cannot be tested")
    except Exception:
        pass
    with pytest.raises(SegmenterUnavailable, match="torchvision|segment-anything"):
        SamSegmenter(checkpoint).segment(image, np.array([[10.0, 10.0]]), np.zeros((0, 2)), region)


class _FakePredictor:
    def __init__(self, masks: np.ndarray, scores: np.ndarray) -> None:
        self.masks, self.scores, self.calls = masks, scores, []

    def set_image(self, image):
        self.image = image

    def predict(self, point_coords, point_labels, multimask_output):
        self.calls.append((point_coords, point_labels, multimask_output))
        return self.masks, self.scores, np.zeros((3, 256, 256))


def test_sam_prompt_conversion_and_mask_choice():
    coords, labels = sam_point_prompts(np.array([[1.0, 2.0], [3.0, 4.0]]), np.array([[5.0, 6.0]]))
    assert coords.dtype == np.float32 and coords.tolist() == [[1, 2], [3, 4], [5, 6]]
    assert labels.tolist() == [1, 1, 0]
    image, region = _two_tone()
    masks = np.zeros((3, HEIGHT, WIDTH), dtype=bool)
    masks[0, 0:4, :] = True  # best score but entirely outside the region → empty after restriction
    masks[1, :, :32] = True
    masks[2, :, :] = True
    fake = _FakePredictor(masks, np.array([0.99, 0.9, 0.5]))
    out = SamSegmenter("unused.pth", predictor=fake).segment(
        image, np.array([[8.0, 9.0]]), np.array([[50.0, 9.0]]), region
    )
    assert np.array_equal(out, masks[1] & region)
    point_coords, point_labels, multimask = fake.calls[0]
    assert point_coords.tolist() == [[8, 9], [50, 9]] and point_labels.tolist() == [1, 0] and multimask


# ----------------------------------------------------------------------------- synthetic cabinet
@pytest.fixture(scope="module")
def cabinet(tmp_path_factory):
    from arthoi_bench.datasets.synth_artic import SyntheticSet
    from arthoi_bench.datasets.synth_artic.generator import SynthConfig, generate_set

    root = tmp_path_factory.mktemp("synth")
    config = SynthConfig(
        width=96,
        height=72,
        min_frames=20,
        max_frames=24,
        n_points=3000,
        supersample=1,
        assets=("proc-cabinet",),
    )
    generate_set(root, 6, config=config, show_progress=False, workers=1)
    dataset = SyntheticSet(root, 6)
    return dataset.get(dataset.ids()[0])


def test_render_canonical_matches_frame_zero(cabinet):
    render = render_canonical(cabinet)
    observed = cabinet.masks.object[0]
    assert render.image.shape == (72, 96, 3) and render.image.dtype == np.uint8
    assert (render.mask & observed).sum() / (render.mask | observed).sum() > 0.95
    assert (render.depth[render.mask] > 0).all() and (render.depth[~render.mask] == 0).all()
    # Without a human in the video the render looks like frame 0 where the object is.
    difference = np.abs(render.image.astype(int) - cabinet.video[0].astype(int))[render.mask & observed]
    assert np.median(difference) < 25
    # Roughly the outward-facing part of the surface is visible, the inside is not.
    assert 0.2 < render.point_visible.mean() < 0.6


def test_segment_parts_recovers_the_door(cabinet):
    result = segment_parts(cabinet.for_method())
    truth = cabinet.ground_truth.point_part_labels > 0
    pred = result.point_is_dynamic
    iou = (truth & pred).sum() / (truth | pred).sum()
    assert iou >= 0.65, f"dynamic-set IoU {iou:.2f}"  # 0.74 when written (grabcut path)
    assert result.t_src == 0 and result.t_tgt > 0 and len(result.pos_prompts) and len(result.neg_prompts)
    render_mask = result.diagnostics["render"].mask
    for prompts in (result.pos_prompts, result.neg_prompts):
        assert render_mask[np.rint(prompts[:, 1]).astype(int), np.rint(prompts[:, 0]).astype(int)].all()
    pairs = result.binding_pairs
    assert pairs.ndim == 2 and pairs.shape[1] == 2
    if len(pairs):
        assert pred[pairs[:, 0]].all() and not pred[pairs[:, 1]].any()
        points = cabinet.canonical_object.points
        assert (np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1) <= 0.05).all()


def test_unchanged_pixels_static_background_moving_square():
    texture = np.zeros((HEIGHT, WIDTH, 3), dtype=np.uint8)
    texture[(np.arange(HEIGHT) % 8) < 4] = 200  # horizontal stripes: textured, and static
    n_frames = 8
    video = np.repeat(texture[None], n_frames, axis=0).copy()
    masks = np.ones((n_frames, HEIGHT, WIDTH), dtype=bool)
    patch = np.zeros((12, 12, 3), dtype=np.uint8)
    patch[:, (np.arange(12) % 6) < 3] = 255  # vertical stripes, period 6 px
    for t in range(n_frames):  # a textured square slides right by 2 px per frame
        video[t, 10:22, 10 + 2 * t : 22 + 2 * t] = patch
    video[4, 40:44, 50:54] = 255  # one noisy frame on the static part
    unchanged = unchanged_pixels(video, masks, 0, min_frames=2)
    stripes_edge = (np.arange(HEIGHT) % 4 == 0) | (np.arange(HEIGHT) % 4 == 3)
    static_rows = np.flatnonzero(stripes_edge[30:-2]) + 30
    assert unchanged[static_rows].all()  # textured static pixels, the noisy frame (one < min_frames) too
    flat = texture.copy()
    flat[:] = 100
    assert not unchanged_pixels(np.repeat(flat[None], n_frames, axis=0), masks).any()  # no texture
    assert not unchanged[12:20, 12:20].any()  # the square's interior changes colour as it slides
    masks[3:, 0:5, 0:5] = False  # leaving the object mask is a change
    assert not unchanged_pixels(video, masks, 0, min_frames=2)[0:5, 0:5].any()
    with pytest.raises(ValidationError, match="do not match"):
        unchanged_pixels(video, masks[:-1].copy())


def test_unchanged_pixels_ignores_frames_where_an_occluder_covers_the_pixel():
    texture = np.zeros((HEIGHT, WIDTH, 3), dtype=np.uint8)
    texture[(np.arange(HEIGHT) % 8) < 4] = 200  # textured and static everywhere
    n_frames = 10
    video = np.repeat(texture[None], n_frames, axis=0).copy()
    masks = np.ones((n_frames, HEIGHT, WIDTH), dtype=bool)
    occluders = np.zeros_like(masks)
    occluders[2:6, 10:30, 10:30] = True  # a hand over the static surface in 4 of the 9 other frames
    occluders[1:9, 40:50, 40:50] = True  # … and one that covers another patch in 8 of them
    for t in range(n_frames):
        video[t][occluders[t]] = 90
        masks[t] &= ~occluders[t]  # the object mask is the visible object
    interior = (slice(12, 28), slice(12, 28))
    rows = (np.arange(HEIGHT) % 4 == 0) | (np.arange(HEIGHT) % 4 == 3)  # stripe edges: textured
    plain = unchanged_pixels(video, masks, 0)
    aware = unchanged_pixels(video, masks, 0, occluders=occluders)
    assert not plain[interior].any()  # covered in 4 frames: a change without the occluders
    assert aware[interior][rows[12:28]].all()  # seen unchanged in the 5 frames it is not covered
    assert not aware[42:48, 42:48].any()  # seen in 1 of 9 frames only (< min_observed)
    np.testing.assert_array_equal(aware[60:], plain[60:])  # never covered: the same answer
    with pytest.raises(ValidationError, match="occluder masks"):
        unchanged_pixels(video, masks, 0, occluders=occluders[:-1])


def test_change_veto_removes_static_pixels_only(cabinet):
    import dataclasses

    from arthoi_bench.methods.arthoi.flow_segmentation import FlowSegmentationConfig

    sample = cabinet.for_method()
    without = segment_parts(sample, config=dataclasses.replace(FlowSegmentationConfig(), change_veto=False))
    with_veto = segment_parts(sample)
    vetoed = without.dynamic_mask & ~with_veto.dynamic_mask
    assert with_veto.diagnostics["n_vetoed_pixels"] == vetoed.sum()
    static_part = cabinet.ground_truth.part_masks[0] == 1  # label 1 + k: the base
    if vetoed.any():
        assert static_part[vetoed].mean() >= 0.8, static_part[vetoed].mean()


def test_motion_groups_splits_two_rigid_motions_and_keeps_one():
    from arthoi_bench.geometry.rotations import revolute_transform
    from arthoi_bench.methods.arthoi.flow_segmentation import motion_groups

    rng = np.random.default_rng(0)
    K = np.array([[400.0, 0, 96], [0, 400.0, 72], [0, 0, 1]])

    def panel(x0: float, x1: float, n: int) -> np.ndarray:  # points on a plane 2 m in front of the camera
        return np.column_stack([rng.uniform(x0, x1, n), rng.uniform(-0.3, 0.3, n), np.full(n, 2.0)])

    def project(points: np.ndarray, transform: np.ndarray) -> np.ndarray:
        moved = points @ transform[:3, :3].T + transform[:3, 3]
        return (moved[:, :2] / moved[:, 2:]) * [K[0, 0], K[1, 1]] + K[:2, 2]

    # Two panels turning the opposite ways about their outer edges, about axes that the image shows
    # (about the viewing direction: 10° moves the inner edges by about 20 px).
    axis = np.array([0.0, 0.0, 1.0])
    left, right = panel(-0.6, -0.05, 60), panel(0.05, 0.6, 50)
    open_left = revolute_transform(axis, np.array([-0.6, 0.0, 2.0]), np.radians(10.0))
    open_right = revolute_transform(axis, np.array([0.6, 0.0, 2.0]), np.radians(-10.0))
    starts = np.concatenate([left, right])
    ends = np.concatenate([project(left, open_left), project(right, open_right)])
    ends += rng.normal(0, 0.3, size=ends.shape)
    groups = motion_groups(starts, ends, K)
    assert sorted(np.bincount(groups)[1:].tolist()) == [50, 60]
    assert len(set(groups[:60])) == 1 and len(set(groups[60:])) == 1 and groups[0] != groups[-1]
    # One door with a handle standing 6 cm off its plane, noisy tracks and a tenth of them 2-4 px off:
    # one rigid motion, one group (the panel's image homography misses the handle by a median 4.9 px).
    handle = panel(-0.15, -0.1, 20) - [0.0, 0.0, 0.06]
    door = np.concatenate([left, handle])
    tilt = revolute_transform(np.array([0.0, 1.0, 0.0]), np.array([-0.6, 0.0, 2.0]), np.radians(20.0))
    noisy = project(door, tilt) + rng.normal(0, 0.5, size=(80, 2))
    noisy[::10] += rng.uniform(2, 4, size=(8, 2))
    assert (motion_groups(door, noisy, K) == 1).all()
    assert (motion_groups(starts[:5], ends[:5], K) == 1).all()  # too few tracks
    assert (motion_groups(starts, ends, K, max_groups=1) == 1).all()
    with pytest.raises(ValidationError, match="2D ends"):
        motion_groups(starts, ends[:-1], K)


def test_segment_parts_finds_both_doors_of_a_two_door_cabinet(tmp_path_factory):
    # The default video size: at 128 x 96 the second door's Lucas-Kanade tracks were too noisy (5.5 px
    # from the best homography) for a second motion group, and one part was found.
    from arthoi_bench.datasets.synth_artic import SyntheticSet
    from arthoi_bench.datasets.synth_artic.generator import SynthConfig, generate_set

    root = tmp_path_factory.mktemp("synth-two-door")
    config = SynthConfig(
        width=192, height=144, min_frames=40, max_frames=40, n_points=6000, supersample=1,
        assets=("proc-two_door_cabinet",),
    )  # fmt: skip
    generate_set(root, 6, config=config, show_progress=False, workers=1)
    dataset = SyntheticSet(root, 6)
    sample = dataset.get(dataset.ids()[0])
    result = segment_parts(sample.for_method())
    assert result.n_moving_parts == 2, np.bincount(result.diagnostics["track_group"])
    truth = sample.ground_truth.point_part_labels
    for gt_part in (1, 2):
        gt = truth == gt_part
        ious = [(gt & (result.parts == k)).sum() / (gt | (result.parts == k)).sum() for k in (1, 2)]
        assert max(ious) >= 0.4, (gt_part, ious)
    assert len(result.part_masks) == 2 and not (result.part_masks[0] & result.part_masks[1]).any()
    np.testing.assert_array_equal(result.point_is_dynamic, result.parts > 0)


def _project_cam(points: np.ndarray, K: np.ndarray) -> np.ndarray:
    return (points[:, :2] / points[:, 2:3]) * [K[0, 0], K[1, 1]] + K[:2, 2]


def test_moves_as_one_body_tells_a_pushed_box_from_a_door_on_its_frame() -> None:
    """A box pushed towards the camera (pixels near the focus of expansion barely move) is one body; a
    door turning on a still frame is not, though both have "static" and "dynamic" tracks."""
    from arthoi_bench.geometry.rotations import revolute_transform
    from arthoi_bench.methods.arthoi.flow_segmentation import classify_motion, moves_as_one_body

    rng = np.random.default_rng(0)
    K = np.array([[200.0, 0.0, 96.0], [0.0, 200.0, 72.0], [0.0, 0.0, 1.0]])
    # Box: points on its front (z = 2 m) and top, camera frame; pushed 0.5 m towards the camera.
    front = np.column_stack([rng.uniform(-0.3, 0.3, 150), rng.uniform(-0.2, 0.2, 150), np.full(150, 2.0)])
    top = np.column_stack([rng.uniform(-0.3, 0.3, 80), np.full(80, -0.2), rng.uniform(2.0, 2.5, 80)])
    box = np.concatenate([front, top])
    moved = box + [0.0, 0.0, -0.5]
    start, end = _project_cam(box, K), _project_cam(moved, K) + rng.normal(0, 0.3, (len(box), 2))
    labels = classify_motion(np.linalg.norm(end - start, axis=1))
    dynamic, static = labels == 1, labels == 0
    assert static.sum() >= 5 and dynamic.sum() >= 100  # the box centre's pixels look static
    keep = dynamic | static
    assert moves_as_one_body(box[keep], end[keep], dynamic[keep], K)
    assert moves_as_one_body(box[dynamic], end[dynamic], np.ones(int(dynamic.sum()), bool), K)  # none static

    # Door: the left half (frame) still, the right half turns 25° about the vertical line x = 0; the
    # plane is seen obliquely (z = 2 + 0.8 x), as a method's camera would choose.
    frame = np.column_stack([rng.uniform(-0.4, 0.0, 150), rng.uniform(-0.3, 0.3, 150), np.zeros(150)])
    door = np.column_stack([rng.uniform(0.0, 0.4, 150), rng.uniform(-0.3, 0.3, 150), np.zeros(150)])
    frame[:, 2], door[:, 2] = 2.0 + 0.8 * frame[:, 0], 2.0 + 0.8 * door[:, 0]
    pose = revolute_transform(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 2.0]), np.radians(25.0))
    turned = door @ pose[:3, :3].T + pose[:3, 3]
    points = np.concatenate([frame, door])
    end = np.concatenate([_project_cam(frame, K), _project_cam(turned, K)]) + rng.normal(0, 0.3, (300, 2))
    labels = classify_motion(np.linalg.norm(end - _project_cam(points, K), axis=1))
    dynamic, static = labels == 1, labels == 0
    assert dynamic.sum() >= 50 and static.sum() >= 100
    keep = dynamic | static
    assert not moves_as_one_body(points[keep], end[keep], dynamic[keep], K)
    assert not moves_as_one_body(points[:5], end[:5], np.ones(5, bool), K)  # too few tracks to tell

    # Laptop-like: the base's visible points all lie along the hinge, so the lid's pose predicts their
    # (tiny) image motion too; they are told from a pushed box's by hardly moving in 3D.
    hinge = np.column_stack([rng.uniform(-0.3, 0.3, 60), np.zeros(60), rng.uniform(-0.01, 0.01, 60)])
    lid = np.column_stack([rng.uniform(-0.3, 0.3, 200), rng.uniform(-0.3, -0.05, 200), np.zeros(200)])
    points = np.concatenate([hinge, lid])
    points[:, 2] += 2.0 + 0.8 * points[:, 1]
    pose = revolute_transform(np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 2.0]), np.radians(20.0))
    turned = points[60:] @ pose[:3, :3].T + pose[:3, 3]
    end = np.concatenate([_project_cam(points[:60], K), _project_cam(turned, K)])
    labels = classify_motion(np.linalg.norm(end - _project_cam(points, K), axis=1))
    dynamic, static = labels == 1, labels == 0
    assert static[:60].mean() > 0.9 and dynamic[60:].mean() > 0.5
    keep = dynamic | static
    assert not moves_as_one_body(points[keep], end[keep], dynamic[keep], K)
    assert moves_as_one_body(points[keep], end[keep], dynamic[keep], K, min_motion_ratio=0.0)  # what 3D says


def test_surface_regions_cut_a_box_into_its_visible_faces() -> None:
    """A cube seen from a corner direction shows three faces: three regions, split at the edges."""
    import trimesh

    from arthoi_bench.methods.arthoi.flow_segmentation import surface_regions
    from arthoi_bench.render.raycast import look_at

    box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    world2cam = look_at(np.array([1.2, -1.4, 1.0]), np.zeros(3), np.array([0.0, 0.0, 1.0]))
    camera = SimpleNamespace(K=np.array([[120.0, 0, 47.5], [0, 120.0, 35.5], [0, 0, 1]]), world2cam=world2cam,
                             width=96, height=72)  # fmt: skip
    regions = surface_regions(box.vertices, box.faces, camera)
    sizes = np.bincount(regions.ravel())[1:]
    big = sizes[sizes > 50]
    assert len(big) == 3, sizes  # one region per visible face (its two triangles are coplanar)
    assert big.min() > 0.1 * big.sum()
    # Crease pixels (0) separate the faces: no two 4-neighbours carry different non-zero regions.
    for a, b in ((regions[:, :-1], regions[:, 1:]), (regions[:-1], regions[1:])):
        assert not ((a > 0) & (b > 0) & (a != b)).any()
    # Without a crease angle that the cube's 90° edges exceed, the faces merge into one region.
    merged = surface_regions(box.vertices, box.faces, camera, crease_deg=95.0)
    assert len(np.unique(merged[merged > 0])) == 1


def test_rigid_track_votes_tell_moving_static_and_dragged_tracks() -> None:
    from arthoi_bench.geometry.rotations import revolute_transform
    from arthoi_bench.methods.arthoi.flow_segmentation import rigid_track_votes

    rng = np.random.default_rng(1)
    K = np.array([[200.0, 0.0, 96.0], [0.0, 200.0, 72.0], [0.0, 0.0, 1.0]])
    door = np.column_stack([rng.uniform(0.0, 0.4, 60), rng.uniform(-0.3, 0.3, 60), np.full(60, 2.0)])
    body = np.column_stack([rng.uniform(-0.4, 0.0, 40), rng.uniform(-0.3, 0.3, 40), np.full(40, 2.0)])
    # A side panel the door sweeps over: its tracks are dragged 8 px to the right, not by the door's pose.
    side = np.column_stack([np.full(20, 0.45), rng.uniform(-0.3, 0.3, 20), rng.uniform(2.0, 2.3, 20)])
    axis = np.array([0.0, 0.6, 0.8])  # a turn the image shows (0.4 m from the axis: about 20 px)
    pose = revolute_transform(axis, np.array([0.0, 0.0, 2.0]), np.radians(20.0))
    # Still points on the body right by the hinge line: the door's pose would barely move them either.
    hinge = np.column_stack([rng.uniform(-0.02, 0.0, 5), rng.uniform(-0.02, 0.02, 5), np.full(5, 2.0)])
    starts = np.concatenate([door, body, side, hinge])
    ends = np.concatenate([
        _project_cam(door @ pose[:3, :3].T + pose[:3, 3], K), _project_cam(body, K),
        _project_cam(side, K) + [8.0, 0.0], _project_cam(hinge, K),
    ]) + rng.normal(0, 0.3, (125, 2))  # fmt: skip
    labels = classify_motion(np.linalg.norm(ends - _project_cam(starts, K), axis=1))
    groups = np.where(labels == DYNAMIC, 1, 0)
    votes = rigid_track_votes(starts, ends, labels, groups, K)
    door_votes, body_votes, side_votes, hinge_votes = votes[:60], votes[60:100], votes[100:120], votes[120:]
    moving = labels[:60] == DYNAMIC
    assert moving.sum() >= 40 and (door_votes[moving] == 1).mean() > 0.95
    near_hinge = labels[:60] == AMBIGUOUS
    assert near_hinge.any() and (door_votes[near_hinge] == -1).all()  # ambiguous tracks do not vote
    # The body's tracks vote for the body where the door's pose would have moved them; by the hinge line
    # both explain a still point, and it does not vote.
    turned = _project_cam(body @ pose[:3, :3].T + pose[:3, 3], K)
    moved = np.linalg.norm(turned - _project_cam(body, K), axis=1)
    assert (moved > 4.0).sum() >= 20 and (body_votes[moved > 4.0] == 0).all()
    assert (labels[120:] == STATIC).all() and (hinge_votes == -1).all()
    assert (labels[100:120] == DYNAMIC).all() and (side_votes == 0).all()  # dragged, not rigid: static body
    unknown = starts.copy()
    unknown[:5] = np.nan
    assert (rigid_track_votes(unknown, ends, labels, groups, K)[:5] == -1).all()
    assert (rigid_track_votes(starts, ends, labels, np.zeros(125, int), K)[labels == DYNAMIC] == 0).all()


def test_region_veto_takes_away_regions_the_votes_reject_and_never_adds() -> None:
    from arthoi_bench.methods.arthoi.flow_segmentation import region_veto

    regions = np.zeros((20, 30), dtype=np.int32)
    regions[:, :10], regions[:, 10:20], regions[:, 20:] = 1, 2, 3
    part1 = np.zeros((20, 30), dtype=bool)
    part1[:, 5:25] = True  # over regions 1, 2 and 3
    part2 = np.zeros((20, 30), dtype=bool)
    part2[:, 25:] = True
    pixels, votes = [], []

    def add(region: int, vote: int, n: int) -> None:
        for i in range(n):
            pixels.append((10 * (region - 1) + 1 + i % 8, 1 + i))
            votes.append(vote)

    add(1, 0, 6)  # region 1: six static votes -> leaves part 1
    add(2, 1, 4), add(2, 0, 4)  # region 2: half for part 1 -> stays
    add(3, 2, 9), add(3, 0, 4), add(3, 1, 2)  # region 3: part 2's votes count for neither; 2 of 6 stays
    masks, removed = region_veto([part1, part2], regions, np.array(pixels, float), np.array(votes))
    assert not masks[0][:, :10].any() and masks[0][:, 10:20].all() and masks[0][:, 20:25].all()
    assert removed == 5 * 20
    np.testing.assert_array_equal(masks[1], part2)  # 9 of 13 votes for it: kept, and nothing was added
    # Too few votes decide nothing; a stricter share takes region 3 from part 1 too.
    few, _ = region_veto([part1], regions, np.array(pixels, float)[:4], np.array(votes)[:4])
    np.testing.assert_array_equal(few[0], part1)
    strict, _ = region_veto([part1], regions, np.array(pixels, float), np.array(votes), min_share=0.6)
    assert not strict[0][:, 20:].any() and not strict[0][:, 10:20].any()


def test_region_veto_decides_crease_and_thin_region_pixels_by_their_nearest_tracks() -> None:
    """``pixel_k``: a crease column (region 0) and a region with too few votes are decided pixel by
    pixel by the nearest voting tracks; pixels with no track within ``pixel_px`` stay, decided regions
    are left to the region vote, ``pixel_k = 0`` is the region vote alone, and with ``still`` only the
    static votes of tracks that stayed still count against a pixel."""
    from arthoi_bench.methods.arthoi.flow_segmentation import region_veto

    regions = np.zeros((20, 30), dtype=np.int32)
    regions[:, :10], regions[:, 20:] = 1, 2  # columns 10–19: a crease band, region 0
    regions[15:, 20:] = 3  # a strip with two votes only: undecided by the region vote
    part = np.ones((20, 30), dtype=bool)
    pixels = [(12.0, r) for r in range(0, 10, 2)]  # static tracks along column 12, rows 0–8
    votes = [0] * len(pixels)
    pixels += [(17.0, r) for r in range(0, 10, 2)]  # the part's along column 17
    votes += [1] * 5
    pixels += [(25.0, r) for r in range(0, 12, 2)]  # region 2: six votes for the part (decided, kept)
    votes += [1] * 6
    pixels += [(21.0, 17.0), (22.0, 18.0)]  # region 3: two static votes
    votes += [0, 0]
    pixels, votes = np.array(pixels), np.array(votes)
    plain, _ = region_veto([part], regions, pixels, votes)
    np.testing.assert_array_equal(plain[0], part)  # nothing decided against the part
    masks, removed = region_veto([part], regions, pixels, votes, pixel_k=3, pixel_px=3.0)
    mask = masks[0]
    assert not mask[0:9, 10:15].any() and mask[0:9, 15:20].all()  # by the static / the part's tracks
    assert mask[14:, 10:18].all()  # no track within 3 px of these band pixels: they stay
    assert not mask[16:20, 20:24].any() and mask[15:, 26:].all()  # region 3: near its static votes only
    assert mask[:15, 20:].all() and mask[:, :10].all()  # decided regions keep the region vote's verdict
    assert removed == int((~mask).sum())
    # Static votes of tracks that moved (dragged, not rigid) do not count against a pixel; still ones do.
    still = np.ones(len(votes), dtype=bool)
    still[:5] = False  # the column-12 tracks moved
    masks, _ = region_veto([part], regions, pixels, votes, pixel_k=3, pixel_px=3.0, still=still)
    assert masks[0][0:9, 10:20].all() and not masks[0][16:20, 20:24].any()


def test_through_thickness_labels_reach_a_panels_back_and_not_a_boxs() -> None:
    """A 4 cm door seen from the front: its back takes the front's label; a 40 cm box's back does not."""
    import trimesh

    from arthoi_bench.methods.arthoi.flow_segmentation import through_thickness_labels

    door = trimesh.creation.box(extents=(0.6, 0.04, 0.9))  # the camera looks along +y at its −y face
    body = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    body.apply_translation([1.5, 0.18, 0.0])
    mesh = trimesh.util.concatenate([door, body])
    points, face_index = trimesh.sample.sample_surface_even(mesh, 4000, seed=0)
    normals = mesh.face_normals[face_index]
    front = normals[:, 1] < -0.99  # facing the camera: seen
    back = normals[:, 1] > 0.99
    on_door = points[:, 0] < 1.0
    labels = np.where(on_door & front, 1, 0)  # the segmenter labelled the door's front as moving
    filled_labels, filled = through_thickness_labels(
        points, normals, mesh.vertices, mesh.faces, front, labels, max_thickness_m=0.1, match_radius_m=0.03
    )
    assert (filled_labels[on_door & back] == 1).mean() > 0.95
    assert filled[on_door & back].mean() > 0.95
    assert not filled[~on_door & back].any()  # 40 cm through: beyond the thickness
    assert (filled_labels[~on_door] == 0).all() and (filled_labels[front] == labels[front]).all()
    # A thinner limit than the door is thick decides nothing there either.
    _, none_filled = through_thickness_labels(
        points, normals, mesh.vertices, mesh.faces, front, labels, max_thickness_m=0.03, match_radius_m=0.03
    )
    assert not none_filled[on_door & back].any()
