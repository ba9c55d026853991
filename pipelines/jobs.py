"""Jobs: the joint graph per survey."""

from dagster import AssetSelection, define_asset_job

from pipelines.partitions import survey_partitions

survey_job = define_asset_job(
    "survey_job", selection=AssetSelection.groups("survey"), partitions_def=survey_partitions,
    description="Cloud to joint sets and spacing for one survey partition.",
)

characterisation_job = define_asset_job(
    "characterisation_job", selection=AssetSelection.groups("characterisation"),
    partitions_def=survey_partitions,
    description="Persistence, roughness, block size, the ISRM summary and exports for a survey.",
)
