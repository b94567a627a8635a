"""Fuzzing what a user can hand the console (issue 13, Done when): CLI numbers, record files,
profiles and rig files, each example under an address-space limit (1.5 GB above what the process
already maps), must end in an answer or a one-line error (exit 0/1/2), never a traceback, a
MemoryError or a hang."""

from __future__ import annotations

import contextlib
import io
import math
import resource
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.rigconfig import DEFAULT_RIG, load_rig
from drivers.validate import ConfigError
from shakebot_tui.cli import main
from shakebot_tui.experiments.profile import load_profile

HEADROOM = 1_500_000_000   # bytes of address space an example may add
FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
SESSION = Path(__file__).parent / "data"


def _vm_bytes() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


@contextlib.contextmanager
def _memory_limit():
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = _vm_bytes() + HEADROOM
    resource.setrlimit(resource.RLIMIT_AS, (limit if hard == resource.RLIM_INFINITY else min(limit, hard), hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def _cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with _memory_limit(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main(list(argv))
        except SystemExit as exc:          # argparse's own exit
            rc = int(exc.code or 0) if isinstance(exc.code, int) else 1
    return rc, out.getvalue(), err.getvalue()


def _ok(rc: int, err: str) -> None:
    assert rc in (0, 1, 2), (rc, err)
    assert "Traceback" not in err and "MemoryError" not in err, err
    if rc == 1:
        assert err.strip(), "an error must say what was wrong"


NUM = st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64), st.floats(0.001, 2.0),
                st.sampled_from([0.0, -0.0, 1e-320, 1e-9, 1e9, 1e35, -1.0]))
INT = st.one_of(st.integers(-10, 10), st.integers(10, 300), st.integers(-2**63, 2**63),
                st.sampled_from([0, 1, 999999999]))


def _num(x: float) -> str:
    return repr(x) if math.isfinite(x) else str(x)


@FUZZ
@given(pga=NUM, k=NUM, mass=NUM)
def test_plan_pulse_numbers(pga, k, mass):
    rc, out, err = _cli("plan", "pulse", "--pga", _num(pga), "--pgv-pga", _num(k), "--specimen-mass", _num(mass),
                        "--json")
    _ok(rc, err)


@FUZZ
@given(width=INT, height=INT, folds=INT, boot=st.integers(-5, 50), b=NUM, h=NUM)
def test_analyze_numbers(width, height, folds, boot, b, h, tmp_path):
    csv = tmp_path / "t.csv"
    if not csv.exists():
        rows = ["pga_g,pgv_pga_s,toppled"] + [f"{0.1 + 0.05 * i},{0.05 + 0.01 * (i % 5)},{int(i % 3 == 0)}"
                                              for i in range(30)]
        csv.write_text("\n".join(rows) + "\n")
    rc, out, err = _cli("analyze", str(csv), "--width", str(width), "--height", str(height), "--folds", str(folds),
                        "--bootstrap", str(boot), "--half-width-m", _num(b), "--half-height-m", _num(h), "--json")
    _ok(rc, err)


LINES = st.lists(st.one_of(
    st.text(alphabet="0123456789.,-+eE \tnaif", max_size=30),
    st.tuples(st.floats(allow_nan=True, width=32), st.floats(allow_nan=True, width=32)).map(lambda p: f"{p[0]},{p[1]}"),
    st.sampled_from(["NPTS= 5, DT= 0.01", "PEER NGA STRONG MOTION DATABASE RECORD", "t_s,acc_g", "\x00\xff", ""])),
    max_size=40)


@FUZZ
@given(lines=LINES, suffix=st.sampled_from([".csv", ".txt", ".AT2"]), dt=st.sampled_from([None, "0.01", "-1", "0"]))
def test_plan_record_files(lines, suffix, dt, tmp_path):
    f = tmp_path / f"rec{suffix}"
    f.write_text("\n".join(lines), encoding="utf-8", errors="surrogateescape")
    argv = ["plan", "record", str(f), "--units", "g"] + (["--dt", dt] if dt else [])
    rc, out, err = _cli(*argv)
    _ok(rc, err)


VALUE = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12), NUM, st.text(max_size=12),
                  st.lists(st.floats(allow_nan=False, width=32), max_size=4))
KEYS = ["name", "kind", "notes", "repeats", "pause_s", "iterate", "specimen", "pulses", "grid", "records",
        "adaptive", "trials", "steps", "classroom", "pga_g", "pgv_pga_s", "mass_kg", "half_widht_m"]


def _doc():
    leaf = st.dictionaries(st.sampled_from(KEYS), VALUE, max_size=5)
    table = st.one_of(leaf, st.lists(leaf, max_size=3))
    return st.dictionaries(st.sampled_from(KEYS), st.one_of(VALUE, table), max_size=8)


@FUZZ
@given(doc=_doc())
def test_profiles(doc, tmp_path):
    p = tmp_path / "p.toml"
    try:
        p.write_text(tomli_w.dumps(_clean(doc)))
    except (TypeError, ValueError):
        return                                      # not expressible in TOML
    with _memory_limit():
        try:
            load_profile(p)
        except ConfigError as exc:
            assert str(exc).strip()


def _clean(v):
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items() if x is not None}
    if isinstance(v, list):
        return [_clean(x) for x in v if x is not None]
    return v


with open(DEFAULT_RIG, "rb") as _fh:
    RIG = tomllib.load(_fh)


def _paths(d, prefix=()):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))
        else:
            yield prefix + (k,)


RIG_PATHS = sorted(_paths(RIG))


@FUZZ
@given(edits=st.lists(st.tuples(st.sampled_from(RIG_PATHS), st.one_of(st.just("<delete>"), VALUE)), min_size=1,
                      max_size=3))
def test_rig_files(edits, tmp_path):
    import copy

    doc = copy.deepcopy(RIG)
    for path, value in edits:
        node = doc
        for k in path[:-1]:
            node = node[k]
        if value == "<delete>" or value is None:
            node.pop(path[-1], None)
        else:
            node[path[-1]] = value
    p = tmp_path / "rig.toml"
    try:
        p.write_text(tomli_w.dumps(_clean(doc)))
    except (TypeError, ValueError):
        return
    with _memory_limit():
        try:
            load_rig(p)
        except ConfigError as exc:
            assert str(exc).strip()
            return
    rc, out, err = _cli("plan", "pulse", "--pga", "0.3", "--pgv-pga", "0.1", "--rig", str(p), "--json")
    _ok(rc, err)


@pytest.mark.parametrize("garbage", [b"\xff\xfe\x00", b"[[[", b"name = 1\nname = 2", b"x" * 10_000])
def test_unreadable_toml_is_a_config_error(garbage, tmp_path):
    for loader in (load_profile, load_rig):
        p = tmp_path / "f.toml"
        p.write_bytes(garbage)
        with pytest.raises(ConfigError):
            loader(p)
