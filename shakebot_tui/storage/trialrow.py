"""The trials.csv row: one dataclass whose fields are the file's columns (SI, the unit in the name),
and the enums of its outcome and response. Everything that writes or reads a trial row takes its
column names and cell types from here."""

from __future__ import annotations

import enum
from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping


class Outcome(enum.StrEnum):
    """How the motion ended (the row's `outcome`)."""

    COMPLETED = "completed"
    ABORTED = "aborted"        # a fault, an operator abort or a shutdown stopped it: see `reason`


class Response(enum.StrEnum):
    """What the specimen did (the row's `response`)."""

    TOPPLED = "toppled"
    BALANCED = "balanced"
    UNKNOWN = "unknown"        # not answered yet, or skipped


@dataclass(frozen=True)
class TrialRow:
    """One trial (None: not known / not measured). Field order is the column order."""

    trial: int
    started_at: str | None = None         # ISO 8601 with the UTC offset, whole seconds
    motion_kind: str | None = None        # pulse | record
    pga_g: float | None = None            # requested (pulses)
    pgv_pga_s: float | None = None
    amplitude_m: float | None = None
    frequency_hz: float | None = None
    record: str | None = None             # record file name (records)
    scale: float | None = None
    time_scale: float | None = None
    duration_s: float | None = None
    specimen: str | None = None
    specimen_mass_kg: float | None = None
    yaw_deg: float | None = None
    half_width_m: float | None = None     # specimen half-width b (rocking theory), when given
    half_height_m: float | None = None    # specimen half-height h
    restitution: float | None = None      # specimen restitution e, when given (None: Housner's)
    start_m: float | None = None          # bed x the motion started from
    response: str = Response.UNKNOWN.value
    sim_response: str | None = None       # the simulated specimen's own outcome (simulated rig only)
    theory_outcome: str | None = None     # rocking theory under the measured bed motion: toppled | balanced
    theory_min_scale: float | None = None  # smallest factor on the measured motion that topples the block
    theory_note: str | None = None        # why the theory cells are empty (or: nothing topples up to x3)
    desired_pga_g: float | None = None
    desired_pgv_mps: float | None = None
    desired_pgd_m: float | None = None
    achieved_pga_g: float | None = None
    achieved_pgv_mps: float | None = None
    achieved_pgd_m: float | None = None
    achieved_pgv_pga_s: float | None = None   # achieved PGV / achieved PGA (what `analyze` fits)
    run_pga_ratio: float | None = None    # run quality from the accelerometer (perception.quality)
    run_rms_error: float | None = None
    run_trac: float | None = None
    run_sa_outside: float | None = None
    run_lag_s: float | None = None
    run_quality: str | None = None        # ok | flagged: <figures that missed>
    calibration_id: str | None = None
    nominal_calibration: bool | None = None
    compensation: str | None = None       # identified (drive inverts the plant model) | none (...)
    predicted_pga_error: float | None = None   # before the shake, through the identified plant: PGA
    predicted_pgv_error: float | None = None   # (25 Hz like for like), PGV, PGD as achieved / target - 1,
    predicted_pgd_error: float | None = None   # and the RMS acceleration error over the target's RMS
    predicted_rms_error: float | None = None
    predicted_fidelity: str | None = None      # within | miss accepted: <figures beyond the tolerance>
    stepping: str | None = None           # shaped (against the identified plant) | rounded (nearest step)
    outcome: str | None = None            # Outcome, once the motion ended
    reason: str | None = None             # why it was aborted ("reason: detail")
    steps_emitted: int | None = None
    underruns: int | None = None
    min_queued_s: float | None = None
    timeseries: str | None = None         # trial-NNNN.csv, when it was saved
    drive: str | None = None              # drive-NNNN.csv: an iterated drive played as given
    lost: str | None = None               # files of this trial that could not be written, and why

    @classmethod
    def from_mapping(cls, row: Mapping[str, Any]) -> TrialRow:
        """A row from a dict; a key that is not a column is a ValueError naming it."""
        unknown = sorted(set(row) - set(TRIAL_COLUMNS))
        if unknown:
            raise ValueError(f"not trials.csv columns: {', '.join(unknown)} (the columns are TrialRow's fields)")
        return cls(**dict(row))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _columns_of(*types: str) -> frozenset[str]:
    return frozenset(f.name for f in fields(TrialRow) if str(f.type).split(" |")[0] in types)


TRIAL_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(TrialRow))
INT_COLUMNS = _columns_of("int")
FLOAT_COLUMNS = _columns_of("float")
BOOL_COLUMNS = _columns_of("bool")
OUTCOMES: tuple[str, ...] = tuple(o.value for o in Outcome)
RESPONSES: tuple[str, ...] = tuple(r.value for r in Response)
