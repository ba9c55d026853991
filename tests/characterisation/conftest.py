"""One generated slope, extracted and characterised once for the characterisation tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

from aras.characterise import Characterisation, characterise
from aras.io import PointCloud
from aras.pipeline import ExtractionResult, extract_joints
from aras.synthetic.slope import JointSetSpec, SlopeSpec, SyntheticScene, generate_slope

# Three well-exposed sets on a face dipping 75/160 (steep each side, one gentle).
CHAR_SETS = [JointSetSpec(65, 215, 150, 1.2), JointSetSpec(80, 105, 150, 1.2),
             JointSetSpec(12, 190, 150, 1.5)]


def char_spec(seed: int = 3, **kw) -> SlopeSpec:
    base = dict(sets=CHAR_SETS, face_dip=75, face_dip_direction=160, width_m=14,
                bench_height_m=6, density_pts_m2=400, seed=seed, n_bushes=2)
    base.update(kw)
    return SlopeSpec(**base)


def truth_joint_table(scene: SyntheticScene) -> pd.DataFrame:
    """The generator's exposed joints as a joints table (input coordinates)."""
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
    """Per point, the row of `table` holding its truth joint (-1 none)."""
    remap = np.full(int(scene.joint_id.max()) + 2, -1)
    remap[table["joint_id"].to_numpy()] = np.arange(len(table))
    return remap[scene.joint_id]


@dataclass
class Characterised:
    scene: SyntheticScene
    cloud: PointCloud
    result: ExtractionResult
    char: Characterisation


@pytest.fixture(scope="session")
def characterised() -> Characterised:
    scene = generate_slope(char_spec())
    cloud = PointCloud(scene.xyz, rgb=scene.rgb)
    result = extract_joints(cloud)
    return Characterised(scene, cloud, result, characterise(result, cloud))
