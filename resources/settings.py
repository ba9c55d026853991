"""The extraction parameters as a resource, editable in the launchpad and kept with each run.

Built from `aras.pipeline.ExtractParams`, so the library's defaults are the only ones.
"""

from __future__ import annotations

from dataclasses import fields

from dagster import ConfigurableResource
from pydantic import create_model

from aras.pipeline import ExtractParams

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
