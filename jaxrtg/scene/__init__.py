"""Cameras, lights, materials and scenes (core room: imports no technique)."""

from jaxrtg.scene.camera import Camera, stack_cameras
from jaxrtg.scene.lights import DirectionalLight, LightArrays, PointLight, pack_lights
from jaxrtg.scene.material import Material
from jaxrtg.scene.scene import Scene
from jaxrtg.scene.builtin import checker_texture, cornell_box

__all__ = [
    "Camera",
    "stack_cameras",
    "PointLight",
    "DirectionalLight",
    "LightArrays",
    "pack_lights",
    "Material",
    "Scene",
    "cornell_box",
    "checker_texture",
]
