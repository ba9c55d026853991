"""One generated slope, extracted and characterised once for the characterisation tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

from aras.characterise import Characterisation, characterise
from aras.io import PointCloud
from aras.pipeline import ExtractionResult, extract_joints
from aras.synthetic.presets import truth_joints_table, well_exposed_spec
from aras.synthetic.slope import SyntheticScene, generate_slope

char_spec = well_exposed_spec  # the characterisation tests' scene
truth_joint_table = truth_joints_table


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
