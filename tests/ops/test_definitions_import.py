"""The code location loads without the heavy libraries only some steps use.

A run launched from the UI uses the default multiprocess executor: each step is a new process
that imports `pipelines.definitions` again, as does each sensor or schedule tick. Torch (the
PointNet resources and training assets), pyplot, scipy's submodules and the mission planner's
GIS libraries were over half of that import, paid on every step of every run; they are
imported in the functions (or steps) that use them. numpy and pandas stay: the domain's data
types, which most steps load their inputs with anyway.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

# top-level packages the definitions must load without (their steps import them)
DEFERRED = ("torch", "matplotlib", "scipy", "sklearn", "rasterio", "pyproj", "shapely",
            "contourpy", "fast_tsp", "open3d", "pycolmap", "cv2", "PIL", "laspy", "duckdb",
            "pyogrio")


def test_definitions_load_without_the_heavy_libraries():
    code = ("import json, sys\n"
            "from pipelines.definitions import defs\n"
            "assert defs.resolve_job_def('survey_job') is not None\n"
            "print(json.dumps(sorted(sys.modules)))\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    loaded = json.loads(proc.stdout.strip().splitlines()[-1])
    heavy = sorted(m for m in loaded if m.split(".")[0] in DEFERRED)
    assert not heavy, f"loading pipelines.definitions imported {heavy}"
    # the PointNet network (an nn.Module at class definition) and the mission planner too
    assert not [m for m in loaded if m.startswith(("aras.pointnet.model", "aras.pointnet.train",
                                                   "aras.pointnet.infer", "aras.missions."))]
