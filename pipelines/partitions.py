"""Partitions of both asset graphs."""

from assets.survey.common import survey_partitions

__all__ = ["survey_partitions"]
