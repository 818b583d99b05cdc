"""Demo part: the mesh-info table of every built-in mesh (``out/mesh_info.md``)."""

from __future__ import annotations

from pathlib import Path

ORDER = 10


def run(out: Path) -> list[dict]:
    from jaxrtg.mesh import BUILTINS, validate
    from jaxrtg.mesh.info import describe, markdown_table

    meshes = [validate(make()) for make in BUILTINS.values()]
    infos = [describe(m) for m in meshes]
    path = Path(out) / "mesh_info.md"
    path.write_text("# Built-in meshes\n\nColumns as in `../shared/data/SOURCES.md` "
                    "(`jaxrtg mesh-info --builtin` prints the same).\n\n" + markdown_table(infos) + "\n")
    return [{"what": f"mesh-info table of {len(infos)} built-in meshes (all validated)",
             "file": str(path)}]
