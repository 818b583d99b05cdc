"""Surface materials: Lambert diffuse plus Blinn–Phong (or GGX) specular, optional albedo texture."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError


@dataclasses.dataclass(frozen=True)
class Material:
    """A Lambert/Blinn–Phong material.

    Attributes:
        diffuse: (3,) linear RGB albedo in [0, 1]; multiplied by the texture when one is bound.
        specular: (3,) linear RGB specular colour.
        shininess: Blinn–Phong exponent (>= 0). The GGX option maps it to a roughness
            ``alpha = sqrt(2 / (shininess + 2))``.
        emission: (3,) emitted radiance (area lights such as the Cornell box lamp).
        texture: optional (H, W, C) float32 linear texture, row 0 at the top (t = 0, OpenImageIO's
            convention); uv (0, 0) is the bottom-left of the image as in OBJ files.
        name: the material's name in its file, for messages.
    """

    diffuse: np.ndarray = dataclasses.field(default_factory=lambda: np.full(3, 0.7))
    specular: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    shininess: float = 1.0
    emission: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    texture: np.ndarray | None = None
    name: str = ""

    def __post_init__(self):
        for field in ("diffuse", "specular", "emission"):
            v = np.asarray(getattr(self, field), dtype=np.float64).reshape(-1)
            if v.shape == (1,):
                v = np.repeat(v, 3)
            if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v < 0):
                raise InputError(f"Material {self.name!r}: {field} must be 3 finite values >= 0, got {v.tolist()}")
            object.__setattr__(self, field, v)
        if not (np.isfinite(self.shininess) and self.shininess >= 0):
            raise InputError(f"Material {self.name!r}: shininess must be >= 0, got {self.shininess}")
        if self.texture is not None:
            t = np.asarray(self.texture, dtype=np.float32)
            if t.ndim == 2:
                t = t[..., None]
            if t.ndim != 3 or t.shape[0] < 1 or t.shape[1] < 1:
                raise InputError(f"Material {self.name!r}: texture must be (H, W, C), got shape {t.shape}")
            if not np.all(np.isfinite(t)):
                raise InputError(f"Material {self.name!r}: texture has NaN or inf texels")
            object.__setattr__(self, "texture", t)
