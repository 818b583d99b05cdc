"""jaxrtg: real-time geometry synthesis in JAX.

Rooms (subpackages), each with a NumPy twin in ``reference/``:

- ``jaxrtg.mesh``: host-side meshes, loading, topology, validation, built-in meshes.
- ``jaxrtg.scene``: cameras, lights, materials, scenes (Cornell box, OBJ+MTL loading).
- ``jaxrtg.raster``: the scatter-min rasterizer (G-buffers, point splats).
- ``jaxrtg.image``: image I/O through OpenImageIO, quality metrics.
- ``jaxrtg.subdiv``: subdivision surfaces with basis function tables.
- ``jaxrtg.lod``: ManyLoDs, many-view level-of-detail cuts.
- ``jaxrtg.aa``: adaptive supersampling for deferred shading.
- ``jaxrtg.gi``: global illumination from ManyLoDs cuts (instant radiosity with ISMs).
"""

from jaxrtg.errors import CapacityError, InputError
from jaxrtg.compile_cache import enable_compilation_cache, enable_from_environment
from jaxrtg import mesh, scene, raster, image, subdiv, lod, aa, gi

enable_from_environment()  # JAXRTG_COMPILATION_CACHE=folder: opt-in persistent compile cache

__version__ = "0.1.0"

__all__ = [
    "InputError",
    "CapacityError",
    "enable_compilation_cache",
    "mesh",
    "scene",
    "raster",
    "image",
    "subdiv",
    "lod",
    "aa",
    "gi",
    "__version__",
]
