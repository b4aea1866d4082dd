"""Reading and writing bicycle parameter files in BicycleParameters' formats.

* `<Name>Benchmark.txt`: one `name = value+/-std` line per parameter (the `+/-std` part
  is optional and ignored), `#` comments.
* YAML (`.yml`, `.yaml`), read with PyYAML's safe loader: BicycleParameters'
  parameter sets (its `parameter_sets` folder) with a `values:` mapping (and `parameterization`, `parameters`,
  `rider`, `description` keys), or a flat `name: value` mapping. A value may be a number,
  a string such as `0.08+/-0.001`, or a mapping `{value: 0.08, std: 0.001}`. The
  parameterization is `benchmark` (Meijaard 2007) or `principal` (Moore 2019, converted
  exactly by `principal.principal_to_benchmark`), `Moore2012` (converted exactly by
  `moore2012.moore2012_to_benchmark`) or `MooreRiderLean2012` (a bicycle with a leaning
  rider: `load_bicycle` reads it as a `Bicycle`); a file without a `parameterization`
  key is read as whichever set of names it holds.

Entries that are not parameters of the set (a speed `v`, `IRzz`, `yB`, the extra bodies
`mG`, `IGxx`, `mS`, a nested `notes:` block, ...) are ignored with a warning. A missing
parameter, an unreadable value, a parameter given twice, a file that is not text (binary
data) and a directory raise, naming the parameter and the file (and the line).
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .benchmark import Benchmark
from .composed import Bicycle
from .moore2012 import (
    MOORE2012_TIED,
    Moore2012,
    MooreRiderLean2012,
    check_tied,
    moore2012_to_benchmark,
    rider_lean_to_bicycle,
)
from .principal import PRINCIPAL, PRINCIPAL_TIED, principal_to_benchmark
from .validity import InvalidParameterError, lenient_triangle_inequality

__all__ = ["load", "load_bicycle", "read_values", "save"]

_YAML_SUFFIXES = (".yml", ".yaml")
_PARAMETERIZATIONS = {"benchmark": "benchmark", "meijaard2007": "benchmark", "principal": "principal"}
_PARAMETERIZATIONS |= {"moore2019": "principal", "moore2012": "moore2012", "mooreriderlean2012": "mooreriderlean2012"}
# Each parameterization: (the names it needs, the further names it accepts, its builder from numbers).
_KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...], Any]] = {
    "benchmark": (Benchmark.names(), (), Benchmark.from_dict),
    "principal": (PRINCIPAL, tuple(PRINCIPAL_TIED), principal_to_benchmark),
    "moore2012": (Moore2012.names(), tuple(MOORE2012_TIED), lambda v: moore2012_to_benchmark(_moore(Moore2012, v))),
    "mooreriderlean2012": (
        MooreRiderLean2012.names(),
        tuple(MOORE2012_TIED),
        lambda v: rider_lean_to_bicycle(_moore(MooreRiderLean2012, v)),
    ),
}


def _moore(kind: Any, values: dict[str, float]) -> Any:
    """A Moore (2012) set from a file's numbers, its tied entries checked and dropped."""
    check_tied(values, kind.__name__)
    return kind.from_dict({n: values[n] for n in kind.names()})


_METADATA = ("parameterization", "parameters", "rider", "description")


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, rejecting a key given twice in one mapping (which
    `yaml.safe_load` silently resolves to the last value)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        lines: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            line = key_node.start_mark.line + 1
            if isinstance(key, (str, int, float)) and key in lines:
                raise InvalidParameterError(f"line {line}: {key!r} given twice (lines {lines[key]} and {line})")
            lines[key] = line
        return super().construct_mapping(node, deep)


def _text(path: Path) -> str:
    """The file's text (UTF-8, a byte order mark allowed); clear errors naming it."""
    if path.is_dir():
        raise IsADirectoryError(f"{path}: is a directory, not a bicycle parameter file")
    if not path.is_file():
        raise FileNotFoundError(f"no such bicycle parameter file: {path}")
    data = path.read_bytes()
    if b"\0" in data:
        raise InvalidParameterError(f"{path}: not a text file (binary data)")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise InvalidParameterError(f"{path}: not a UTF-8 text file (byte {error.start})") from None


def _read_text(path: Path, text: str) -> dict[str, Any]:
    entries: dict[str, Any] = {}
    lines: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#")[0].strip()
        if not line:
            continue
        name, sep, value = line.partition("=")
        name = name.strip()
        if not sep or not name:
            raise InvalidParameterError(f"{path}, line {number}: expected 'name = value+/-std', got {line!r}")
        if name in entries:
            twice = f"{name!r} given twice (lines {lines[name]} and {number})"
            raise InvalidParameterError(f"{path}, line {number}: {twice}")
        entries[name], lines[name] = value, number
    return entries


def _read_yaml(path: Path, text: str) -> tuple[str | None, dict[Any, Any]]:
    """(the parameterization named in the file or None, the parameter entries)."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader: safe_load with duplicate keys rejected
    except InvalidParameterError as error:
        raise InvalidParameterError(f"{path}, {error}") from None
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = f", line {mark.line + 1}" if mark is not None else ""
        raise InvalidParameterError(f"{path}{where}: not valid YAML: {error.problem or error.context}") from None
    except yaml.YAMLError as error:
        raise InvalidParameterError(f"{path}: not valid YAML: {error}") from None
    if not isinstance(data, dict):
        got = type(data).__name__
        raise InvalidParameterError(f"{path}: expected a mapping of parameter names to values, got {got}")
    kind = data.get("parameterization")
    if kind is not None:
        if str(kind).lower() not in _PARAMETERIZATIONS:
            known = ", ".join(sorted(_PARAMETERIZATIONS))
            raise InvalidParameterError(f"{path}: unsupported parameterization {kind!r} (known: {known})")
        kind = _PARAMETERIZATIONS[str(kind).lower()]
    if "values" in data:
        if not isinstance(data["values"], dict):
            raise InvalidParameterError(f"{path}: 'values' must be a mapping of parameter names to values")
        return kind, data["values"]
    return kind, {k: v for k, v in data.items() if k not in _METADATA}


def _number(name: str, value: Any, path: Path) -> float:
    """A parameter's value: a number, 'value+/-std' text or {value: ..., std: ...}."""
    if isinstance(value, dict) and "value" in value and set(value) <= {"value", "std"}:
        value = value["value"]
    if isinstance(value, str):
        try:
            return float(value.split("+/-")[0].strip())
        except ValueError:
            pass
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    raise InvalidParameterError(f"{path}: cannot read the value of {name!r}: {value!r:.80}")


def _parameterization(kind: str | None, entries: Mapping[Any, Any]) -> str:
    """The named parameterization, or the one whose names the entries hold."""
    if kind is not None:
        return kind
    if all(n in entries for n in Benchmark.names()):
        return "benchmark"
    if all(n in entries for n in Moore2012.names()):
        return "mooreriderlean2012" if all(n in entries for n in MooreRiderLean2012.names()) else "moore2012"
    principal_only = set(PRINCIPAL) - set(Benchmark.names())
    return "principal" if "mB" not in entries and principal_only & set(entries) else "benchmark"


def load(path: str | os.PathLike, *, strict: bool = True) -> Benchmark:
    """Read a `Benchmark` from a BicycleParameters `.txt` or YAML parameter file.

    With `strict=False` the inertia tolerances (`validity.py`: a broken triangle
    inequality, as some measured bicycles have within measurement error, or a zero
    principal moment) give a warning instead of an error. A leaning-rider file
    (`MooreRiderLean2012`) is a composed bicycle: read it with `load_bicycle`.
    """
    bike = _load(Path(path), strict)
    if not isinstance(bike, Benchmark):
        raise InvalidParameterError(f"{path}: a bicycle with a leaning rider; read it with load_bicycle")
    return bike


def load_bicycle(path: str | os.PathLike, *, strict: bool = True) -> Bicycle:
    """Read a `Bicycle` from any file `load` reads (every slot empty) or from a
    BicycleParameters `MooreRiderLean2012` YAML file (the base with the lower body and a
    `LeaningRider`: `moore2012.rider_lean_to_bicycle`). `strict` as in `load`."""
    bike = _load(Path(path), strict)
    return bike if isinstance(bike, Bicycle) else Bicycle(bike)


def _load(path: Path, strict: bool) -> Benchmark | Bicycle:
    text = _text(path)
    if path.suffix.lower() in _YAML_SUFFIXES:
        kind, entries = _read_yaml(path, text)
        kind = _parameterization(kind, entries)
    else:
        kind, entries = "benchmark", _read_text(path, text)
    names, tied, build = _KINDS[kind]
    used = set(names) | set(tied)
    ignored = sorted(str(n) for n in entries if n not in used)
    if ignored:
        warnings.warn(
            f"{path.name}: ignoring entries that are not {kind} parameters: {', '.join(ignored)}",
            stacklevel=3,
        )
    missing = [n for n in names if n not in entries]
    if missing:
        raise InvalidParameterError(f"{path}: missing {kind} parameter(s) {', '.join(missing)}")
    values = {n: _number(n, entries[n], path) for n in sorted(used & set(entries), key=str)}
    if strict:
        return build(values)
    with lenient_triangle_inequality():
        return build(values)


def read_values(path: str | os.PathLike) -> dict[str, float]:
    """The numbers of a BicycleParameters `.txt` or YAML file by name (a `+/-std` dropped),
    with no check that they form a parameter set: a rider file such as
    `JasonBrowserBenchmark.txt` holds only the rider's mB, xB, yB, zB and inertias."""
    path = Path(path)
    text = _text(path)
    entries = _read_yaml(path, text)[1] if path.suffix.lower() in _YAML_SUFFIXES else _read_text(path, text)
    return {str(n): _number(str(n), v, path) for n, v in entries.items()}


def _scalar(bike: Benchmark, name: str) -> float:
    value = np.asarray(getattr(bike, name), dtype=np.float64)
    if value.ndim != 0:
        raise ValueError(f"save writes one bicycle; parameter {name} has shape {value.shape}")
    return float(value)


def save(bike: Benchmark, path: str | os.PathLike, *, description: str = "") -> None:
    """Write `bike` as `<Name>Benchmark.txt` (`name = value+/-0.0`) or, for a `.yml` or
    `.yaml` path, as a BicycleParameters parameter set with a `values:` mapping (written
    by `yaml.safe_dump`, with BicycleParameters' keys; `rider: null`: not recorded).

    Floats are written exactly (shortest repr), so `load(save(bike))` reproduces them.
    """
    if not isinstance(bike, Benchmark):
        raise TypeError(f"save expects a Benchmark, got {type(bike).__name__}")
    path = Path(path)
    values = {name: _scalar(bike, name) for name in Benchmark.names()}
    if path.suffix.lower() in _YAML_SUFFIXES:
        document = {
            "parameterization": "benchmark",
            "parameters": re.sub(r"[^A-Za-z0-9_-]", "", path.stem),
            "rider": None,
            "description": description,
            "values": values,
        }
        path.write_text(yaml.safe_dump(document, sort_keys=False))
    else:
        path.write_text("\n".join(f"{n} = {v!r}+/-0.0" for n, v in values.items()) + "\n")
