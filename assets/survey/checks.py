"""Asset checks per survey partition, shown on each asset's Checks tab in the UI.

They are non-blocking ERROR checks: a bad survey fails its checks, its run still writes what it
found (for a look in the UI), and other surveys' runs are not touched. The thresholds are here,
named, so a site with unusual rock can see what "plausible" meant.
"""


import warnings

import numpy as np
import pandas as pd
from dagster import (
    AssetCheckExecutionContext,
    AssetCheckResult,
    AssetChecksDefinition,
    AssetCheckSeverity,
    PreviewWarning,
    asset_check,
)

from aras.io import PointCloud
from aras.labelling import LabelResult
from aras.pipeline import GEOREFERENCED
from assets.survey.common import survey_partitions
from assets.survey.ingest import survey_cloud
from assets.survey.labels import point_labels
from assets.survey.tables import joints, sets, spacing
from resources.survey import Warehouse

# Partitioned asset checks are a Dagster preview; its warning at every import of the code
# location (each `aras survey` command, `dagster dev`) buried the one line a user needs.
warnings.filterwarnings("ignore", message="Specifying a partitions_def on an AssetCheckSpec",
                        category=PreviewWarning)

MIN_POINTS = 5_000  # fewer cannot show a joint set on a face of a few metres
JOINT_FRACTION_RANGE = (0.02, 0.95)  # of analysis voxels; outside: labeller or input broken
MIN_JOINTS_PER_SET = 3  # a set is a family of planes; fewer is a coincidence, not a set

# The Parquet schemas of README.md ("aras extract" table): column -> numpy dtype kind.
SCHEMAS: dict[str, dict[str, str]] = {
    "sets": {"set_id": "i", "dip_deg": "f", "dip_direction_deg": "f", "normal_x": "f",
             "normal_y": "f", "normal_z": "f", "n_joints": "i", "n_points": "i", "fisher_k": "f",
             "alpha95_deg": "f"},
    "joints": {"joint_id": "i", "set_id": "i", "dip_deg": "f", "dip_direction_deg": "f",
               "normal_x": "f", "normal_y": "f", "normal_z": "f", "d": "f", "centroid_x": "f",
               "centroid_y": "f", "centroid_z": "f", "n_points": "i", "rmse_m": "f", "area_m2": "f"},
    "spacing": {"set_id": "i", "kind": "O", "mean_m": "f", "std_m": "f", "min_m": "f",
                "max_m": "f", "mode_m": "f", "n": "i"},
}


def _result(passed: bool, description: str, **metadata) -> AssetCheckResult:
    return AssetCheckResult(passed=passed, severity=AssetCheckSeverity.ERROR,
                            description=description, metadata=metadata)


def check_points(cloud: PointCloud) -> AssetCheckResult:
    n = len(cloud)
    finite = bool(np.isfinite(cloud.xyz).all())
    ok = n >= MIN_POINTS and finite
    return _result(ok, f"{n:,} points (at least {MIN_POINTS:,}), coordinates "
                       f"{'finite' if finite else 'NOT finite'}", n_points=n, min_points=MIN_POINTS)


def check_joint_fraction(labels: LabelResult) -> AssetCheckResult:
    f = float(np.mean(labels.is_joint)) if len(labels.cls) else 0.0
    lo, hi = JOINT_FRACTION_RANGE
    return _result(lo <= f <= hi, f"{f:.1%} of voxels labelled joint (plausible {lo:.0%} to "
                                  f"{hi:.0%}, labeller {labels.labeller})",
                   joint_fraction=f, labeller=labels.labeller)


def check_sets_backed(df: pd.DataFrame) -> AssetCheckResult:
    weak = df[df["n_joints"] < MIN_JOINTS_PER_SET]
    ok = len(df) > 0 and weak.empty
    text = (f"{len(df)} sets; " + ("none found" if len(df) == 0 else
            f"sets with fewer than {MIN_JOINTS_PER_SET} joints: {weak['set_id'].tolist()}"
            if len(weak) else f"each backed by at least {MIN_JOINTS_PER_SET} joints"))
    return _result(ok, text, n_sets=len(df),
                   min_joints_in_a_set=int(df["n_joints"].min()) if len(df) else 0)


def check_orientations(df: pd.DataFrame) -> AssetCheckResult:
    """Unit normals, dips in 0..90 and dip directions in 0..360; a table marked not
    georeferenced has no dip directions by design (`aras.pipeline.mark_not_georeferenced`)."""
    n = df[["normal_x", "normal_y", "normal_z"]].to_numpy(dtype=float)
    dip, ddir = df["dip_deg"].to_numpy(dtype=float), df["dip_direction_deg"].to_numpy(dtype=float)
    no_north = ~df[GEOREFERENCED].to_numpy(dtype=bool) if GEOREFERENCED in df else False
    ddir_ok = (np.isfinite(ddir) & (ddir >= 0) & (ddir < 360)) | (no_north & np.isnan(ddir))
    bad = ~(np.isfinite(n).all(axis=1) & np.isfinite(dip)
            & (np.abs(np.linalg.norm(n, axis=1) - 1.0) < 1e-6)
            & (dip >= 0) & (dip <= 90) & ddir_ok)
    return _result(not bad.any(), f"{int(bad.sum())} of {len(df)} joints with a non-finite or "
                                  "out-of-range orientation", n_bad=int(bad.sum()), n_joints=len(df))


def check_schema(table: str, df: pd.DataFrame) -> AssetCheckResult:
    """Columns, types and order of README.md; the `georeferenced` column of a cloud without
    north (README.md) may follow them."""
    want = dict(SCHEMAS[table])
    if GEOREFERENCED in df and table in ("sets", "joints", "spacing"):
        want[GEOREFERENCED] = "b"
    got = {c: df[c].dtype.kind for c in df.columns}
    problems = [f"missing {c}" for c in want if c not in got]
    problems += [f"unexpected {c}" for c in got if c not in want]
    kinds = {"i": "integer", "f": "float", "O": "text", "b": "boolean"}
    problems += [f"{c} is {df[c].dtype} (want {kinds[k]})" for c, k in want.items()
                 if c in got and got[c] != k and not (k == "O" and got[c] in "OUT")]
    if not problems and list(df.columns) != list(want):
        problems.append("column order differs from README.md")
    return _result(not problems, "; ".join(problems) or f"{table}: columns and types as in README.md",
                   columns=list(df.columns))


@asset_check(asset=survey_cloud, partitions_def=survey_partitions, name="points_present",
             description=f"At least {MIN_POINTS:,} points, all coordinates finite.")
def points_present(context: AssetCheckExecutionContext, survey_cloud: PointCloud) -> AssetCheckResult:
    return check_points(survey_cloud)


@asset_check(asset=point_labels, partitions_def=survey_partitions, name="joint_fraction_plausible",
             description="The fraction of voxels labelled joint lies in JOINT_FRACTION_RANGE.")
def joint_fraction_plausible(context: AssetCheckExecutionContext,
                             point_labels: LabelResult) -> AssetCheckResult:
    return check_joint_fraction(point_labels)


@asset_check(asset=sets, partitions_def=survey_partitions, name="sets_backed_by_joints",
             description=f"At least one set, each of at least {MIN_JOINTS_PER_SET} joints.")
def sets_backed_by_joints(context: AssetCheckExecutionContext,
                          warehouse: Warehouse) -> AssetCheckResult:
    return check_sets_backed(warehouse.read("sets", context.partition_key))


@asset_check(asset=joints, partitions_def=survey_partitions, name="orientations_finite",
             description="Every joint: unit normal, dip in [0, 90], dip direction in [0, 360).")
def orientations_finite(context: AssetCheckExecutionContext,
                        warehouse: Warehouse) -> AssetCheckResult:
    return check_orientations(warehouse.read("joints", context.partition_key))


def _schema_check(table_asset, table: str) -> AssetChecksDefinition:  # noqa: ANN001 - an asset
    @asset_check(asset=table_asset, partitions_def=survey_partitions, name="schema_as_documented",
                 description=f"The `{table}` partition has the columns and types of README.md.")
    def _check(context: AssetCheckExecutionContext, warehouse: Warehouse) -> AssetCheckResult:
        return check_schema(table, warehouse.read(table, context.partition_key))

    return _check


survey_checks = [points_present, joint_fraction_plausible, sets_backed_by_joints,
                 orientations_finite, _schema_check(sets, "sets"), _schema_check(joints, "joints"),
                 _schema_check(spacing, "spacing")]
