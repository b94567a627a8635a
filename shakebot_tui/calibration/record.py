"""The calibration record: step size, perception scale sigma, velocity factor gamma and camera
intrinsics of one rig, each with its residuals, saved atomically as TOML.

Files live at ``<data>/calibrations/<rig-name-slug>/<YYYYmmdd-HHMMSS>.toml`` (a second record in the
same second gets ``_01``, ``_02`` ...). The newest file is the rig's current calibration.

A record is refused (:class:`CalibrationError`, nothing written) when any fit's RMS residual exceeds
its tolerance, or a tolerance exceeds the hard caps below, or a value is implausible.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Any, Mapping

import tomli_w

from drivers.rigconfig import RigConfig
from drivers.validate import ConfigError, Section, load_toml
from shakebot_tui import __version__
from shakebot_tui.calibration.dynamics_record import check_dynamics, dynamics_to_toml, load_dynamics
from shakebot_tui.calibration.errors import CalibrationError
from shakebot_tui.calibration.fits import (  # noqa: F401 - re-exported for the record's users
    GAMMA_TOLERANCE_M, INTRINSICS_TOLERANCE_PX, MAX_TOLERANCE_M, MAX_TOLERANCE_PX, SCALE_RANGE, SIGMA_TOLERANCE_M,
    STEP_RANGE_M, STEP_TOLERANCE_M, Fit, IntrinsicsFit,
)
from shakebot_tui.storage.atomic import atomic_write_bytes
from shakebot_tui.motion.dynamics import PlantModel
from shakebot_tui.storage.paths import slug
from shakebot_tui.storage.tomlvalues import plain

FORMAT_VERSION = 1

_STAMP = "%Y%m%d-%H%M%S"
_NAME_RE = re.compile(r"^(\d{8}-\d{6})(?:_(\d{2,}))?\.toml$")


def calibrations_dir(data_dir: str | Path, rig_name: str) -> Path:
    """``<data>/calibrations/<rig-name-slug>/`` (lower case; see storage.paths.slug)."""
    return Path(data_dir) / "calibrations" / slug(rig_name, "rig", fold=True)


@dataclass(frozen=True)
class CalibrationRecord:
    """The calibration of one rig.

    ``step_m`` is bed travel per motor step (m); ``sigma`` the perception scale (true displacement =
    sigma x tag-measured displacement, D = sigma d, applied to tag readings); ``gamma`` the velocity
    factor (commanded = gamma x desired, stepgen's gamma). A ``*_fit`` of None means that value is
    nominal (never measured on this rig). ``nominal`` is True only for :meth:`nominal_for` records,
    which are never saved.
    """

    id: str
    created_at: datetime
    rig_name: str
    software_version: str
    step_m: float
    sigma: float
    gamma: float
    step_fit: Fit | None = None
    sigma_fit: Fit | None = None
    gamma_fit: Fit | None = None
    intrinsics: IntrinsicsFit | None = None
    dynamics: PlantModel | None = None   # identified plant (None: not identified, no compensation)
    unidentified: str | None = None      # why the last identification failed (dynamics then None)
    pulses_per_rev: int | None = None    # the driver's setting step_m was measured at (None: not recorded)
    rescaled_from: int | None = field(default=None, compare=False)   # for_rig scaled step_m from this setting
    nominal: bool = False
    based_on: str | None = None      # id of the record the unmeasured values were carried over from
    path: Path | None = field(default=None, compare=False)  # where it was loaded from / saved to

    # ---- construction -----------------------------------------------------------------------
    @classmethod
    def nominal_for(cls, rig_cfg: RigConfig) -> "CalibrationRecord":
        """Nominal values: step from the pulley radius and pulses/rev, sigma = gamma = 1."""
        now = datetime.now().astimezone().replace(microsecond=0)
        return cls(id=f"nominal-{now.strftime(_STAMP)}", created_at=now, rig_name=rig_cfg.name,
                   software_version=__version__, step_m=rig_cfg.mechanics.step_m, sigma=1.0, gamma=1.0,
                   pulses_per_rev=rig_cfg.mechanics.pulses_per_rev, nominal=True)

    def updated(self, *, step: Fit | None = None, sigma: Fit | None = None, gamma: Fit | None = None,
                intrinsics: IntrinsicsFit | None = None, dynamics: PlantModel | None = None,
                unidentified: str | None = None) -> "CalibrationRecord":
        """A new (unsaved) record with the given fits replacing this one's; the rest carried over.
        unidentified: the identification failed for this reason (the plant is then not carried
        over: trials run uncompensated, and the record says why)."""
        now = datetime.now().astimezone().replace(microsecond=0)
        kw: dict[str, Any] = {}
        if step is not None:
            kw.update(step_m=step.value, step_fit=step)
        if sigma is not None:
            kw.update(sigma=sigma.value, sigma_fit=sigma)
        if gamma is not None:
            kw.update(gamma=gamma.value, gamma_fit=gamma)
        if intrinsics is not None:
            kw.update(intrinsics=intrinsics)
        if dynamics is not None:
            kw.update(dynamics=dynamics, unidentified=None)
        elif unidentified is not None:
            kw.update(dynamics=None, unidentified=str(unidentified))
        # carried over from the last SAVED record: an update of an update never saved (the wizard
        # accepting step after step) still names the record on disk, not one that never existed
        based = self.based_on if self.path is None else self.id
        return replace(self, id=now.strftime(_STAMP), created_at=now, software_version=__version__,
                       nominal=False, based_on=None if self.nominal else based, path=None, **kw)

    @property
    def measured(self) -> tuple[str, ...]:
        """Which values were measured (the rest are nominal)."""
        out = [n for n, f in (("step_m", self.step_fit), ("sigma", self.sigma_fit),
                              ("gamma", self.gamma_fit), ("intrinsics", self.intrinsics),
                              ("dynamics", self.dynamics)) if f is not None]
        return tuple(out)

    # ---- checks -----------------------------------------------------------------------------
    def check(self) -> None:
        """Raise CalibrationError when this record may not be saved or used."""
        if self.nominal:
            raise CalibrationError("a nominal record is not a calibration and is never saved")
        if not self.measured:
            raise CalibrationError("the record holds no measured value")
        for name, val, fit, rng in (("step_m", self.step_m, self.step_fit, STEP_RANGE_M),
                                    ("sigma", self.sigma, self.sigma_fit, SCALE_RANGE),
                                    ("gamma", self.gamma, self.gamma_fit, SCALE_RANGE)):
            if fit is not None:
                fit.check(name, rng)
                if fit.value != val:
                    raise CalibrationError(f"{name} = {val!r} differs from its fit's value {fit.value!r}")
            elif not (math.isfinite(val) and rng[0] <= val <= rng[1]):
                raise CalibrationError(f"{name} = {val!r} is implausible (allowed {rng[0]:g}..{rng[1]:g})")
        if self.intrinsics is not None:
            self.intrinsics.check()
        if self.dynamics is not None:
            check_dynamics(self.dynamics)

    # ---- TOML -------------------------------------------------------------------------------
    def to_toml_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "format": FORMAT_VERSION,
            "id": self.id,
            "created_at": self.created_at,
            "rig_name": self.rig_name,
            "software_version": self.software_version,
            "step_m": self.step_m,
            "sigma": self.sigma,
            "gamma": self.gamma,
        }
        if self.based_on:
            d["based_on"] = self.based_on
        for name, fit in (("step", self.step_fit), ("sigma_fit", self.sigma_fit), ("gamma_fit", self.gamma_fit)):
            if fit is not None:
                t: dict[str, Any] = {
                    "value": fit.value, "samples": fit.samples, "rejected": fit.rejected,
                    "tolerance_m": fit.tolerance_m, "rms_m": fit.rms_m,
                    "residuals_m": [float(r) for r in fit.residuals],
                }
                if fit.inputs:
                    t["inputs"] = plain(fit.inputs)
                d[name] = t
        if self.intrinsics is not None:
            i = self.intrinsics
            d["intrinsics"] = {"K": [list(r) for r in i.K], "dist": list(i.dist), "rms_px": i.rms_px,
                               "tolerance_px": i.tolerance_px, "width": i.width, "height": i.height,
                               "views": i.views}
        if self.dynamics is not None:
            d["dynamics"] = dynamics_to_toml(self.dynamics)
        if self.unidentified:
            d["unidentified"] = self.unidentified
        if self.pulses_per_rev is not None:
            d["pulses_per_rev"] = int(self.pulses_per_rev)
        return d


# ---- saving ----------------------------------------------------------------------------------
def save(record: CalibrationRecord, data_dir: str | Path) -> CalibrationRecord:
    """Check and write the record; return it with ``path`` set. Refused records raise
    CalibrationError and write nothing."""
    record.check()
    folder = calibrations_dir(data_dir, record.rig_name)
    stamp = record.created_at.strftime(_STAMP)
    path = folder / f"{stamp}.toml"
    n = 0
    while path.exists():
        n += 1
        path = folder / f"{stamp}_{n:02d}.toml"
    rec = replace(record, id=path.stem)
    atomic_write_bytes(path, tomli_w.dumps(rec.to_toml_dict()).encode("utf-8"))
    return replace(rec, path=path)


# ---- loading ---------------------------------------------------------------------------------
def _fit(s: Section, value_range: tuple[float, float]) -> Fit:
    value = s.number("value", value_range[0], value_range[1])
    samples = s.integer("samples", 1, 10_000_000)
    rejected = s.integer("rejected", 0, 10_000_000, 0)
    tol = s.number("tolerance_m", 0.0, MAX_TOLERANCE_M, lo_open=True, unit="m")
    s.number("rms_m", 0.0, 1.0, 0.0, unit="m")  # informative; recomputed from the residuals
    res = s.raw("residuals_m", [])
    if not isinstance(res, list) or not all(isinstance(r, (int, float)) and not isinstance(r, bool)
                                            and math.isfinite(r) for r in res):
        raise ConfigError(s.source, s.key("residuals_m"), res, "must be a list of finite numbers (m)")
    inputs = s.raw("inputs", {})
    if not isinstance(inputs, Mapping):
        raise ConfigError(s.source, s.key("inputs"), inputs, "must be a table")
    s.finish()
    return Fit(value=value, residuals=tuple(float(r) for r in res), samples=samples, tolerance_m=tol,
               rejected=rejected, inputs=dict(inputs))


def _intrinsics(s: Section) -> IntrinsicsFit:
    K = s.raw("K")
    ok = (isinstance(K, list) and len(K) == 3 and all(isinstance(r, list) and len(r) == 3 for r in K)
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  for r in K for v in r))
    if not ok:
        raise ConfigError(s.source, s.key("K"), K, "must be a 3x3 list of finite numbers")
    dist = s.raw("dist", [])
    if not (isinstance(dist, list) and len(dist) in (4, 5, 8, 12, 14) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in dist)):
        raise ConfigError(s.source, s.key("dist"), dist, "must be 4, 5, 8, 12 or 14 finite numbers")
    fit = IntrinsicsFit(
        K=tuple((float(r[0]), float(r[1]), float(r[2])) for r in K), dist=tuple(float(v) for v in dist),
        rms_px=s.number("rms_px", 0.0, 100.0, unit="px"),
        tolerance_px=s.number("tolerance_px", 0.0, MAX_TOLERANCE_PX, INTRINSICS_TOLERANCE_PX, lo_open=True, unit="px"),
        width=s.integer("width", 1, 100_000), height=s.integer("height", 1, 100_000),
        views=s.integer("views", 1, 100_000))
    s.finish()
    return fit


def load(path: str | Path) -> CalibrationRecord:
    """Load and validate one record (ConfigError naming the file and key on anything wrong)."""
    p = Path(path)
    data = load_toml(p, "file")
    root = Section(p, data)
    root.integer("format", 1, FORMAT_VERSION)
    created = root.raw("created_at")
    if not isinstance(created, datetime):
        raise ConfigError(p, "created_at", created, "must be a TOML date-time")
    step_m = root.number("step_m", *STEP_RANGE_M, unit="m")
    sigma = root.number("sigma", *SCALE_RANGE)
    gamma = root.number("gamma", *SCALE_RANGE)
    step_fit = _fit(root.sub("step"), STEP_RANGE_M) if "step" in data else None
    sigma_fit = _fit(root.sub("sigma_fit"), SCALE_RANGE) if "sigma_fit" in data else None
    gamma_fit = _fit(root.sub("gamma_fit"), SCALE_RANGE) if "gamma_fit" in data else None
    intr = _intrinsics(root.sub("intrinsics")) if "intrinsics" in data else None
    dyn = load_dynamics(root.sub("dynamics")) if "dynamics" in data else None
    based = root.raw("based_on", None)
    if based is not None and not isinstance(based, str):
        raise ConfigError(p, "based_on", based, "must be a record id string")
    unidentified = root.string("unidentified") if "unidentified" in data else None
    ppr = root.integer("pulses_per_rev", 1, 1_000_000) if "pulses_per_rev" in data else None
    rec = CalibrationRecord(
        id=root.string("id"), created_at=created, rig_name=root.string("rig_name"),
        software_version=root.string("software_version"), step_m=step_m, sigma=sigma, gamma=gamma,
        step_fit=step_fit, sigma_fit=sigma_fit, gamma_fit=gamma_fit, intrinsics=intr, dynamics=dyn, nominal=False,
        based_on=based, path=p, unidentified=unidentified, pulses_per_rev=ppr)
    root.finish()
    try:
        rec.check()
    except CalibrationError as exc:
        raise ConfigError(p, "<record>", rec.id, f"is not a usable calibration: {exc}") from None
    return rec


def record_paths(data_dir: str | Path, rig_name: str) -> list[Path]:
    """The rig's record files, oldest first."""
    folder = calibrations_dir(data_dir, rig_name)
    if not folder.is_dir():
        return []
    found = []
    for p in folder.iterdir():
        m = _NAME_RE.match(p.name)
        if m and p.is_file():
            found.append(((m.group(1), int(m.group(2) or 0)), p))
    return [p for _, p in sorted(found)]


def load_latest(data_dir: str | Path, rig_name: str, cfg: RigConfig | None = None) -> CalibrationRecord | None:
    """The newest saved record of the rig, or None if it was never calibrated; with the rig's
    config, its step scaled to the rig's microstep setting (for_rig).

    A corrupt newest file raises ConfigError (it is never silently skipped)."""
    paths = record_paths(data_dir, rig_name)
    rec = load(paths[-1]) if paths else None
    return for_rig(rec, cfg) if rec is not None and cfg is not None else rec


def for_rig(rec: CalibrationRecord, cfg: RigConfig) -> CalibrationRecord:
    """`rec` for the rig's present microstep setting: a step measured at another pulses-per-rev
    setting is scaled by their ratio (the belt and pulley are the same; rescaled_from says so,
    and `calibrate steps` measures it again)."""
    ppr = cfg.mechanics.pulses_per_rev
    if rec.nominal or rec.pulses_per_rev is None or rec.pulses_per_rev == ppr:
        return rec
    k = rec.pulses_per_rev / ppr
    fit = replace(rec.step_fit, value=rec.step_fit.value * k) if rec.step_fit is not None else None
    return replace(rec, step_m=rec.step_m * k, step_fit=fit, pulses_per_rev=ppr, rescaled_from=rec.pulses_per_rev)


def rescale_note(rec: CalibrationRecord | None) -> str | None:
    """The warning for a record whose step was scaled to a new microstep setting (None: it was not)."""
    if rec is None or rec.rescaled_from is None:
        return None
    return (f"the calibration's step was measured at {rec.rescaled_from} pulses/rev and the rig is set to "
            f"{rec.pulses_per_rev}: it is scaled to {rec.step_m * 1e6:.2f} um; run `shakebot calibrate steps` "
            f"to measure it at this setting")


def load_or_nominal(data_dir: str | Path, rig_cfg: RigConfig) -> CalibrationRecord:
    """The newest record of the rig, else its nominal values (``nominal=True``)."""
    rec = load_latest(data_dir, rig_cfg.name, rig_cfg)
    return rec if rec is not None else CalibrationRecord.nominal_for(rig_cfg)
