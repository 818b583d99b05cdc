"""Write osd_tangents.npz: OpenSubdiv 3.5's limit positions and limit tangents at level 2 of a
few untagged meshes, the oracle of tests/subdiv/test_normals.py's limit-normal comparison.

Run (needs libosd-dev and g++; the tests read the committed .npz, never the program):
    g++ -std=c++17 -O2 tests/subdiv/data/osd_limit_tangents.cpp -losdCPU -o /tmp/osd_limit_tangents
    .venv/bin/python tests/subdiv/data/make_osd_tangents.py /tmp/osd_limit_tangents
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SHARED = HERE.parents[2] / ".." / "shared" / "data" / "meshes"
CASES = [("catmark_cube", "catmark", SHARED / "creases" / "opensubdiv" / "catmark_cube.obj"),
         ("loop_icosahedron", "loop", SHARED / "creases" / "opensubdiv" / "loop_icosahedron.obj"),
         ("spot_control_mesh", "catmark", SHARED / "quad" / "spot_control_mesh.obj"),
         ("irregular", "catmark", None)]
LEVEL = 2


def main(program: str) -> None:
    sys.path.insert(0, str(HERE.parents[2]))
    import jaxrtg

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, scheme, path in CASES:
            if path is None:
                path = Path(tmp) / f"{name}.obj"
                jaxrtg.mesh.save(path, jaxrtg.mesh.irregular())
            text = subprocess.run([program, str(path), scheme, str(LEVEL)], capture_output=True,
                                  text=True, check=True).stdout
            rows = [ln.split()[1:] for ln in text.splitlines() if ln.startswith("p ")]
            faces = [ln.split()[1:] for ln in text.splitlines() if ln.startswith("f ")]
            data = np.array(rows, np.float64)
            out[f"{name}_positions"] = data[:, 0:3]
            out[f"{name}_t1"] = data[:, 3:6]
            out[f"{name}_t2"] = data[:, 6:9]
            out[f"{name}_faces"] = np.array(faces, np.int32)
            out[f"{name}_scheme"] = np.array(scheme)
    np.savez_compressed(HERE / "osd_tangents.npz", level=LEVEL, **out)


if __name__ == "__main__":
    main(sys.argv[1])
