"""Command-line flags shared by commands that run the extraction chain."""

from __future__ import annotations

import argparse
from dataclasses import fields

from aras.pipeline import ExtractParams

CHOICES = {"segmentation": ["region", "dbscan"], "set_method": ["watson", "dbscan"]}


def add_extract_options(parser: argparse.ArgumentParser, note: str = "") -> None:
    """One flag per ExtractParams field (--voxel-m, --segmentation, ...), library defaults."""
    defaults = ExtractParams()
    for f in fields(ExtractParams):
        value = getattr(defaults, f.name)
        parser.add_argument("--" + f.name.replace("_", "-"), type=type(value), default=value,
                            choices=CHOICES.get(f.name), help=f"{note}(default {value})")


def extract_params(args: argparse.Namespace) -> ExtractParams:
    return ExtractParams(**{f.name: getattr(args, f.name) for f in fields(ExtractParams)})
