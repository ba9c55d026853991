"""Jobs: the joint graph per survey, and the asset lists of the survey's two graphs (which
the definitions load and the sensors tell apart)."""

from dagster import AssetSelection, define_asset_job, load_assets_from_modules

from assets.survey import characterisation, ingest, labels, planes, segments, sets, tables, tiling
from pipelines.partitions import survey_partitions

survey_assets = load_assets_from_modules([ingest, tiling, labels, segments, planes, sets, tables])
characterisation_assets = load_assets_from_modules([characterisation])

survey_job = define_asset_job(
    "survey_job", selection=AssetSelection.groups("survey"), partitions_def=survey_partitions,
    description="Cloud to joint sets and spacing for one survey partition.",
)

characterisation_job = define_asset_job(
    "characterisation_job", selection=AssetSelection.groups("characterisation"),
    partitions_def=survey_partitions,
    description="Persistence, roughness, block size, the ISRM summary and exports for a survey.",
)
