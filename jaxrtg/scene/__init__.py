"""Cameras, lights, materials and scenes (core room: imports no technique)."""

from jaxrtg.scene.camera import Camera, stack_cameras
from jaxrtg.scene.lights import DirectionalLight, LightArrays, PointLight, pack_lights
from jaxrtg.scene.material import Material
from jaxrtg.scene.scene import Scene
from jaxrtg.scene.builtin import checker_texture, cornell_box
from jaxrtg.scene.from_mesh import from_mesh, key_light
from jaxrtg.scene.load import default_camera, from_srgb, lights_from_emitters, load, read_texture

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
    "from_mesh",
    "key_light",
    "checker_texture",
    "load",
    "default_camera",
    "lights_from_emitters",
    "read_texture",
    "from_srgb",
]
