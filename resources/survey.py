"""Where surveys come from, where results go, and how tile work runs."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import pandas as pd
from dagster import ConfigurableResource

from aras.errors import InputError
from aras.io import folder_cloud
from aras.warehouse import partition_dir, read_table, remove_partitions, write_partition

REPO = Path(__file__).resolve().parents[1]


# A partition folder is staged as ".survey=<id>.<8 random>" (aras.warehouse); file names are
# at most 255 bytes on the file systems surveys live on.
MAX_SURVEY_ID_BYTES = 200
MARKER = "_SURVEY_COMPLETE"  # an uploader's "every file is here"


class SurveyRoot(ConfigurableResource):
    """A folder holding one folder per survey; each holds a cloud file and/or `images/`."""

    root: str = str(REPO / "data" / "surveys")
    # how a survey of photos becomes its cloud (`aras ingest`'s --gcp-crs,
    # --allow-unreferenced, --seed); its reconstruction is reused while the photos, its GCP
    # file and these stay as they were
    photo_gcp_crs: str = ""  # the CRS of the survey's gcp*.csv when not the photos' UTM zone
    photo_allow_unreferenced: bool = False  # photos without GPS: an arbitrary frame, marked so
    photo_seed: int = 0
    photo_frame: str = "utm"  # the photo clouds' coordinates: utm (grid north) or enu (local)

    def survey_dir(self, survey: str) -> Path:
        """The survey's folder; an id that is not one folder name in the root is refused."""
        folder = Path(self.root) / survey
        if survey in ("", ".", "..") or "/" in survey or "\\" in survey or survey.startswith("."):
            raise InputError(folder, f"'{survey}' is not a survey id: a survey is one folder "
                                     f"directly in the survey root {self.root}")
        if "%" in survey:  # hive readers (pandas, DuckDB, Spark) URL-decode partition names
            raise InputError(folder, f"'{survey}': a survey id cannot hold '%' (pandas, DuckDB "
                                     "and Spark would read 'site%20A' back as 'site A'); "
                                     "rename the folder")
        if "?" in survey:  # a glob character DuckDB's hive reader cannot match back
            raise InputError(folder, f"'{survey}': a survey id cannot hold '?' (DuckDB then "
                                     "reads no survey of the warehouse at all: 'Hive partition "
                                     "mismatch'); rename the folder")
        if "..." in survey:  # Dagster's partition range separator
            raise InputError(folder, f"'{survey}': a survey id cannot hold '...' (Dagster "
                                     "refuses it in a partition key: it separates the two ends "
                                     "of a partition range); rename the folder")
        if "=" in survey:  # survey=a=b: DuckDB refuses the whole warehouse, every survey's
            raise InputError(folder, f"'{survey}': a survey id cannot hold '=' (the warehouse's "
                                     "partition folders are survey=<id>, and DuckDB then reads "
                                     "no survey at all); rename the folder")
        control = next((c for c in survey if ord(c) < 32 or ord(c) == 127), None)
        if control is not None:  # a newline: DuckDB's hive reader refused the whole warehouse
            raise InputError(folder, f"{survey!r}: a survey id cannot hold a control character "
                                     f"({control!r}: DuckDB then reads no survey of the "
                                     "warehouse at all); rename the folder")
        if len(survey.encode()) > MAX_SURVEY_ID_BYTES:
            raise InputError(folder, f"survey id of {len(survey.encode())} bytes; at most "
                                     f"{MAX_SURVEY_ID_BYTES} (the warehouse's partition folders "
                                     "carry it in their names)")
        return folder

    def has_folder(self, survey: str) -> bool:
        """The survey's folder exists (a partition registered under an id no longer accepted,
        such as an over-long one, has none)."""
        try:
            return self.survey_dir(survey).is_dir()
        except InputError:
            return False

    def list_surveys(self) -> list[str]:
        base = Path(self.root)
        return sorted(p.name for p in base.iterdir() if p.is_dir() and not p.name.startswith(".")) \
            if base.exists() else []

    def cloud_path(self, survey: str) -> Path:
        """The survey's cloud file, or its `images/` folder (`aras.io.folder_cloud`)."""
        folder = self.survey_dir(survey)
        if not folder.is_dir():
            raise InputError(folder, "is a file, not a survey folder" if folder.exists()
                             else "survey folder not found")
        return folder_cloud(folder)


def photo_settings(survey_root: SurveyRoot, with_gcp: bool = True) -> list:
    """What a photo survey's reconstruction depends on beyond its files (the GCPs' CRS only
    where the survey has GCPs): a change lets a reconstruction, or a failed one, run again."""
    return [survey_root.photo_gcp_crs if with_gcp else "", survey_root.photo_allow_unreferenced,
            survey_root.photo_seed, survey_root.photo_frame]


def input_files(folder: Path) -> list[Path]:
    """The survey's input files: everything but hidden paths and the completeness marker.
    Links to folders are followed (a photo survey's `images/` linked in from a share was
    invisible: a fingerprint of nothing, new photos never seen), each folder once (a link to
    a folder above it looped). A broken link, or a folder that cannot be read, is an
    InputError naming it: an input that is not there is not an input that is complete."""
    if not folder.is_dir():  # said by `SurveyRoot.cloud_path`, where it matters
        return []
    out, seen = [], set()

    def unreadable(exc: OSError) -> None:
        raise InputError(exc.filename, f"cannot be read ({exc.strerror or exc})") from exc

    for dirpath, dirnames, filenames in os.walk(folder, onerror=unreadable, followlinks=True):
        if os.path.realpath(dirpath) in seen:  # reached again through a link
            dirnames[:] = []
            continue
        seen.add(os.path.realpath(dirpath))
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        files = [Path(dirpath) / f for f in sorted(filenames)
                 if not f.startswith(".") and f != MARKER]
        for path in files:
            _refuse_broken_link(path)
        out += files
    return out


def _refuse_broken_link(path: Path) -> None:
    """A link whose target is missing (a share not mounted, a file moved): os.walk lists it
    as a file, whose stat then failed on every tick as "being written"."""
    if path.is_symlink() and not path.exists():
        raise InputError(path, f"is a broken link (to {os.readlink(path)}, which is missing: a "
                               "share not mounted?); the survey waits until it resolves, or "
                               "remove the link")


INPUTS_METADATA = "inputs_fingerprint"  # `survey_cloud`'s record of the inputs it read


def survey_fingerprint(survey_root: SurveyRoot, survey: str) -> str:
    """The fingerprint of a survey's inputs as they are now (`fingerprint`)."""
    folder = survey_root.survey_dir(survey)
    return fingerprint(folder, [(p, p.stat()) for p in input_files(folder)])


def fingerprint(folder: Path, stats: list[tuple[Path, os.stat_result]]) -> str:
    """A hash of the inputs' relative paths, sizes and modification times (nanoseconds)."""
    h = hashlib.sha256()
    for p, st in stats:
        h.update(f"{p.relative_to(folder).as_posix()}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()[:16]


class Warehouse(ConfigurableResource):
    """Partitioned Parquet tables (hive layout `table/survey=<id>/part-0.parquet`)."""

    root: str = str(REPO / "data" / "warehouse")

    def write(self, table: str, survey: str, df: pd.DataFrame,
              metadata: dict[str, str] | None = None) -> Path:
        return write_partition(self.root, table, survey, df, metadata)

    def read(self, table: str, survey: str | None = None) -> pd.DataFrame:
        return read_table(self.root, table, survey)

    def missing(self, survey: str, tables: tuple[str, ...]) -> list[str]:
        """Which of `tables` hold no partition for the survey: Dagster's records of a run
        outlive the tables (a survey retired, then put back; a new, empty warehouse)."""
        return [t for t in tables if not partition_dir(self.root, t, survey).is_dir()]

    def forget_characterisation(self, survey: str, warn: Callable[[str], None]) -> list[str]:
        """Remove the survey's characterisation (tables, report, exports): its joints are
        about to be replaced, and a characterisation that then failed left persistence and
        roughness of the old joints beside the new ones, joined by joint ids that no longer
        name the same planes. The warehouse's DuckDB views are rebuilt (a view over a table
        left without files failed every query), or `warn`ed about (`rebuild_views`). Returns
        what went."""
        from aras.characterise import SURVEY_FILES, TABLES

        gone = remove_partitions(self.root, survey, TABLES)
        files = partition_dir(self.root, "files", survey)
        for name in SURVEY_FILES:
            if (files / name).is_file():
                (files / name).unlink()
                gone.append(name)
        if gone:
            self.rebuild_views(warn)  # the DuckDB views over the tables just emptied
        return gone

    def rebuild_views(self, warn: Callable[[str], None], create: bool = False) -> list[str] | None:
        """The warehouse's DuckDB views made again (`aras.exports.rebuild_views`). Where
        another program holds `aras.duckdb` open (a DuckDB session), `warn` says so and None
        is returned: the views only read the tables, which are written all the same, and a
        lock had failed a survey's run after its characterisation was gone, for good (a
        `Failure` is not retried by the nightly)."""
        from aras.exports import DatabaseLocked, rebuild_views

        try:
            return rebuild_views(self.root, create)
        except DatabaseLocked as exc:
            warn(f"{exc}: its DuckDB views were not rebuilt (the warehouse's tables are "
                 "written, nothing is lost); the next characterisation or site comparison "
                 "rebuilds them, or `aras survey views` once it is closed")
            return None

    def files_dir(self, survey: str) -> Path:
        """Per-survey files that are not tables: labelled.laz, stereonet.png."""
        path = partition_dir(self.root, "files", survey)
        path.mkdir(parents=True, exist_ok=True)
        return path
