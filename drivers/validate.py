"""Field validation for TOML files: every error names the file, the key, the value and what is allowed."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

_MISSING = object()


def in_range(v: Any, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False) -> bool:
    """Whether v is a finite real number (int or float, not bool) in [lo, hi] ((lo, hi] when lo_open)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    fv = float(v)
    return math.isfinite(fv) and lo <= fv <= hi and not (lo_open and fv == lo)


def range_text(lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False, unit: str = "") -> str:
    """The range `in_range` accepts, in words: "in (0, 5] g", "> 0 s", "<= 2", or "" for any."""
    if math.isfinite(lo) and math.isfinite(hi):
        text = f"in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
    elif math.isfinite(lo):
        text = f"{'>' if lo_open else '>='} {lo:g}"
    elif math.isfinite(hi):
        text = f"<= {hi:g}"
    else:
        return ""
    return f"{text} {unit}" if unit else text


def finite_number(name: str, v: Any, lo: float = -math.inf, hi: float = math.inf, *,
                  lo_open: bool = False, unit: str = "") -> float:
    """float(v) if `in_range(v, lo, hi, lo_open=...)`, else ValueError naming `name`, the allowed
    range and `unit` ("pga_g must be a finite number in (0, 5] g; got nan")."""
    if not in_range(v, lo, hi, lo_open=lo_open):
        rng = range_text(lo, hi, lo_open=lo_open, unit=unit)
        raise ValueError(f"{name} must be a finite number{' ' + rng if rng else ''}; got {v!r}")
    return float(v)


class ConfigError(ValueError):
    """A configuration value is missing or out of range.

    The message always names the file, the dotted key, the offending value and what is allowed.
    """

    def __init__(self, source: str | Path, key: str, value: Any, allowed: str) -> None:
        self.source = str(source)
        self.key = key
        self.value = value
        self.allowed = allowed
        shown = "missing" if value is _MISSING else repr(value)
        super().__init__(f"{self.source}: {key} = {shown}: {allowed}")


class Section:
    """A view of one TOML table that reads validated fields and remembers its dotted path.

    Unknown keys are refused (``finish()``) so a typo is never silently ignored.
    """

    def __init__(self, source: str | Path, data: Mapping[str, Any], path: str = "") -> None:
        if not isinstance(data, Mapping):
            raise ConfigError(source, path or "<root>", data, "must be a table")
        self.source = source
        self.data = data
        self.path = path
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def _get(self, name: str, default: Any) -> Any:
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise ConfigError(self.source, self.key(name), _MISSING, "is required")
        return default

    def number(self, name: str, lo: float, hi: float, default: Any = _MISSING, *,
               lo_open: bool = False, unit: str = "") -> float:
        """A finite real number in [lo, hi] (or (lo, hi] when lo_open)."""
        v = self._get(name, default)
        if not in_range(v, lo, hi, lo_open=lo_open):
            raise ConfigError(self.source, self.key(name), v,
                              f"must be a number {range_text(lo, hi, lo_open=lo_open, unit=unit)}")
        return float(v)

    def integer(self, name: str, lo: int, hi: int, default: Any = _MISSING) -> int:
        v = self._get(name, default)
        allowed = f"must be an integer in [{lo}, {hi}]"
        if isinstance(v, bool) or not isinstance(v, int) or v < lo or v > hi:
            raise ConfigError(self.source, self.key(name), v, allowed)
        return int(v)

    def string(self, name: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        v = self._get(name, default)
        if choices is not None:
            if v not in choices:
                raise ConfigError(self.source, self.key(name), v, f"must be one of {', '.join(choices)}")
        elif not isinstance(v, str):
            raise ConfigError(self.source, self.key(name), v, "must be a string")
        return v

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        v = self._get(name, default)
        if not isinstance(v, bool):
            raise ConfigError(self.source, self.key(name), v, "must be true or false")
        return v

    def sub(self, name: str, required: bool = False) -> "Section":
        v = self._get(name, _MISSING if required else {})
        if not isinstance(v, Mapping):
            raise ConfigError(self.source, self.key(name), v, "must be a table")
        return Section(self.source, v, self.key(name))

    def raw(self, name: str, default: Any = None) -> Any:
        return self._get(name, default)

    def finish(self) -> None:
        """Refuse keys this section did not read."""
        extra = sorted(set(self.data) - self._used)
        if extra:
            raise ConfigError(self.source, self.key(extra[0]), self.data[extra[0]],
                              f"unknown key (allowed here: {', '.join(sorted(self._used)) or 'none'})")


def load_toml(path: str | Path, what: str = "file") -> dict[str, Any]:
    """Read a TOML file; a missing, unreadable or malformed file is a ConfigError naming it."""
    import tomllib

    p = Path(path)
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(p, "<file>", str(p), f"{what} not found") from None
    except IsADirectoryError:
        raise ConfigError(p, "<file>", str(p), f"is a folder; give a {what} (.toml)") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(p, "<file>", str(p), f"is not valid TOML ({exc})") from None
    except OSError as exc:
        raise ConfigError(p, "<file>", str(p), f"cannot be read ({exc.strerror})") from None
