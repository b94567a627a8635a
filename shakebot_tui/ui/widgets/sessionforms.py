"""The PBR session's forms: the specimen form and its parsing, the cosine-pulse trial form with its
envelope verdict, the place-the-PBR confirmation text and the rows of the trial table."""

from __future__ import annotations

from typing import Any

from rich.text import Text
from textual.containers import Horizontal, Vertical
from textual.widgets import Button, DataTable, Input, Label, Static

from shakebot_tui.ui.text import before_shaking
from shakebot_tui.engine import api
from shakebot_tui.ui.preview import Preview, parse_number
from shakebot_tui.ui.widgets.number import NumberInput

SPECIMEN_FIELDS = (
    ("spec-name", "Name", "e.g. granite-A", ""),
    ("spec-mass", "Mass (kg)", "0 to 2", "0.5"),
    ("spec-yaw", "Yaw (deg)", "orientation on the bed", "0"),
    ("spec-b", "Half-width b (mm)", "optional, for theory", ""),
    ("spec-h", "Half-height h (mm)", "optional, for theory", ""),
)


def field_row(fid: str, label: str, placeholder: str, value: str, *, number: bool = False) -> Horizontal:
    """A labelled field; number=True: a NumberInput, so the screen's letter keys work from it."""
    cls = NumberInput if number else Input
    return Horizontal(Label(label), cls(value=value, placeholder=placeholder, id=fid, compact=True),
                      classes="field")


def parse_specimen(values: dict[str, str]) -> tuple[api.SpecimenInfo | None, list[str]]:
    """The specimen form -> SpecimenInfo, or the list of problems (each names the field)."""
    errors: list[str] = []
    name = values.get("spec-name", "").strip()
    if not name:
        errors.append("Name: give the specimen a name (it names the session folder)")
    mass, e = parse_number(values.get("spec-mass", ""), "Mass", "kg", lo=0.0, lo_open=False, hi=500.0)
    if e:
        errors.append(e)
    yaw, e = parse_number(values.get("spec-yaw", "") or "0", "Yaw", "deg", lo=-360.0, lo_open=False,
                          hi=360.0)
    if e:
        errors.append(e)
    geo: list[float | None] = []  # b, h in m (None: not given)
    for fid, label in (("spec-b", "Half-width b"), ("spec-h", "Half-height h")):
        txt = values.get(fid, "").strip()
        if not txt:
            geo.append(None)
            continue
        v, e = parse_number(txt, label, "mm", hi=5000.0)
        if e:
            errors.append(e)
        geo.append(None if v is None else v / 1000.0)
    if (geo[0] is None) != (geo[1] is None) and not errors:
        errors.append("give both b and h (or neither) for the rocking prediction")
    if errors:
        return None, errors
    assert mass is not None and yaw is not None  # parse_number gave no error, so a value
    try:
        return api.SpecimenInfo(name=name, mass_kg=mass, yaw_deg=yaw, half_width_m=geo[0],
                                half_height_m=geo[1]), []
    except ValueError as exc:
        return None, [str(exc)]


def verdict_text(p: Preview) -> Text:
    t = Text()
    if p.errors:
        for e in p.errors:
            t.append(f"✗ {e}\n", "bold red")
        return t
    plan = getattr(p, "plan", None)
    compensated = plan is not None and getattr(plan, "compensated", False)
    if p.ok:
        t.append("✓ envelope passes" + (" (compensated drive)" if compensated else ""), "bold green")
        if p.predicted:
            t.append(f"\n{p.predicted}", "yellow" if p.miss else "green")
        if p.miss:
            t.append("\n⚠ beyond the tolerance: Run asks you to accept it", "bold yellow")
    else:
        strict = plan is not None and plan.envelope.ok
        t.append("✗ refused by the rig's strict fidelity\n" if strict else "✗ envelope fails\n", "bold red")
        for v in p.violations:
            t.append(f"  {v}\n", "red")
    if p.max_pga_g is not None:
        t.append(f"\nlargest PGA at this PGV/PGA: {p.max_pga_g:.3f} g", "bold" if not p.ok else "")
    return t


def specimen_view() -> Vertical:
    """The #specimen view: the specimen form, its error line and the start button."""
    box = Vertical(
        *(field_row(fid, label, ph, val) for fid, label, ph, val in SPECIMEN_FIELDS),
        Static("", id="specimen-errors", classes="field-error"),
        Static("Tab / ↑↓ move between fields. The trials are saved under "
               "sessions/<date>-<name>/ in the data folder; an existing session "
               "with that name is resumed.", classes="dim"),
        Horizontal(Button("Start session (Enter)", id="start-session", variant="primary", compact=True),
                   classes="trial-buttons"),
        id="specimen-form", classes="form-box")
    box.border_title = "Specimen: the rock on the bed"
    return Vertical(box, id="specimen")


def trial_pane() -> Vertical:
    """The #trial-pane: PGA and PGV/PGA fields, the pulse preview and verdict, run / finish and the
    table of the session's trials."""
    box = Vertical(
        field_row("pga", "PGA (g)", "e.g. 0.3", "0.3", number=True),
        field_row("kappa", "PGV/PGA (s)", "e.g. 0.1", "0.1", number=True),
        Static("", id="trial-preview"),
        Static("", id="verdict"),
        Horizontal(Button("Run (Enter)", id="run-btn", variant="success", compact=True),
                   Button("Finish", id="finish-btn", compact=True), classes="trial-buttons"),
        DataTable(id="trial-table", cursor_type="row", zebra_stripes=True),
        id="trial-pane", classes="form-box")
    box.border_title = "Next trial: cosine pulse"
    return box


def placement_message(specimen_name: str, pga_g: float, pgv_pga_s: float, p: Preview, *,
                      homed: bool, nominal: bool) -> str:
    """The place-the-PBR confirmation: the motion (amplitude in mm, duration in s) and what happens
    first (homing, the nominal calibration)."""
    assert p.amplitude_m is not None  # a pulse preview that passed has its amplitude
    body = (f"Place the PBR '{specimen_name}' on the bed, upright, "
            f"then confirm.\n\nMotion: pulse PGA {pga_g:g} g, PGV/PGA {pgv_pga_s:g} s "
            f"(A {p.amplitude_m * 1000:.1f} mm, {p.duration_s:.2f} s).")
    first = before_shaking(homed=homed, nominal=nominal)
    better = p.remedies[0] if p.remedies else ""
    miss = (f"\n\nThe table is {p.miss}. Shaking accepts that (recorded)."
            + (f"\nBetter: {better}" if better else "") if p.miss else "")
    return (body + (f"\n{first}" if first else "") + miss
            + "\n\nKeep clear of the table. F1 or Esc Esc stops it at once.")


def trial_table_row(r: dict[str, Any]) -> tuple[str, str, str, Text]:
    """One trial row of the table: number, PGA (g), PGV/PGA (s) and the coloured response."""
    # an aborted trial has no answer (its row says 'unknown'): say what happened instead
    resp = "aborted" if r.get("outcome") == "aborted" else (r.get("response") or "-")
    style = {"toppled": "bold red", "balanced": "bold green"}.get(resp, "dim")
    return str(r.get("trial", "")), _num(r.get("pga_g")), _num(r.get("pgv_pga_s")), Text(resp, style)


def _num(v: Any) -> str:
    return f"{v:.3g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else "-"
