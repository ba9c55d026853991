"""The extraction and characterisation parameters as resources, editable in the launchpad
and kept with each run.

Built from `aras.pipeline.ExtractParams` and `aras.characterise.CharacteriseParams`, so the
library's defaults are the only ones.
"""

from __future__ import annotations

from dataclasses import fields

from dagster import ConfigurableResource
from pydantic import create_model

from aras.characterise import CharacteriseParams
from aras.persistence import PersistenceParams
from aras.pipeline import ExtractParams
from aras.roughness import RoughnessParams

_DEFAULTS = ExtractParams()

_ExtractionBase = create_model(  # type: ignore[call-overload]
    "_ExtractionBase",
    __base__=ConfigurableResource,
    **{f.name: (type(getattr(_DEFAULTS, f.name)), getattr(_DEFAULTS, f.name))
       for f in fields(ExtractParams)},
)


class ExtractionSettings(_ExtractionBase):  # type: ignore[misc, valid-type]
    """Voxel size, segmentation and set-clustering choices (see ExtractParams)."""

    labeller: str = "auto"  # auto | geometric | pointnet

    def params(self) -> ExtractParams:
        return ExtractParams(**{f.name: getattr(self, f.name) for f in fields(ExtractParams)})


_CHAR_DEFAULTS = CharacteriseParams()
assert not {f.name for f in fields(PersistenceParams)} & {f.name for f in fields(RoughnessParams)}, \
    "persistence and roughness parameters share a name: one resource cannot hold both"
_CharacterisationBase = create_model(  # type: ignore[call-overload]
    "_CharacterisationBase",
    __base__=ConfigurableResource,
    **{f.name: (type(getattr(_CHAR_DEFAULTS.persistence, f.name)),
                getattr(_CHAR_DEFAULTS.persistence, f.name)) for f in fields(PersistenceParams)},
    **{f.name: (type(getattr(_CHAR_DEFAULTS.roughness, f.name)),
                getattr(_CHAR_DEFAULTS.roughness, f.name)) for f in fields(RoughnessParams)},
)


class CharacterisationSettings(_CharacterisationBase):  # type: ignore[misc, valid-type]
    """Persistence (coplanar merge, outline) and roughness (profile sampling) choices, and the
    scanline of the Terzaghi correction (see CharacteriseParams); as `aras characterise`'s
    options."""

    scan_azimuth_deg: float | None = None  # None: along the face's strike
    scan_plunge_deg: float = 0.0

    def params(self) -> CharacteriseParams:
        return CharacteriseParams(
            persistence=PersistenceParams(**{f.name: getattr(self, f.name)
                                             for f in fields(PersistenceParams)}),
            roughness=RoughnessParams(**{f.name: getattr(self, f.name)
                                         for f in fields(RoughnessParams)}),
            scan_azimuth_deg=self.scan_azimuth_deg, scan_plunge_deg=self.scan_plunge_deg)
