"""The survey's cloud: read from its folder (or made from its photos)."""


import time

from dagster import AssetExecutionContext, asset

from aras.io import PointCloud, read_cloud
from assets.survey.common import log_progress, survey_partitions, user_errors
from resources.survey import SurveyRoot, gcp_file


@asset(partitions_def=survey_partitions, group_name="survey", code_version="5")
def survey_cloud(context: AssetExecutionContext, survey_root: SurveyRoot) -> PointCloud:
    """The point cloud of one survey, in its own coordinates."""
    started = time.perf_counter()
    survey = context.partition_key
    with user_errors():
        source = survey_root.cloud_path(survey)
        if source.is_dir():  # photos only: structure from motion first
            from aras.photogrammetry.ingest import ingest_images

            folder = survey_root.survey_dir(survey)
            gcp = gcp_file(folder)  # the survey's gcp.csv refines the georeference, as --gcp
            meta = ingest_images(source, folder / ".aras" / "photos_cloud.laz", gcp=gcp,
                                 progress=log_progress(context))
            context.log.info(f"photos -> cloud: {meta}")
            source = folder / ".aras" / "photos_cloud.laz"
        cloud = read_cloud(source)  # georeferenced or not, from the ingest's JSON beside it
    lo, hi = cloud.xyz.min(axis=0), cloud.xyz.max(axis=0)
    context.add_output_metadata({
        "duration_s": round(time.perf_counter() - started, 3),
        "source": str(source), "n_points": len(cloud), "has_rgb": cloud.rgb is not None,
        "extent_m": [round(float(v), 2) for v in hi - lo], "crs": cloud.crs_wkt or "not stored",
        "georeferenced": cloud.georeferenced,
    })
    return cloud



