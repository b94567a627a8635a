"""The one range check (drivers.validate): what it accepts and how it words the range."""

from __future__ import annotations

import math

import pytest

from drivers.validate import ConfigError, Section, finite_number, in_range, range_text


@pytest.mark.parametrize("v, lo, hi, lo_open, ok", [
    (0.0, 0.0, 1.0, False, True), (0.0, 0.0, 1.0, True, False), (1.0, 0.0, 1.0, True, True),
    (1.0000001, 0.0, 1.0, False, False), (-1e300, -math.inf, 0.0, False, True),
    (math.nan, -math.inf, math.inf, False, False), (math.inf, 0.0, math.inf, False, False),
    (True, 0.0, 2.0, False, False), ("0.5", 0.0, 1.0, False, False), (3, 0.0, 5.0, False, True),
])
def test_in_range(v, lo, hi, lo_open, ok):
    assert in_range(v, lo, hi, lo_open=lo_open) is ok


def test_range_text():
    assert range_text(0.0, 5.0, lo_open=True, unit="g") == "in (0, 5] g"
    assert range_text(-360.0, 360.0) == "in [-360, 360]"
    assert range_text(0.0, lo_open=True, unit="s") == "> 0 s"
    assert range_text(0.0) == ">= 0"
    assert range_text(hi=2.0) == "<= 2"
    assert range_text() == ""


def test_finite_number_messages():
    assert finite_number("x", 2, 0.0, 5.0) == 2.0
    with pytest.raises(ValueError, match=r"^pga_g must be a finite number in \(0, 5\] g; got nan$"):
        finite_number("pga_g", math.nan, 0.0, 5.0, lo_open=True, unit="g")
    with pytest.raises(ValueError, match=r"^--dt must be a finite number > 0; got 0.0$"):
        finite_number("--dt", 0.0, 0.0, lo_open=True)
    with pytest.raises(ValueError, match=r"^--start must be a finite number; got inf$"):
        finite_number("--start", math.inf)


def test_section_number_names_file_key_and_range():
    s = Section("rig.toml", {"v": 7.0, "n": math.nan}, "mechanics")
    with pytest.raises(ConfigError, match=r"^rig.toml: mechanics.v = 7.0: must be a number in \[0, 1\] m$"):
        s.number("v", 0.0, 1.0, unit="m")
    with pytest.raises(ConfigError, match=r"mechanics.n = nan: must be a number in \(0, 1\]$"):
        s.number("n", 0.0, 1.0, lo_open=True)
