"""Shared bits of the mission assets: the site partitions and PNG-as-markdown metadata."""

from __future__ import annotations

import base64

import dagster as dg

site_partitions = dg.DynamicPartitionsDefinition(name="site")
GROUP = "mission"


def png_md(png: bytes, alt: str) -> dg.MetadataValue:
    """A PNG embedded in markdown metadata, shown inline in the Dagster UI."""
    return dg.MetadataValue.md(f"![{alt}](data:image/png;base64,{base64.b64encode(png).decode()})")
