"""Procedural, band-limited 3D colour textures for synthetic renders.

The texture is a *solid* texture: a colour field defined on 3D points given in a part's local
(canonical) frame, so that it moves rigidly with the part and a point tracker (e.g. OpenCV
Lucas-Kanade) sees features that follow the surface.

The field is a sum of random-direction plane waves (sinusoids) over a few octaves. A sum of many
randomly oriented plane waves approximates a band-limited Gaussian random field: blob-like, with
plenty of corner structure, and with no energy above the finest chosen spatial frequency, so it
does not alias as long as the finest wavelength spans a few (sub-)pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ProceduralTexture"]

# Opponent colour axes (orthonormal, both orthogonal to grey (1, 1, 1)).
_CHROMA_AXES = np.array(
    [
        [1.0, -1.0, 0.0],
        [1.0, 1.0, -2.0],
    ]
) / np.array([[np.sqrt(2.0)], [np.sqrt(6.0)]])


@dataclass(frozen=True, eq=False)
class ProceduralTexture:
    """Deterministic solid colour texture made of random plane waves.

    The luminance field and two chroma fields are each a weighted sum of the same ``M`` sinusoids
    ``sin(k_m . p + phi_m)`` with random unit directions, wavelengths spread log-uniformly over
    ``octaves`` octaves starting at ``0.75 * feature_scale``, and random phases. Each field is
    normalised to unit variance and squashed with ``tanh`` (sharper blob edges → better corners).
    The colour is::

        c = clip(base + contrast * max(base, 0.2) * l + hue_variation * (h1 * a1 + h2 * a2), 0, 1)

    with ``l, h1, h2`` in (-1, 1) and ``a1, a2`` opponent-colour axes orthogonal to grey.
    So luminance varies by about ±``contrast`` (relative) around ``base_color``; choose base
    colours with channels in about [0.25, 0.75] so the bright half is not clipped.

    With the default ``feature_scale = 0.02`` m and 3 octaves the wavelengths span about
    0.015–0.12 m: at 3–6 mm per pixel the finest wave covers 2.5–5 pixels (5–10 samples with 2×2
    supersampling), i.e. it is below the Nyquist limit.

    Attributes:
        seed: Integer seed or a ``np.random.Generator`` (consumed once, at construction).
        base_color: (3,) float RGB in [0, 1], the mean colour.
        feature_scale: Metres; the finest wavelength is ``0.75 * feature_scale``.
        contrast: Relative luminance amplitude (0.35 → about ±35 %).
        hue_variation: Amplitude of the chroma modulation, in RGB units.
        octaves: Number of octaves (each doubles the wavelength).
        waves_per_octave: Random directions per octave.
    """

    seed: int | np.random.Generator = 0
    base_color: np.ndarray | tuple[float, float, float] = (0.55, 0.45, 0.35)
    feature_scale: float = 0.02
    contrast: float = 0.35
    hue_variation: float = 0.08
    octaves: int = 3
    waves_per_octave: int = 10
    # Derived in __post_init__:
    _waves: np.ndarray = field(init=False, repr=False)  # (4, M) float32: wave vectors (rad/m); phases (rad)
    _mix: np.ndarray = field(init=False, repr=False)  # (M, 3) float32: luminance, chroma1, chroma2
    _base: np.ndarray = field(init=False, repr=False)  # (3,) float32
    _lum_amp: np.ndarray = field(init=False, repr=False)  # (3,) float32
    _chroma: np.ndarray = field(init=False, repr=False)  # (2, 3) float32

    def __post_init__(self) -> None:
        base = np.asarray(self.base_color, dtype=np.float64).reshape(-1)
        if base.shape != (3,) or np.any(base < 0.0) or np.any(base > 1.0):
            raise ValueError(f"base_color must be 3 floats in [0, 1], got {self.base_color!r}")
        if not self.feature_scale > 0.0:
            raise ValueError(f"feature_scale must be positive metres, got {self.feature_scale}")
        if self.octaves < 1 or self.waves_per_octave < 1:
            raise ValueError("octaves and waves_per_octave must be >= 1")
        rng = self.seed if isinstance(self.seed, np.random.Generator) else np.random.default_rng(self.seed)

        n_waves = self.octaves * self.waves_per_octave
        directions = rng.standard_normal((n_waves, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        # Octave o spans wavelengths [l0 * 2^o, l0 * 2^(o+1)); log-uniform jitter inside the octave.
        octave = np.repeat(np.arange(self.octaves), self.waves_per_octave)
        wavelengths = 0.75 * self.feature_scale * 2.0 ** (octave + rng.uniform(0.0, 1.0, n_waves))
        phases = rng.uniform(0.0, 2.0 * np.pi, n_waves)
        # Slightly more weight on coarse waves (spectrum ~ lambda^0.5): large blobs plus fine detail.
        amplitude = np.sqrt(wavelengths / wavelengths.min())
        # Luminance: every wave with the same |weight| (random sign), so no single wave dominates and the
        # field looks like isotropic noise rather than stripes; chroma: Gaussian weights.
        mix = rng.standard_normal((n_waves, 3))
        mix[:, 0] = rng.choice((-1.0, 1.0), n_waves)
        mix *= amplitude[:, None]
        # Normalise each field to unit variance (E[sin^2] = 1/2 for random phase).
        mix /= np.sqrt(0.5 * np.sum(mix**2, axis=0, keepdims=True))

        wave_vectors = (2.0 * np.pi / wavelengths)[:, None] * directions  # (M, 3)
        # Phases ride along as a 4th row so one matmul on homogeneous points gives k . p + phi.
        waves = np.vstack([wave_vectors.T, phases[None, :]])
        object.__setattr__(self, "_waves", np.ascontiguousarray(waves, dtype=np.float32))
        object.__setattr__(self, "_mix", mix.astype(np.float32))
        object.__setattr__(self, "_base", base.astype(np.float32))
        object.__setattr__(self, "_lum_amp", (self.contrast * np.maximum(base, 0.2)).astype(np.float32))
        object.__setattr__(self, "_chroma", (self.hue_variation * _CHROMA_AXES).astype(np.float32))

    @property
    def num_waves(self) -> int:
        """Number of plane waves ``M`` in the sum."""
        return int(self._waves.shape[1])

    @property
    def wavelength_range(self) -> tuple[float, float]:
        """(shortest, longest) wavelength of the plane waves, metres."""
        k = np.linalg.norm(self._waves[:3].astype(np.float64), axis=0)
        return float(2.0 * np.pi / k.max()), float(2.0 * np.pi / k.min())

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Evaluate the texture.

        Args:
            points: (N, 3) float, points in the part's local (canonical) frame, metres.

        Returns:
            (N, 3) float32 RGB colours in [0, 1].
        """
        pts = np.asarray(points)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"points must have shape (N, 3), got {pts.shape}")
        homogeneous = np.empty((pts.shape[0], 4), dtype=np.float32)
        homogeneous[:, :3] = pts
        homogeneous[:, 3] = 1.0
        phase = homogeneous @ self._waves  # (N, M): k_m . p + phi_m
        np.sin(phase, out=phase)
        fields = phase @ self._mix  # (N, 3): luminance, chroma 1, chroma 2 (unit variance)
        np.tanh(1.2 * fields, out=fields)
        colour = fields[:, :1] * self._lum_amp
        colour += self._base
        colour += fields[:, 1:] @ self._chroma
        np.clip(colour, 0.0, 1.0, out=colour)
        return colour
