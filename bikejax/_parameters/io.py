"""Reading and writing bicycle parameter files in BicycleParameters' formats.

* `<Name>Benchmark.txt`: one `name = value+/-std` line per parameter (the `+/-std` part
  is optional and ignored).
* YAML parameter sets: either BicycleParameters' `parameter_sets/*.yml` with a `values:`
  mapping (and `parameterization`, `parameters`, `rider`, `description` keys) or a flat
  `name: value` list. Only this simple subset of YAML is read (no dependency on PyYAML).

Entries that are not `Benchmark` fields (a speed `v`, `IRzz`, `yB`, the extra bodies
`mG`, `IGxx`, `mS`, ...) are ignored with a warning; a missing field or an unreadable
value raises `InvalidParameterError` naming it.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np

from .benchmark import Benchmark
from .parameter_set import InvalidParameterError, lenient_triangle_inequality

__all__ = ["load", "save"]

_YAML_SUFFIXES = (".yml", ".yaml")


def _parse_number(name: str, text: str, path: Path) -> float:
    value = text.split("+/-")[0].strip()
    try:
        return float(value)
    except ValueError:
        raise InvalidParameterError(f"{path}: cannot read the value of {name!r}: {text.strip()!r}") from None


def _read_text(path: Path) -> dict[str, str]:
    entries: dict[str, str] = {}
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.split("#")[0].strip()
        if not line:
            continue
        name, sep, value = line.partition("=")
        if not sep or not name.strip():
            raise InvalidParameterError(f"{path}, line {number}: expected 'name = value+/-std', got {line!r}")
        entries[name.strip()] = value
    return entries


def _read_yaml(path: Path) -> dict[str, str]:
    """Top-level `key: value` pairs, or the pairs of the `values:` block if there is one."""
    top: dict[str, str] = {}
    block: dict[str, str] | None = None
    in_values = in_text_block = False
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.split("#")[0].rstrip() if not in_text_block else raw.rstrip()
        if not line.strip():
            continue
        indented = raw[:1].isspace()
        if in_text_block and indented:
            continue  # body of a `description: |` block
        in_text_block = False
        key, sep, value = line.strip().partition(":")
        if not sep:
            raise InvalidParameterError(f"{path}, line {number}: expected 'name: value', got {line.strip()!r}")
        key, value = key.strip(), value.strip()
        if not indented:
            in_values = key == "values" and value == ""
            if in_values:
                block = {}
            elif value in ("|", ">", "|-", ">-"):
                in_text_block = True
            else:
                top[key] = value
        elif in_values and block is not None:
            block[key] = value
    return block if block is not None else top


def load(path: str | os.PathLike, *, strict: bool = True) -> Benchmark:
    """Read a `Benchmark` from a BicycleParameters `.txt` or YAML parameter file.

    With `strict=False` an inertia tensor that breaks the triangle inequality (as some
    measured bicycles do, within measurement error) gives a warning instead of an error.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such bicycle parameter file: {path}")
    entries = _read_yaml(path) if path.suffix.lower() in _YAML_SUFFIXES else _read_text(path)
    names = Benchmark.names()
    ignored = sorted(set(entries) - set(names))
    if ignored:
        warnings.warn(
            f"{path.name}: ignoring entries that are not benchmark parameters: {', '.join(ignored)}",
            stacklevel=2,
        )
    missing = [n for n in names if n not in entries]
    if missing:
        raise InvalidParameterError(f"{path}: missing benchmark parameter(s) {', '.join(missing)}")
    values = {n: _parse_number(n, entries[n], path) for n in names}
    if strict:
        return Benchmark(**values)
    with lenient_triangle_inequality():
        return Benchmark(**values)


def _scalar(bike: Benchmark, name: str) -> float:
    value = np.asarray(getattr(bike, name), dtype=np.float64)
    if value.ndim != 0:
        raise ValueError(f"save writes one bicycle; parameter {name} has shape {value.shape}")
    return float(value)


def save(bike: Benchmark, path: str | os.PathLike, *, description: str = "") -> None:
    """Write `bike` as `<Name>Benchmark.txt` (`name = value+/-0.0`) or, for a `.yml` or
    `.yaml` path, as a BicycleParameters parameter set with a `values:` mapping.

    Values are written with `repr`, so `load(save(bike))` reproduces them exactly.
    """
    if not isinstance(bike, Benchmark):
        raise TypeError(f"save expects a Benchmark, got {type(bike).__name__}")
    path = Path(path)
    values = {name: _scalar(bike, name) for name in Benchmark.names()}
    if path.suffix.lower() in _YAML_SUFFIXES:
        lines = ["parameterization: benchmark", f"parameters: {re.sub(r'[^A-Za-z0-9_-]', '', path.stem)}"]
        if description:
            lines += ["description: |", *(f"  {text}" for text in description.splitlines())]
        lines += ["values:", *(f"  {n}: {v!r}" for n, v in values.items())]
    else:
        lines = [f"{n} = {v!r}+/-0.0" for n, v in values.items()]
    path.write_text("\n".join(lines) + "\n")
