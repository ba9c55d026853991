"""One generated slope, extracted and characterised once for the characterisation tests."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from aras.characterise import Characterisation, characterise
from aras.io import PointCloud
from aras.pipeline import ExtractionResult, extract_joints
from aras.synthetic.presets import well_exposed_spec
from aras.synthetic.slope import SyntheticScene, generate_slope


@dataclass
class Characterised:
    scene: SyntheticScene
    cloud: PointCloud
    result: ExtractionResult
    char: Characterisation


@pytest.fixture(scope="session")
def characterised() -> Characterised:
    scene = generate_slope(well_exposed_spec())
    cloud = PointCloud(scene.xyz, rgb=scene.rgb)
    result = extract_joints(cloud)
    return Characterised(scene, cloud, result, characterise(result, cloud))
