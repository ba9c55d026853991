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
_CHAR_PARTS = {"persistence": PersistenceParams, "roughness": RoughnessParams}
_char_fields = {f.name: (part, f) for part, cls in _CHAR_PARTS.items() for f in fields(cls)}
assert len(_char_fields) == sum(len(fields(c)) for c in _CHAR_PARTS.values()), \
    "persistence and roughness parameters share a name: one resource cannot hold both"
_CharacterisationBase = create_model(  # type: ignore[call-overload]
    "_CharacterisationBase",
    __base__=ConfigurableResource,
    **{name: (type(getattr(getattr(_CHAR_DEFAULTS, part), name)),
              getattr(getattr(_CHAR_DEFAULTS, part), name))
       for name, (part, _) in _char_fields.items()},
    scan_azimuth_deg=(float | None, _CHAR_DEFAULTS.scan_azimuth_deg),  # None: the face's strike
    scan_plunge_deg=(float, _CHAR_DEFAULTS.scan_plunge_deg),
)


class CharacterisationSettings(_CharacterisationBase):  # type: ignore[misc, valid-type]
    """Persistence (coplanar merge, outline) and roughness (profile sampling) choices, and the
    scanline of the Terzaghi correction (see CharacteriseParams); as `aras characterise`'s
    options."""

    def params(self) -> CharacteriseParams:
        parts = {part: cls(**{f.name: getattr(self, f.name) for f in fields(cls)})
                 for part, cls in _CHAR_PARTS.items()}
        return CharacteriseParams(**parts, scan_azimuth_deg=self.scan_azimuth_deg,
                                  scan_plunge_deg=self.scan_plunge_deg)
