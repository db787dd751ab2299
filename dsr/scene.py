"""What a render should simulate: lights, material, background, sampling.

A :class:`Scene` is a plain immutable value.  :func:`dsr.render` simulates only what it asks for:
shadow rays only for lights with ``casts_shadows``, the specular term only when
``Material.specular > 0``, several rays per pixel only when ``samples > 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._layout import LIGHT_KINDS as _KINDS  # one list of kinds, the kernels' codes

__all__ = ["Light", "MAX_SAMPLES", "Material", "Scene"]

_SAMPLINGS = ("jitter", "grid")
#: Largest number of samples per pixel a Scene accepts.
MAX_SAMPLES = 256


def _colour(value, name: str, n: int = 3) -> tuple[float, ...]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0) or np.any(arr > 1):
        raise ValueError(f"{name} must be {n} numbers in [0, 1], got {value!r}")
    return tuple(float(v) for v in arr)


def _vec3(value, name: str) -> tuple[float, float, float]:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be three finite numbers, got {value!r}")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _nonneg(value, name: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v >= 0):
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return v


@dataclass(frozen=True)
class Light:
    """A light source (no distance attenuation, like VTK's default).

    Parameters
    ----------
    kind : {"headlight", "directional", "point"}, default: "headlight"
        ``headlight``: a directional light travelling along the camera's direction of projection
        (VTK's headlight).  ``directional``: parallel light travelling along ``direction``.
        ``point``: light radiating from ``position``.
    direction : (3,) float, optional
        Direction the light *travels* (world); required for ``directional``.  Normalised.
    position : (3,) float, optional
        World position; required for ``point``.
    colour : (3,) float in [0, 1], default: (1, 1, 1)
    intensity : float >= 0, default: 1.0
    casts_shadows : bool, default: False
        When True every lit hit casts one shadow ray towards this light through the volume.
    """

    kind: str = "headlight"
    direction: tuple[float, float, float] | None = None
    position: tuple[float, float, float] | None = None
    colour: tuple[float, float, float] = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    casts_shadows: bool = False

    def __post_init__(self):
        set_ = object.__setattr__
        if self.kind not in _KINDS:
            raise ValueError(f"light kind must be one of {_KINDS}, got {self.kind!r}")
        if self.kind == "directional":
            if self.direction is None:
                raise ValueError("a directional light needs a direction")
            d = np.asarray(_vec3(self.direction, "direction"))
            norm = float(np.linalg.norm(d))
            if not norm > 0:
                raise ValueError("light direction must be non-zero")
            set_(self, "direction", tuple(float(v) for v in d / norm))
        elif self.direction is not None:
            raise ValueError(f"a {self.kind} light takes no direction")
        if self.kind == "point":
            if self.position is None:
                raise ValueError("a point light needs a position")
            set_(self, "position", _vec3(self.position, "position"))
        elif self.position is not None:
            raise ValueError(f"a {self.kind} light takes no position")
        set_(self, "colour", _colour(self.colour, "light colour"))
        set_(self, "intensity", _nonneg(self.intensity, "intensity"))
        set_(self, "casts_shadows", bool(self.casts_shadows))

    @classmethod
    def headlight(cls, **kwargs) -> "Light":
        return cls("headlight", **kwargs)

    @classmethod
    def directional(cls, direction, **kwargs) -> "Light":
        return cls("directional", direction=direction, **kwargs)

    @classmethod
    def point(cls, position, **kwargs) -> "Light":
        return cls("point", position=position, **kwargs)


@dataclass(frozen=True)
class Material:
    """Phong material (Blinn–Phong specular, as VTK's OpenGL shaders).

    colour = ambient * C + sum over lights of intensity * light_colour *
    (diffuse * max(0, n.L) * C + specular * max(0, n.H)^exponent * specular_colour),
    each channel clipped to [0, 1].  ``C`` is ``colour`` on the front side of the surface (where
    the ray passes from values above ``iso`` to values at or below it) and ``back_colour`` on the
    other side.

    Parameters
    ----------
    ambient, diffuse, specular : float >= 0, default: 0.1, 0.8, 0.3
    exponent : float >= 0, default: 30.0
        Specular power.
    colour : (3,) float in [0, 1], default: (0.9, 0.75, 0.5)
    back_colour : (3,) float in [0, 1], optional
        Defaults to ``colour``.
    specular_colour : (3,) float in [0, 1], default: (1, 1, 1)

    References
    ----------
    .. [1] B. T. Phong, "Illumination for computer generated pictures", Communications of the
       ACM 18(6), 1975.
    .. [2] J. F. Blinn, "Models of light reflection for computer synthesized pictures",
       SIGGRAPH 1977 (the half vector).
    """

    ambient: float = 0.1
    diffuse: float = 0.8
    specular: float = 0.3
    exponent: float = 30.0
    colour: tuple[float, float, float] = (0.9, 0.75, 0.5)
    back_colour: tuple[float, float, float] | None = None
    specular_colour: tuple[float, float, float] = (1.0, 1.0, 1.0)

    def __post_init__(self):
        set_ = object.__setattr__
        for name in ("ambient", "diffuse", "specular", "exponent"):
            set_(self, name, _nonneg(getattr(self, name), name))
        set_(self, "colour", _colour(self.colour, "colour"))
        back = self.colour if self.back_colour is None else self.back_colour
        set_(self, "back_colour", _colour(back, "back_colour"))
        set_(self, "specular_colour", _colour(self.specular_colour, "specular_colour"))


@dataclass(frozen=True)
class Scene:
    """Lights, material, background and sampling of a render.

    Parameters
    ----------
    lights : sequence of Light, default: one headlight
    material : Material, default: Material()
    background : (3,) or (4,) float in [0, 1], default: (0, 0, 0, 1)
        RGB(A) of pixels that hit nothing; alpha defaults to 1 (opaque).
    samples : int, 1 <= samples <= MAX_SAMPLES (256), default: 1
        Rays per pixel for the colour (anti-aliasing).  Depth, normals and the hit mask always
        come from the ray through the pixel centre.  Capped because jitter keeps 16 bytes per
        sample and pixel (256 samples at 500×500 are 1 GiB) and more samples change no pixel
        visibly.
    sampling : {"jitter", "grid"}, default: "jitter"
        ``jitter``: one random position in each cell of an ``m x m`` stratification when
        ``samples = m²``, else uniform random positions (seeded by ``seed``); ``grid``: the cell
        centres of an ``m x m`` grid (``samples`` must be a perfect square).
    seed : int or numpy.random.Generator, default: 0
        Seed of the jitter; the same scene renders byte-identically.  A Generator is drawn from
        once, at construction, for an integer seed.
    shadow_bias : float > 0, default: 0.5
        Shadow rays start this far (in units of the smallest grid spacing) off the surface along
        its normal, so that the surface does not shadow itself ("acne").

    References
    ----------
    .. [1] R. L. Cook, "Stochastic sampling in computer graphics", ACM Transactions on
       Graphics 5(1), 1986 (stratified jitter).
    """

    lights: tuple[Light, ...] = field(default_factory=lambda: (Light.headlight(),))
    material: Material = field(default_factory=Material)
    background: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0)
    samples: int = 1
    sampling: str = "jitter"
    seed: int = 0
    shadow_bias: float = 0.5

    def __post_init__(self):
        set_ = object.__setattr__
        lights = tuple(self.lights)
        if not all(isinstance(light, Light) for light in lights):
            raise TypeError("lights must be dsr.Light instances")
        set_(self, "lights", lights)
        if not isinstance(self.material, Material):
            raise TypeError("material must be a dsr.Material")
        bg = tuple(np.asarray(self.background, dtype=float).ravel())
        if len(bg) == 3:
            bg = bg + (1.0,)
        set_(self, "background", _colour(bg, "background", 4))
        samples = int(self.samples)
        if not 1 <= samples <= MAX_SAMPLES or samples != self.samples:
            raise ValueError(f"samples must be an integer from 1 to {MAX_SAMPLES}, got {self.samples!r}")
        set_(self, "samples", samples)
        if self.sampling not in _SAMPLINGS:
            raise ValueError(f"sampling must be one of {_SAMPLINGS}, got {self.sampling!r}")
        if self.sampling == "grid" and math.isqrt(samples) ** 2 != samples:
            raise ValueError(f"grid sampling needs a perfect square of samples, got {samples}")
        if isinstance(self.seed, np.random.Generator):
            # a passed-in generator seeds the jitter once, here: the scene stays a plain value
            set_(self, "seed", int(self.seed.integers(2**63)))
        elif isinstance(self.seed, (bool, np.bool_)) or int(self.seed) != self.seed:
            raise ValueError(f"seed must be an integer or a numpy Generator, got {self.seed!r}")
        else:
            set_(self, "seed", int(self.seed))
        bias = float(self.shadow_bias)
        if not (math.isfinite(bias) and bias > 0):
            raise ValueError(f"shadow_bias must be > 0, got {self.shadow_bias!r}")
        set_(self, "shadow_bias", bias)

    @property
    def casts_shadows(self) -> bool:
        return any(light.casts_shadows for light in self.lights)

    def sample_offsets(self, height: int, width: int, rows: tuple[int, int] | None = None) -> np.ndarray:
        """Sub-pixel sample positions in ``[0, 1)²`` (x right, y down), float64.

        Shape ``(1, samples, 2)`` for a pattern shared by all pixels (one sample, or a grid),
        ``(height * width, samples, 2)`` for jitter – or, with ``rows=(first, stop)``, just
        the jitter of those image rows, ``((stop - first) * width, samples, 2)``: exactly
        those rows of the whole pattern, without drawing the others.
        """
        n = self.samples
        first, stop = (0, height) if rows is None else (int(rows[0]), int(rows[1]))
        if n == 1:
            return np.full((1, 1, 2), 0.5)
        m = math.isqrt(n)
        if self.sampling == "grid":
            cells = np.stack(np.meshgrid(np.arange(m), np.arange(m), indexing="xy"), -1)
            return ((cells.reshape(1, n, 2) + 0.5) / m).astype(np.float64)
        rng = np.random.default_rng(self.seed)
        # One 64-bit draw per double (PCG64): skipping the rows above the band leaves the
        # generator exactly where the whole pattern would reach row ``first``.
        rng.bit_generator.advance(first * width * n * 2)
        jitter = rng.random(((stop - first) * width, n, 2))
        if m * m != n:
            return jitter  # not a square: plain uniform jitter
        cells = np.stack(np.meshgrid(np.arange(m), np.arange(m), indexing="xy"), -1)
        return (cells.reshape(1, n, 2) + jitter) / m
