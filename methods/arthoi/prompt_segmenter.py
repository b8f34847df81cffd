"""Prompt segmenters (DESIGN.md §5): a point-prompted binary mask of one image.

The interface is SAM's use in the paper (§3.2, ``M^d = SAM(I, P^d, P^s)``): positive prompts on the
articulated part, negative prompts on the static part, and a ``region`` (the object's silhouette in the
canonical render) the answer must lie in. Prompt coordinates are ``(u, v)`` = (column, row) with pixel
centres at integers (docs/conventions.md).

- :class:`GrabCutSegmenter`: offline classical default (OpenCV GrabCut seeded by the prompts), with a
  geodesic colour fallback (:func:`geodesic_segment`) where GrabCut degenerates.
- :class:`SamSegmenter`: Segment Anything with a user-supplied local checkpoint.

OpenCV, SciPy and ``segment_anything`` are imported inside the functions that need them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from arthoi_bench.api.errors import UserError, ValidationError

__all__ = [
    "GrabCutSegmenter",
    "PromptSegmenter",
    "SamSegmenter",
    "SegmenterUnavailable",
    "geodesic_segment",
    "sam_point_prompts",
]


class SegmenterUnavailable(UserError):
    """A segmenter cannot run here (a package or checkpoint is missing); the message names what."""


class PromptSegmenter(Protocol):
    """Segment the prompted part of an image (DESIGN.md §5)."""

    def segment(self, image: np.ndarray, pos: np.ndarray, neg: np.ndarray, region: np.ndarray) -> np.ndarray:
        """Mask of the part the positive prompts lie on.

        Args:
            image: (H, W, 3) uint8 RGB.
            pos: (P, 2) float pixel coordinates (u, v) of positive prompts.
            neg: (Q, 2) float pixel coordinates (u, v) of negative prompts.
            region: (H, W) bool; the answer is restricted to it.

        Returns:
            (H, W) bool mask, a subset of ``region``.
        """
        ...


def _check_inputs(
    image: np.ndarray, pos: np.ndarray, neg: np.ndarray, region: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValidationError(f"prompt segmenter: 'image' must be (H, W, 3) uint8, got {image.shape}")
    region = np.asarray(region, dtype=bool)
    if region.shape != image.shape[:2]:
        raise ValidationError(f"prompt segmenter: 'region' {region.shape} differs from image {image.shape}")
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    neg = np.asarray(neg, dtype=np.float64).reshape(-1, 2)
    return np.ascontiguousarray(image), pos, neg, region


def _seed_pixels(points: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(M, 2) int (row, col) of the pixels containing each point, points outside the image dropped."""
    rc = np.rint(points[:, ::-1]).astype(int).reshape(-1, 2)
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < shape[0]) & (rc[:, 1] >= 0) & (rc[:, 1] < shape[1])
    return rc[inside]


def _discs(points: np.ndarray, shape: tuple[int, int], radius: int) -> np.ndarray:
    """(H, W) bool union of discs of ``radius`` pixels around the points."""
    import cv2

    canvas = np.zeros(shape, dtype=np.uint8)
    for row, col in _seed_pixels(points, shape):
        cv2.circle(canvas, (int(col), int(row)), int(radius), 1, thickness=-1)
    return canvas.astype(bool)


def geodesic_segment(
    image: np.ndarray, pos: np.ndarray, neg: np.ndarray, region: np.ndarray, colour_weight: float = 0.1
) -> np.ndarray:
    """Label each region pixel by its geodesically nearest prompt (positive → True).

    The path cost between 4-neighbours is ``1 + colour_weight · ‖ΔRGB‖`` (0–255 scale), so regions grow
    from the prompts along uniform colour and meet at colour edges; without edges it is a Voronoi split
    of the region among the prompts. Paths never leave ``region``.

    Args:
        image: (H, W, 3) uint8 RGB.
        pos: (P, 2) float (u, v) positive prompts.
        neg: (Q, 2) float (u, v) negative prompts.
        region: (H, W) bool.
        colour_weight: cost per unit of RGB difference, relative to one pixel step.

    Returns:
        (H, W) bool mask within ``region``; pixels no prompt reaches are False.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    image, pos, neg, region = _check_inputs(image, pos, neg, region)
    height, width = region.shape
    index = -np.ones(region.shape, dtype=np.int64)
    index[region] = np.arange(int(region.sum()))
    colour = image.astype(np.float64)
    rows, cols, costs = [], [], []
    for d_row, d_col in ((0, 1), (1, 0)):
        a = index[: height - d_row, : width - d_col]
        b = index[d_row:, d_col:]
        ok = (a >= 0) & (b >= 0)
        diff = colour[: height - d_row, : width - d_col] - colour[d_row:, d_col:]
        cost = 1.0 + colour_weight * np.linalg.norm(diff, axis=-1)
        rows.append(a[ok])
        cols.append(b[ok])
        costs.append(cost[ok])
    n_nodes = int(region.sum())
    graph = coo_matrix(
        (np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))), shape=(n_nodes, n_nodes)
    ).tocsr()
    seeds, is_pos = [], []
    for points, label in ((pos, True), (neg, False)):
        for row, col in _seed_pixels(points, region.shape):
            if index[row, col] >= 0:
                seeds.append(index[row, col])
                is_pos.append(label)
    mask = np.zeros(region.shape, dtype=bool)
    if not seeds or not any(is_pos):
        return mask
    if all(is_pos):
        return region.copy()
    _, _, sources = dijkstra(
        graph, directed=False, indices=np.asarray(seeds), return_predecessors=True, min_only=True
    )
    positive_nodes = np.asarray(seeds)[np.asarray(is_pos)]
    mask[region] = np.isin(sources, positive_nodes)
    return mask


@dataclass(frozen=True)
class GrabCutSegmenter:
    """OpenCV GrabCut seeded by point prompts, restricted to a region; deterministic.

    The GrabCut mask starts as *sure background* outside ``region``; discs of ``disc_radius_px`` around
    the positive prompts are *sure foreground*, around negative prompts *sure background* (positive
    discs win where they overlap). The rest of the region is *probable foreground* where
    :func:`geodesic_segment` gives it to a positive prompt and *probable background* otherwise. (All
    probable background was tried first: the background colour model then learns the foreground's
    colours too, and GrabCut never grows the foreground beyond the discs.)

    GrabCut degenerates when a colour model has too few samples (it raises), or when its result is
    trivial — nothing beyond the positive discs, or the whole region except the negative discs. Then
    :func:`geodesic_segment` answers instead, which only needs the prompts. ``last_method`` is not kept
    (the class is frozen and stateless); call :meth:`segment_with_info` to learn which path ran.

    Attributes:
        iterations: GrabCut iterations.
        disc_radius_px: radius of the sure-label discs around prompts, pixels.
        colour_weight: fallback path cost per RGB unit (see :func:`geodesic_segment`).
        seed: OpenCV RNG seed set before GrabCut (its GMM initialisation draws random numbers).
    """

    iterations: int = 5
    disc_radius_px: int = 2
    colour_weight: float = 0.1
    seed: int = 0

    def segment(self, image: np.ndarray, pos: np.ndarray, neg: np.ndarray, region: np.ndarray) -> np.ndarray:
        """See :meth:`PromptSegmenter.segment`."""
        return self.segment_with_info(image, pos, neg, region)[0]

    def segment_with_info(
        self, image: np.ndarray, pos: np.ndarray, neg: np.ndarray, region: np.ndarray
    ) -> tuple[np.ndarray, str]:
        """Like :meth:`segment`, also naming the path that produced the mask.

        Returns:
            (H, W) bool mask and ``"grabcut"`` or ``"geodesic"`` (the fallback) or ``"empty"`` (no
            positive prompt inside the region).
        """
        import cv2

        image, pos, neg, region = _check_inputs(image, pos, neg, region)
        shape = region.shape
        sure_fg = _discs(pos, shape, self.disc_radius_px) & region
        if not sure_fg.any():
            return np.zeros(shape, dtype=bool), "empty"
        sure_bg = (_discs(neg, shape, self.disc_radius_px) | ~region) & ~sure_fg
        init = np.full(shape, cv2.GC_BGD, dtype=np.uint8)
        init[region] = cv2.GC_PR_BGD
        init[geodesic_segment(image, pos, neg, region, self.colour_weight)] = cv2.GC_PR_FGD
        init[sure_bg] = cv2.GC_BGD
        init[sure_fg] = cv2.GC_FGD
        result = None
        try:
            cv2.setRNGSeed(int(self.seed))
            bgd_model = np.zeros((1, 65), np.float64)
            fgd_model = np.zeros((1, 65), np.float64)
            mask = init.copy()
            cv2.grabCut(
                image[:, :, ::-1].copy(), mask, None, bgd_model, fgd_model, int(self.iterations),
                cv2.GC_INIT_WITH_MASK,
            )  # fmt: skip
            result = ((mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)) & region
        except cv2.error:
            result = None
        undecided = region & ~sure_fg & ~sure_bg
        if result is not None and undecided.any():
            grown = (result & undecided).sum()
            if 0 < grown < undecided.sum():
                return result, "grabcut"
        return geodesic_segment(image, pos, neg, region, self.colour_weight), "geodesic"


def sam_point_prompts(pos: np.ndarray, neg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Our prompts as SAM's ``point_coords`` (N, 2) float32 (x, y) and ``point_labels`` (N,) int.

    SAM takes (x, y) = (column, row) and adds 0.5 itself to reach a pixel centre (its prompt encoder's
    "shift to center of pixel"), i.e. it treats integer coordinates as pixel indices — which is our
    integer-pixel-centre convention, so coordinates pass unchanged. Positives are label 1, negatives 0.
    """
    pos = np.asarray(pos, dtype=np.float32).reshape(-1, 2)
    neg = np.asarray(neg, dtype=np.float32).reshape(-1, 2)
    coords = np.concatenate([pos, neg], axis=0)
    labels = np.concatenate([np.ones(len(pos), dtype=np.int64), np.zeros(len(neg), dtype=np.int64)])
    return coords, labels


class SamSegmenter:
    """Segment Anything (``segment-anything``) with a local checkpoint; nothing is downloaded.

    The model loads on the first :meth:`segment` call. SAM returns three candidate masks with predicted
    IoU scores; each is restricted to the region and the highest-scoring non-empty one is returned.
    ``segment-anything`` imports ``torchvision``, which does not import beside this project's torch on
    some machines; the error then says so.
    """

    def __init__(
        self,
        checkpoint_path: Path | str,
        model_type: str = "vit_b",
        device: str = "cpu",
        predictor: Any | None = None,
    ) -> None:
        """Remember where the model is; load nothing yet.

        Args:
            checkpoint_path: SAM checkpoint file (e.g. ``sam_vit_b_01ec64.pth``).
            model_type: key of ``segment_anything.sam_model_registry`` (``vit_b``, ``vit_l``, ``vit_h``).
            device: torch device for the model.
            predictor: an object with SAM's ``SamPredictor`` interface (``set_image``, ``predict``) to use
                instead of loading the checkpoint (tests inject a fake).
        """
        self.checkpoint_path = Path(checkpoint_path)
        self.model_type = model_type
        self.device = device
        self._predictor = predictor

    def _load(self) -> Any:
        if self._predictor is not None:
            return self._predictor
        if not self.checkpoint_path.is_file():
            raise SegmenterUnavailable(f"SAM: checkpoint file {self.checkpoint_path} does not exist")
        try:
            import torchvision  # noqa: F401  (segment_anything needs it; name it in the error)
        except Exception as error:  # a broken torchvision raises more than ImportError
            raise SegmenterUnavailable(
                f"SAM: package 'torchvision' does not import ({type(error).__name__}: {error}); "
                "segment-anything needs it"
            ) from error
        try:
            from segment_anything import SamPredictor, sam_model_registry
        except ImportError as error:
            raise SegmenterUnavailable(
                f"SAM: package 'segment-anything' is not installed ({error}); `pip install segment-anything`"
            ) from error
        if self.model_type not in sam_model_registry:
            raise SegmenterUnavailable(
                f"SAM: unknown model_type '{self.model_type}'; known: {sorted(sam_model_registry)}"
            )
        import torch

        # SAM's builder calls torch.load without weights_only; load safely ourselves (conventions.md).
        model = sam_model_registry[self.model_type](checkpoint=None)
        state = torch.load(self.checkpoint_path, map_location="cpu", weights_only=True)
        model.load_state_dict(state)
        model.to(self.device).eval()
        self._predictor = SamPredictor(model)
        return self._predictor

    def segment(self, image: np.ndarray, pos: np.ndarray, neg: np.ndarray, region: np.ndarray) -> np.ndarray:
        """See :meth:`PromptSegmenter.segment`.

        Raises:
            SegmenterUnavailable: checkpoint, ``torchvision`` or ``segment-anything`` missing.
        """
        image, pos, neg, region = _check_inputs(image, pos, neg, region)
        if len(pos) == 0:
            return np.zeros(region.shape, dtype=bool)
        predictor = self._load()
        coords, labels = sam_point_prompts(pos, neg)
        predictor.set_image(image)  # SAM's default image_format is RGB
        masks, scores, _ = predictor.predict(point_coords=coords, point_labels=labels, multimask_output=True)
        masks = np.asarray(masks, dtype=bool) & region[None]
        scores = np.where(masks.any(axis=(1, 2)), np.asarray(scores, dtype=np.float64), -np.inf)
        if not np.isfinite(scores).any():
            return np.zeros(region.shape, dtype=bool)
        return masks[int(np.argmax(scores))]
