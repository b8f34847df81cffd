"""The look of the synth-hoi human: per-vertex colours of clothes and skin with a mild procedural texture.

Each Anny vertex takes the region of its dominant skinning bone: skin (head, neck, eyes, hands, and the
forearms when the sleeves are short), shirt (spine, clavicles, shoulders, upper arms, forearms with long
sleeves), trousers (pelvis, legs, lowest spine bone) and shoes (feet, toes). Region colours are drawn per
sample; a band-limited solid texture (:class:`~arthoi_bench.render.texture.ProceduralTexture`, 4 cm,
±20 % luminance) evaluated at the rest-pose vertex positions modulates them, so the pattern moves with
the body. The human is thereby plainly distinguishable from the object and the floor.
"""

from __future__ import annotations

import colorsys

import numpy as np

from arthoi_bench.body.anny_model import AnnyBody
from arthoi_bench.render.texture import ProceduralTexture

_SKIN_TONES = [
    (0.96, 0.80, 0.69),
    (0.88, 0.67, 0.52),
    (0.74, 0.52, 0.37),
    (0.55, 0.37, 0.25),
    (0.38, 0.25, 0.17),
]
_TROUSERS = [
    (0.15, 0.18, 0.30),
    (0.25, 0.25, 0.27),
    (0.55, 0.48, 0.35),
    (0.12, 0.12, 0.13),
    (0.30, 0.35, 0.45),
]


def _region(label: str, short_sleeves: bool) -> str:
    if label.startswith(("head", "neck", "eye", "wrist", "finger", "metacarpal")):
        return "skin"
    if label.startswith("lowerarm"):
        return "skin" if short_sleeves else "shirt"
    if label.startswith(("foot", "toe")):
        return "shoes"
    if label.startswith(("pelvis", "upperleg", "lowerleg", "spine05", "root")):
        return "trousers"
    return "shirt"


def human_vertex_colors(body: AnnyBody, rest_vertices: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(V, 3) float RGB in [0, 1] per Anny vertex.

    Args:
        body: the Anny body (its skinning weights decide the regions).
        rest_vertices: (V, 3) vertices in the rest (or idle) pose, metres, body frame.
        rng: draws the colours, the sleeve length and the texture seed.
    """
    model = body.assets.model
    weights, indices = model.vertex_bone_weights, model.vertex_bone_indices
    dominant = indices.gather(1, weights.argmax(dim=1, keepdim=True))[:, 0].cpu().numpy()
    labels = list(model.bone_labels)
    short_sleeves = bool(rng.random() < 0.5)
    hue, saturation, value = rng.uniform(0, 1), rng.uniform(0.45, 0.8), rng.uniform(0.45, 0.8)
    colors = {
        "skin": np.array(_SKIN_TONES[int(rng.integers(len(_SKIN_TONES)))]),
        "shirt": np.array(colorsys.hsv_to_rgb(hue, saturation, value)),
        "trousers": np.array(_TROUSERS[int(rng.integers(len(_TROUSERS)))]),
        "shoes": np.full(3, rng.uniform(0.08, 0.3)),
    }
    region_of_bone = [_region(label, short_sleeves) for label in labels]
    base = np.array([colors[region_of_bone[b]] for b in dominant])
    texture = ProceduralTexture(
        seed=int(rng.integers(2**31)), base_color=(0.5, 0.5, 0.5), feature_scale=0.04, contrast=0.2,
        hue_variation=0.0,
    )  # fmt: skip
    modulation = texture(rest_vertices).mean(axis=1, keepdims=True) / 0.5  # luminance around 1
    return np.clip(base * modulation, 0.0, 1.0)
