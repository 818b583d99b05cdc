"""Light sources. Radiometric conventions: colours are linear RGB, intensities in W/sr (point) and
W/m² (directional); a point light gives irradiance ``intensity * color * cos / d²`` at distance d."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxrtg.errors import InputError


def _vec3(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be 3 finite numbers, got {v!r}")
    return a


@dataclasses.dataclass(frozen=True)
class PointLight:
    """Isotropic point light. ``intensity`` is radiant intensity (irradiance = I·cos/d²)."""

    position: np.ndarray
    color: np.ndarray = dataclasses.field(default_factory=lambda: np.ones(3))
    intensity: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "position", _vec3(self.position, "PointLight.position"))
        object.__setattr__(self, "color", _vec3(self.color, "PointLight.color"))
        if not (np.isfinite(self.intensity) and self.intensity >= 0):
            raise InputError(f"PointLight.intensity must be >= 0, got {self.intensity}")


@dataclasses.dataclass(frozen=True)
class DirectionalLight:
    """Light from infinitely far away, travelling along ``direction`` (unit after construction)."""

    direction: np.ndarray
    color: np.ndarray = dataclasses.field(default_factory=lambda: np.ones(3))
    intensity: float = 1.0

    def __post_init__(self):
        d = _vec3(self.direction, "DirectionalLight.direction")
        n = np.linalg.norm(d)
        if n == 0:
            raise InputError("DirectionalLight.direction must be non-zero")
        object.__setattr__(self, "direction", d / n)
        object.__setattr__(self, "color", _vec3(self.color, "DirectionalLight.color"))
        if not (np.isfinite(self.intensity) and self.intensity >= 0):
            raise InputError(f"DirectionalLight.intensity must be >= 0, got {self.intensity}")


@dataclasses.dataclass(frozen=True)
class LightArrays:
    """Lights packed as arrays for batched shading: positions (L,3), colors (L,3) premultiplied by
    intensity, and a flag (L,) bool that is True for directional lights (position then holds the
    direction *towards* the light)."""

    positions: np.ndarray
    colors: np.ndarray
    directional: np.ndarray

    @property
    def count(self) -> int:
        return int(self.positions.shape[0])


def pack_lights(lights) -> LightArrays:
    """Pack ``lights``, a sequence of L PointLight / DirectionalLight, into :class:`LightArrays`
    ((L, 3) positions and colours, (L,) bool flags)."""
    lights = list(lights)
    pos, col, dirl = [], [], []
    for i, light in enumerate(lights):
        if isinstance(light, PointLight):
            pos.append(light.position)
            dirl.append(False)
        elif isinstance(light, DirectionalLight):
            pos.append(-light.direction)
            dirl.append(True)
        else:
            raise InputError(f"lights[{i}] is {type(light).__name__}, not a PointLight or DirectionalLight")
        col.append(light.color * light.intensity)
    if not lights:
        return LightArrays(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0,), bool))
    return LightArrays(np.stack(pos), np.stack(col), np.asarray(dirl, bool))
