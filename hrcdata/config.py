"""Config dataclasses whose fields describe themselves: help, range, unit, CLI flag.

A config (a cell's, a learner's) is a frozen dataclass whose defaults are the only
defaults (CleanRL's Args). Declaring a field with `knob(...)` attaches what the CLI
needs to show it and what the config needs to check it:

    belt_speed_m_s: float = knob(0.03, "conveyor belt speed", Range(0.0, 0.1), unit="m/s",
                                 cli="--belt-speed")

`check_knobs(config)` (call it from `__post_init__`) raises `KnobError` for a value
outside its range or choices; its message names the field, and `KnobError.for_cli()`
says the same in the CLI's language (`--belt-speed must be in [0, 0.1] m/s, got -1`).
`hrcdata.cli.options` turns knobs into click options.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any

from hrcdata.errors import BadInputError


@dataclass(frozen=True)
class Range:
    """An interval; None is unbounded; `lo_open`/`hi_open` exclude the bound."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    integer: bool = False

    def contains(self, value) -> bool:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not isinstance(value, numbers.Integral):
            return False
        if not math.isfinite(value):
            return False
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            return False
        return not (self.hi is not None and (value > self.hi or (self.hi_open and value == self.hi)))

    def __str__(self) -> str:
        kind = "an integer " if self.integer else ""
        if self.lo is not None and self.hi is not None:
            return f"{kind}in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}{')' if self.hi_open else ']'}"
        if self.lo is not None:
            return f"{kind}{'>' if self.lo_open else '>='} {self.lo:g}"
        if self.hi is not None:
            return f"{kind}{'<' if self.hi_open else '<='} {self.hi:g}"
        return f"{kind}a finite number".strip()


def positive(integer: bool = False) -> Range:
    return Range(0, None, lo_open=True, integer=integer)


def knob(default: Any = dataclasses.MISSING, help: str = "", range: Range | None = None, *, unit: str = "",
         cli: str | None = None, choices: tuple | None = None, default_factory: Any = dataclasses.MISSING):
    """A dataclass field with the metadata of a user-facing setting."""
    metadata = {"help": help, "range": range, "unit": unit, "cli": cli, "choices": choices}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def is_knob(f: dataclasses.Field) -> bool:
    return "help" in f.metadata


def cli_flag(f: dataclasses.Field) -> str:
    return f.metadata.get("cli") or "--" + f.name.replace("_", "-")


class KnobError(BadInputError, ValueError):
    """A config value outside its range or choices (bad input: one line, exit 2)."""

    def __init__(self, config: str, f: dataclasses.Field, value, requirement: str):
        self.config, self.field, self.value, self.requirement = config, f, value, requirement
        unit = f" {f.metadata['unit']}" if f.metadata.get("unit") else ""
        self.unit = unit
        BadInputError.__init__(self, f"{config}: {f.name} must be {requirement}{unit}, got {value!r}")

    def for_cli(self) -> str:
        return f"{cli_flag(self.field)} must be {self.requirement}{self.unit}, got {self.value!r}"


def check_knobs(config) -> None:
    """Raise KnobError for the first knob of `config` outside its range or choices."""
    name = type(config).__name__
    for f in dataclasses.fields(config):
        if not is_knob(f):
            continue
        value = getattr(config, f.name)
        choices, rng = f.metadata.get("choices"), f.metadata.get("range")
        if choices is not None and value not in choices:
            raise KnobError(name, f, value, "one of " + ", ".join(map(str, choices)))
        if rng is not None and not rng.contains(value):
            raise KnobError(name, f, value, str(rng))


def describe_default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        return f"{f.default:g}" if isinstance(f.default, float) else str(f.default)
    return ""
