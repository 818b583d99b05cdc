"""``jaxrtg info``: versions of jaxrtg and its dependencies, and the JAX devices."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("info", help="print versions and JAX devices")
    p.set_defaults(func=run)


def run(args) -> int:
    import importlib.metadata as md

    import jax

    import jaxrtg

    print(f"jaxrtg {jaxrtg.__version__}")
    for dist in ("jax", "jaxlib", "numpy", "scipy", "trimesh", "libigl", "OpenImageIO"):
        try:
            version = md.version(dist)
        except md.PackageNotFoundError:
            version = "not installed"
        print(f"{dist:12s} {version}")
    print(f"backend      {jax.default_backend()}")
    for d in jax.devices():
        print(f"device       {d.id}: {d.device_kind} ({d.platform})")
    return 0
