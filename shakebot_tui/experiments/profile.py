"""Experiment / lesson profiles (TOML) validated into frozen dataclasses.

A profile names a specimen and a motion plan made of any of: an explicit sequence of pulses and
records (`[[trials]]`, as saved from a finished session), a list of pulses (`[[pulses]]`), a grid of PGA x PGV/PGA (`[grid]`), adaptive boundary-search lines (`[[adaptive]]`)
and records (`[[records]]`), with `repeats` and a `pause_s` between trials. A lesson profile
(`kind = "lesson"`) instead holds `[[steps]]` with markdown explanations and runs under the
`[classroom]` envelope, which can only be stricter than the rig's.

Every error is a drivers.validate.ConfigError naming the file, the key, the value and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from drivers.validate import ConfigError, Section, in_range, load_toml, range_text
from shakebot_tui.analysis.adaptive import SearchLine
from shakebot_tui.motion.processing import TIME_SCALE_MAX
from shakebot_tui.motion.records import read_record
from shakebot_tui.motion.request import squat_block_problem
from shakebot_tui.engine.api import EnvelopeCaps, MotionRequest, SpecimenInfo, RECORD_UNITS

PROFILE_KINDS = ("experiment", "lesson")
MAX_TRIALS = 2000


# boundary search along one PGV/PGA line: PGA (g) between pga_min_g and pga_max_g (one class
# for the profile and the search, so the two cannot drift apart)
AdaptiveLine = SearchLine


@dataclass(frozen=True)
class ClassroomLimits(EnvelopeCaps):
    """The classroom envelope: caps applied on top of the rig's (never above them)."""

    max_velocity_mps: float | None = 0.25
    max_acceleration_mps2: float | None = 4.0
    max_displacement_m: float | None = 0.1


@dataclass(frozen=True)
class LessonStep:
    title: str
    text: str                       # markdown shown before the shake
    motion: MotionRequest | None    # None: an explanation-only step
    predict: bool = True            # ask the class to predict toppled / balanced first
    after: str = ""                 # markdown shown after the shake (e.g. the rocking theory)


@dataclass(frozen=True)
class Profile:
    name: str
    source: str
    kind: str = "experiment"
    notes: str = ""
    specimen: SpecimenInfo = field(default_factory=SpecimenInfo)
    motions: tuple[MotionRequest, ...] = ()      # explicit pulses, grid, records - in play order
    adaptive: tuple[AdaptiveLine, ...] = ()
    repeats: int = 1
    pause_s: float = 0.0
    steps: tuple[LessonStep, ...] = ()
    classroom: ClassroomLimits | None = None
    iterate: int = 0        # drive iteration passes before each trial (0: none; a dummy specimen)
    accept_miss: bool = False   # play motions the identified table is predicted to miss (said, recorded)

    def planned_trials(self) -> list[MotionRequest]:
        """The fixed part of the plan, repeats expanded (adaptive lines are chosen while running)."""
        if self.kind == "lesson":
            return [s.motion for s in self.steps if s.motion is not None]
        return [m for m in self.motions for _ in range(self.repeats)]


def _drive(s: Section, base: Path | None) -> str | None:
    """A [[trials]] entry's `drive` (an iterated drive kept by a session), resolved against the
    profile's folder and read now (a bad file is an error in the profile, not mid-session)."""
    if base is None or "drive" not in s.data:
        return None
    from shakebot_tui.motion.iteration import load_drive

    raw = s.string("drive")
    p = Path(raw).expanduser()
    p = p if p.is_absolute() else (base / p).resolve()
    try:
        load_drive(p)
    except ValueError as exc:
        raise ConfigError(s.source, s.key("drive"), raw, f"must be a drive file kept by a session: {exc}") from None
    return str(p)


def _pulse(s: Section, base: Path | None = None) -> MotionRequest:
    pga = s.number("pga_g", 0.0, 5.0, lo_open=True, unit="g")
    k = s.number("pgv_pga_s", 0.0, 5.0, lo_open=True, unit="s")
    drive = _drive(s, base)
    s.finish()
    return MotionRequest(kind="pulse", pga_g=pga, pgv_pga_s=k, drive_path=drive)


def _record(s: Section, base: Path, trial: bool = False) -> MotionRequest:
    path = s.string("path")
    p = Path(path).expanduser()
    if not p.is_absolute():
        p = (base / p).resolve()
    if not p.exists():
        raise ConfigError(s.source, s.key("path"), path, f"record file not found (looked for {p})")
    units = s.raw("units", None)
    if units is not None and units not in RECORD_UNITS:
        raise ConfigError(s.source, s.key("units"), units, f"must be one of {', '.join(RECORD_UNITS)}")
    dt = s.raw("dt", None)
    if dt is not None:
        dt = s.number("dt", 0.0, 1.0, lo_open=True, unit="s")
    fit = s.boolean("fit", False)
    scale = s.number("scale", 0.0, 100.0, 1.0, lo_open=True)
    if fit and "scale" in s.data:
        raise ConfigError(s.source, s.key("scale"), scale, "give either scale or fit = true, not both")
    lam = s.number("time_scale", 0.0, TIME_SCALE_MAX, 1.0, lo_open=True)
    drive = _drive(s, base if trial else None)
    s.finish()
    try:  # read it now: a malformed record is an error in the profile, not a refusal mid-session
        read_record(p, units=units, dt=dt)
    except ValueError as exc:  # RecordError names the file and the line
        raise ConfigError(s.source, s.key("path"), path, f"cannot be read: {exc}") from None
    return MotionRequest(kind="record", record_path=str(p), units=units, dt=dt, scale=scale, fit=fit,
                         time_scale=lam, drive_path=drive)


def _values(s: Section, name: str, lo: float, hi: float, unit: str) -> list[float]:
    """A list of numbers, or a table {start, stop, step} (inclusive of stop)."""
    v = s.raw(name, None)
    key = s.key(name)
    if v is None:
        raise ConfigError(s.source, key, v, "is required (a list of numbers or {start, stop, step})")
    if isinstance(v, Mapping):
        r = Section(s.source, v, key)
        start = r.number("start", lo, hi, lo_open=True, unit=unit)
        stop = r.number("stop", lo, hi, lo_open=True, unit=unit)
        step = r.number("step", 0.0, hi, lo_open=True, unit=unit)
        r.finish()
        if stop < start:
            raise ConfigError(s.source, key + ".stop", stop, f"must be >= start ({start:g})")
        n = int(math.floor((stop - start) / step + 1e-9)) + 1
        if n > MAX_TRIALS:
            raise ConfigError(s.source, key + ".step", step, f"gives {n} values; at most {MAX_TRIALS} allowed")
        return [round(start + i * step, 12) for i in range(n)]
    if not isinstance(v, list) or not v:
        raise ConfigError(s.source, key, v, "must be a non-empty list of numbers or {start, stop, step}")
    out = []
    for i, x in enumerate(v):
        if not in_range(x, lo, hi, lo_open=True):
            raise ConfigError(s.source, f"{key}[{i}]", x,
                              f"must be a number {range_text(lo, hi, lo_open=True, unit=unit)}")
        out.append(float(x))
    return out


def _specimen(s: Section) -> SpecimenInfo:
    name = s.string("name", "specimen")
    mass = s.number("mass_kg", 0.0, 500.0, 0.0, unit="kg")
    yaw = s.number("yaw_deg", -360.0, 360.0, 0.0, unit="deg")
    b = s.raw("half_width_m", None)
    h = s.raw("half_height_m", None)
    e = s.raw("restitution", None)
    if b is not None:
        b = s.number("half_width_m", 0.0, 5.0, lo_open=True, unit="m")
    if h is not None:
        h = s.number("half_height_m", 0.0, 5.0, lo_open=True, unit="m")
    if e is not None:
        e = s.number("restitution", 0.0, 1.0)
    s.finish()  # an unknown key (a typo such as half_widht_m) first: it is not a missing one
    if (b is None) != (h is None):
        raise ConfigError(s.source, s.key("half_height_m" if h is None else "half_width_m"), None,
                          "give both half_width_m and half_height_m (rocking geometry), or neither")
    problem = squat_block_problem(b, h, e)
    if problem:
        raise ConfigError(s.source, s.key("half_width_m"), b, problem)
    if any(c in name for c in "\r\n"):
        raise ConfigError(s.source, s.key("name"), name, "must be one line")
    return SpecimenInfo(name=name, mass_kg=mass, yaw_deg=yaw, half_width_m=b, half_height_m=h,
                        restitution=e)


def _adaptive(s: Section) -> AdaptiveLine:
    pgv_pga_s = s.number("pgv_pga_s", 0.0, 5.0, lo_open=True, unit="s")
    pga_min_g = s.number("pga_min_g", 0.0, 5.0, 0.05, lo_open=True, unit="g")
    pga_max_g = s.number("pga_max_g", 0.0, 5.0, 1.2, lo_open=True, unit="g")
    tolerance_g = s.number("tolerance_g", 0.001, 1.0, 0.02, unit="g")
    max_trials = s.integer("max_trials", 2, 100, 8)
    s.finish()
    if pga_max_g <= pga_min_g:
        raise ConfigError(s.source, s.key("pga_max_g"), pga_max_g,
                          f"must be greater than pga_min_g ({pga_min_g:g})")
    return AdaptiveLine(pgv_pga_s=pgv_pga_s, pga_min_g=pga_min_g, pga_max_g=pga_max_g,
                        tolerance_g=tolerance_g, max_trials=max_trials)


def _tables(root: Section, name: str) -> list[Section]:
    v = root.raw(name, [])
    if isinstance(v, Mapping):
        v = [v]
    if not isinstance(v, list):
        raise ConfigError(root.source, name, v, f"must be an array of tables ([[{name}]])")
    return [Section(root.source, t, f"{name}[{i}]") for i, t in enumerate(v)]


def _classroom(s: Section) -> ClassroomLimits:
    d = ClassroomLimits()
    c = ClassroomLimits(
        max_velocity_mps=s.number("max_velocity_mps", 0.0, 5.0, d.max_velocity_mps, lo_open=True, unit="m/s"),
        max_acceleration_mps2=s.number("max_acceleration_mps2", 0.0, 100.0, d.max_acceleration_mps2,
                                       lo_open=True, unit="m/s^2"),
        max_displacement_m=s.number("max_displacement_m", 0.0, 1.0, d.max_displacement_m, lo_open=True, unit="m"),
    )
    s.finish()
    return c


def parse_profile(data: Mapping[str, Any], source: str | Path = "<profile>") -> Profile:
    """Validate a parsed profile document. Relative record paths resolve against its folder."""
    root = Section(source, data)
    base = Path(source).resolve().parent if str(source) not in ("<profile>", "") else Path.cwd()
    kind = root.string("kind", "experiment", choices=PROFILE_KINDS)
    name = root.string("name")
    notes = root.string("notes", "")
    specimen = _specimen(root.sub("specimen"))
    # [[trials]]: an explicit sequence, each a pulse (pga_g, pgv_pga_s) or a record (path, ...)
    motions: list[MotionRequest] = [_record(t, base, trial=True) if "path" in t.data else _pulse(t, base)
                                    for t in _tables(root, "trials")]
    motions += [_pulse(t) for t in _tables(root, "pulses")]
    if "grid" in data:
        g = root.sub("grid")
        pgas = _values(g, "pga_g", 0.0, 5.0, "g")
        ks = _values(g, "pgv_pga_s", 0.0, 5.0, "s")
        g.finish()
        if len(pgas) * len(ks) > MAX_TRIALS:
            raise ConfigError(source, "grid", f"{len(pgas)} x {len(ks)}", f"at most {MAX_TRIALS} grid points")
        motions += [MotionRequest(kind="pulse", pga_g=a, pgv_pga_s=k) for k in ks for a in pgas]
    motions += [_record(t, base) for t in _tables(root, "records")]
    adaptive = tuple(_adaptive(t) for t in _tables(root, "adaptive"))
    repeats = root.integer("repeats", 1, 100, 1)
    pause_s = root.number("pause_s", 0.0, 3600.0, 0.0, unit="s")
    iterate_n = root.integer("iterate", 0, 20, 0)
    accept_miss = root.boolean("accept_miss", False)
    steps: list[LessonStep] = []
    for t in _tables(root, "steps"):
        title = t.string("title")
        text = t.string("text", "")
        after = t.string("after", "")
        predict = t.boolean("predict", True)
        motion = None
        if "pulse" in t.data:
            motion = _pulse(t.sub("pulse"))
        elif "record" in t.data:
            motion = _record(t.sub("record"), base)
        t.finish()
        steps.append(LessonStep(title=title, text=text, motion=motion, predict=predict and motion is not None,
                                after=after))
    classroom = _classroom(root.sub("classroom")) if ("classroom" in data or kind == "lesson") else None
    root.finish()
    if kind == "lesson":
        if not steps:
            raise ConfigError(source, "steps", None, "a lesson needs at least one [[steps]] table")
        if motions or adaptive:
            raise ConfigError(source, "pulses", None, "a lesson plays its [[steps]]; use kind = \"experiment\" "
                                                      "for pulses, grid, records or adaptive lines")
    else:
        if steps:
            raise ConfigError(source, "steps", None, "[[steps]] belong to kind = \"lesson\" profiles")
        if not motions and not adaptive:
            raise ConfigError(source, "pulses", None,
                              "an experiment needs at least one of [[trials]], [[pulses]], [grid], [[records]], [[adaptive]]")
    n = len(motions) * repeats + sum(a.max_trials for a in adaptive)
    if n > MAX_TRIALS:
        raise ConfigError(source, "repeats", repeats, f"the plan has {n} trials; at most {MAX_TRIALS} allowed")
    return Profile(name=name, source=str(source), kind=kind, notes=notes, specimen=specimen,
                   motions=tuple(motions), adaptive=adaptive, repeats=repeats, pause_s=pause_s,
                   steps=tuple(steps), classroom=classroom, iterate=iterate_n, accept_miss=accept_miss)


def load_profile(path: str | Path) -> Profile:
    p = Path(path)
    return parse_profile(load_toml(p, "profile file"), p)


def profile_document(name: str, specimen: SpecimenInfo, motions: list[MotionRequest], *,
                     notes: str = "", pause_s: float = 0.0, base: Path | None = None,
                     accept_miss: bool = False) -> dict:
    """A TOML-ready profile replaying `motions` in order (used to save a finished session); an
    iterated drive is referenced relative to `base` (the folder the profile is saved in) when it
    lies there, so the session folder replays as it was played."""
    spec: dict[str, Any] = {"name": specimen.name or "specimen", "mass_kg": specimen.mass_kg,
                            "yaw_deg": specimen.yaw_deg}
    if specimen.half_width_m is not None and specimen.half_height_m is not None:
        spec["half_width_m"] = specimen.half_width_m
        spec["half_height_m"] = specimen.half_height_m
    if specimen.restitution is not None:
        spec["restitution"] = specimen.restitution
    doc: dict[str, Any] = {"kind": "experiment", "name": name, "notes": notes, "specimen": spec,
                           "pause_s": pause_s}
    if accept_miss:
        doc["accept_miss"] = True
    trials = []
    for m in motions:
        if m.kind == "pulse":
            trials.append({"pga_g": m.pga_g, "pgv_pga_s": m.pgv_pga_s})
            _drive_ref(trials[-1], m, base)
        else:
            r: dict[str, Any] = {"path": m.record_path, "time_scale": m.time_scale}
            if m.fit:
                r["fit"] = True
            else:
                r["scale"] = m.scale
            if m.units:
                r["units"] = m.units
            if m.dt:
                r["dt"] = m.dt
            _drive_ref(r, m, base)
            trials.append(r)
    doc["trials"] = trials
    return doc


def _drive_ref(entry: dict[str, Any], m: MotionRequest, base: Path | None) -> None:
    if not m.drive_path:
        return
    d = Path(m.drive_path)
    entry["drive"] = d.name if base is not None and d.parent.resolve() == Path(base).resolve() else str(d)
