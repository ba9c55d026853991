"""Named scenes the tests and benchmarks share, and the truth as the tables ARAS writes."""

from __future__ import annotations

import numpy as np
import pandas as pd

from aras.synthetic.slope import JointSetSpec, SlopeSpec, SyntheticScene


def well_exposed_spec(seed: int = 3, gentle_spacing_m: float = 1.5, **overrides) -> SlopeSpec:
    """Three sets a face dipping 75/160 shows well: one steep each side, one gentle."""
    sets = [JointSetSpec(65, 215, 150, 1.2), JointSetSpec(80, 105, 150, 1.2),
            JointSetSpec(12, 190, 150, gentle_spacing_m)]
    base = dict(sets=sets, face_dip=75, face_dip_direction=160, width_m=14, bench_height_m=6,
                density_pts_m2=400, seed=seed, n_bushes=2)
    base.update(overrides)
    return SlopeSpec(**base)


def truth_joints_table(scene: SyntheticScene) -> pd.DataFrame:
    """The generator's exposed joints in the columns of `joints.parquet` (input coordinates)."""
    rows = []
    for j in scene.truth["joints"]:
        n = np.asarray(j["normal"])
        rows.append({"joint_id": j["joint_id"], "set_id": j["set_id"], "normal_x": n[0],
                     "normal_y": n[1], "normal_z": n[2], "d": j["d"], "centroid_x": j["centroid"][0],
                     "centroid_y": j["centroid"][1], "centroid_z": j["centroid"][2],
                     "n_points": j["n_points"], "dip_deg": j["dip"],
                     "dip_direction_deg": j["dip_direction"], "area_m2": j["area_m2"]})
    return pd.DataFrame(rows)


def truth_point_rows(scene: SyntheticScene, table: pd.DataFrame) -> np.ndarray:
    """Per point, the row of `table` (a `truth_joints_table`) holding its truth joint (-1 none)."""
    remap = np.full(int(scene.joint_id.max()) + 2, -1)
    remap[table["joint_id"].to_numpy()] = np.arange(len(table))
    return remap[scene.joint_id]
