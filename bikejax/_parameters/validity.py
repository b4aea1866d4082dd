"""What makes a parameter set a physical bicycle: one definition per parameter class.

Each class (`Benchmark`, `Multibody`) carries a `Validity` table: the fields that must be
> 0, the open intervals of angles, the fields tied to others (a wheel's mass centre at its
axle), the bodies' inertia tensors and the joint conditions of several fields. Every rule
is written once, against an array namespace `xp`:

* `Validity.check` (NumPy) runs when a concrete parameter set is built and raises
  `InvalidParameterError` naming the parameters;
* `Validity.holds` (jax.numpy, traceable: no Python branch on values) is the `valid` flag
  of a batch (`ParameterSet.valid()`, the sweeps, `critical_speeds`);
* `Validity.range` and `Validity.tie` give the optimizer its physical ranges and the tied
  fields.

Two tiers. *Physical* conditions always hold: finite values; lengths, masses and g > 0;
angles in their intervals; tied fields; joint conditions; every inertia tensor positive
semi-definite (no negative principal moment). *Tolerances* hold by default but only warn
within `lenient_triangle_inequality()` (as `load(path, strict=False)` does for measured
or designed data), and a batch's `valid` flag does not require them: the triangle
inequality of principal moments (measured bicycles break it by 1-3%) and a zero principal
moment (BicycleParameters' `benchmark-extendedoptc.yml` has IHyy = 0, which the linear
model does not see).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import math
import operator
import warnings
from collections.abc import Callable, Iterator, Mapping
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np

__all__ = [
    "Condition",
    "InvalidParameterError",
    "Validity",
    "lenient_triangle_inequality",
    "principal_minors",
]

_STRICT = contextvars.ContextVar("strict_inertia_tolerances", default=True)

Entry = str | float  # a field name, or a constant value
Values = Mapping[str, Any]  # field name -> array (NumPy or JAX)


class InvalidParameterError(ValueError):
    """A parameter value is missing, unknown, non-finite or physically invalid.

    The message always names the offending parameter(s).
    """


class Condition(NamedTuple):
    """One rule: `holds(values, xp)` is an elementwise boolean over the batch.

    `fields` are the parameters an error names; `requirement` completes the sentence
    "<fields> ..." (it may use `{measure}`, the value of `measure(values, xp)` at the
    worst member). `tolerance`: a measurement tolerance (see the module docstring)."""

    fields: tuple[str, ...]
    requirement: str
    holds: Callable[[Values, Any], Any]
    tolerance: bool = False
    measure: Callable[[Values, Any], Any] | None = None


def _value(values: Values, entry: Entry, like: str) -> Any:
    """A field's value, or a constant broadcast like the field `like`."""
    return values[entry] if isinstance(entry, str) else entry + 0.0 * values[like]


def principal_minors(entries: tuple[Any, ...], xp) -> tuple[Any, ...]:
    """The 7 principal minors of the symmetric tensor with entries (xx, yy, zz, xy, xz, yz),
    each divided by scale^order (scale: the largest |diagonal entry|, 1 if all are 0).
    A tensor is positive definite iff all are > 0, semi-definite iff all are >= 0."""
    xx, yy, zz, xy, xz, yz = entries
    scale = xp.maximum(xp.maximum(xp.abs(xx), xp.abs(yy)), xp.abs(zz))
    scale = xp.where(scale > 0, scale, 1.0)
    det = xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz)
    seconds = (xx * yy - xy * xy, xx * zz - xz * xz, yy * zz - yz * yz)
    return (xx / scale, yy / scale, zz / scale, *(m / scale**2 for m in seconds), det / scale**3)


def _triangle_excess(entries: tuple[Any, ...], xp) -> Any:
    """max_i (2 p_i - sum p) / max |p| over the principal moments p (> 0: broken)."""
    xx, yy, zz, xy, xz, yz = xp.broadcast_arrays(*entries)
    rows = [xp.stack([a, b, c], -1) for a, b, c in ((xx, xy, xz), (xy, yy, yz), (xz, yz, zz))]
    principal = xp.linalg.eigvalsh(xp.stack(rows, -2))
    scale = xp.max(xp.abs(principal), axis=-1)
    scale = xp.where(scale > 0, scale, 1.0)
    return xp.max(2 * principal - xp.sum(principal, axis=-1, keepdims=True), axis=-1) / scale


_SEMI_DEFINITE_TOLERANCE = 1e-12  # rounding of a rotated tensor with a zero principal moment


def _bound(x: float) -> str:
    return {math.pi / 2: "pi/2", -math.pi / 2: "-pi/2", math.pi: "pi", -math.pi: "-pi"}.get(x, f"{x:g}")


@dataclasses.dataclass(frozen=True)
class Validity:
    """The validity rules of one parameter class (module docstring).

    - `positive`: fields that must be > 0.
    - `nonnegative`: fields that must be >= 0 (a part's stiffness, damping, inertia).
    - `intervals`: {field: (lo, hi, meaning)}, the open interval lo < field < hi.
    - `tied`: {field: (entry, meaning)}: the field must equal the entry (a field or a
      constant) within 1e-12 of the largest of `tie_scale`; it is not an independent
      parameter (sweeps and the optimizer set it from the entry).
    - `inertias`: {body label: (xx, yy, zz, xy, xz, yz) entries}, about the mass centre.
    - `joint`: further conditions of several fields.
    """

    positive: tuple[str, ...]
    intervals: Mapping[str, tuple[float, float, str]]
    inertias: Mapping[str, tuple[Entry, ...]]
    tied: Mapping[str, tuple[Entry, str]] = dataclasses.field(default_factory=dict)
    tie_scale: tuple[str, ...] = ()
    joint: tuple[Condition, ...] = ()
    nonnegative: tuple[str, ...] = ()

    @functools.cached_property
    def conditions(self) -> tuple[Condition, ...]:
        """Every condition, in the order errors report them."""
        out = []
        for n in self.positive:

            def positive(v: Values, xp: Any, n: str = n) -> Any:
                return v[n] > 0

            out.append(Condition((n,), "must be > 0", positive))
        for n in self.nonnegative:

            def nonnegative(v: Values, xp: Any, n: str = n) -> Any:
                return v[n] >= 0

            out.append(Condition((n,), "must be >= 0", nonnegative))
        for n, (lo, hi, meaning) in self.intervals.items():

            def inside(v: Values, xp: Any, n: str = n, lo: float = lo, hi: float = hi) -> Any:
                return (v[n] > lo) & (v[n] < hi)

            out.append(Condition((n,), f"must satisfy {_bound(lo)} < {n} < {_bound(hi)} ({meaning})", inside))
        out += self.joint
        for n, (entry, meaning) in self.tied.items():
            out.append(Condition((n,), f"must {meaning}", functools.partial(self._tie_holds, n, entry)))
        for label, entries in self.inertias.items():

            def tensor(v: Values, xp: Any, entries: tuple = entries) -> tuple:
                return tuple(v[e] if isinstance(e, str) else e for e in entries)

            def minimum(v: Values, xp: Any, tensor: Callable = tensor) -> Any:
                return functools.reduce(xp.minimum, principal_minors(tensor(v, xp), xp))

            def definite(v: Values, xp: Any, minimum: Callable = minimum) -> Any:
                return minimum(v, xp) >= -_SEMI_DEFINITE_TOLERANCE

            def strictly_definite(v: Values, xp: Any, minimum: Callable = minimum) -> Any:
                return minimum(v, xp) > 0

            def excess(v: Values, xp: Any, tensor: Callable = tensor) -> Any:
                return _triangle_excess(tensor(v, xp), xp)

            def triangle(v: Values, xp: Any, excess: Callable = excess) -> Any:
                return excess(v, xp) <= 1e-12

            subject = (f"inertia tensor of {label}",)
            out.append(
                Condition(subject, "is not positive definite (a principal moment of inertia is negative)", definite)
            )
            out.append(
                Condition(
                    subject,
                    "has a zero principal moment of inertia (positive semi-definite only)",
                    strictly_definite,
                    tolerance=True,
                )
            )
            out.append(
                Condition(
                    subject,
                    "breaks the triangle inequality (a principal moment exceeds the sum of the "
                    "other two by {measure:.2%} of the largest)",
                    triangle,
                    tolerance=True,
                    measure=excess,
                )
            )
        return tuple(out)

    def _tie_holds(self, name: str, entry: Entry, v: Values, xp) -> Any:
        scale = functools.reduce(xp.maximum, [xp.abs(v[s]) for s in self.tie_scale])
        return xp.abs(v[name] - _value(v, entry, self.tie_scale[0])) <= 1e-12 * scale

    def tie(self, values: Values) -> dict[str, Any]:
        """The tied fields' values from the others (traceable): `values | tie(values)`."""
        return {n: _value(values, entry, self.tie_scale[0]) for n, (entry, _) in self.tied.items()}

    def range(self, name: str) -> tuple[float, float]:
        """The interval a single field may take on its own: (0, inf) for `positive` and
        `nonnegative` fields (the optimizer keeps both strictly inside) and diagonal inertia
        entries, its interval for angles, else (-inf, inf)."""
        diagonal = {e for entries in self.inertias.values() for e in entries[:3] if isinstance(e, str)}
        if name in self.positive or name in self.nonnegative or name in diagonal:
            return 0.0, math.inf
        lo, hi, _ = self.intervals.get(name, (-math.inf, math.inf, ""))
        return lo, hi

    def holds(self, values: Values) -> Any:
        """Whether each member of a (traced) batch is physically valid: finite, and every
        condition but the tolerances (jax.numpy; no Python branch on values)."""
        v = {n: jnp.asarray(x, jnp.float64) for n, x in values.items()}
        flags = [jnp.isfinite(x) for x in v.values()]
        flags += [c.holds(v, jnp) for c in self.conditions if not c.tolerance]
        return functools.reduce(operator.and_, flags)

    def check(self, values: Mapping[str, np.ndarray], owner: str) -> None:
        """Raise `InvalidParameterError` naming every parameter that breaks a physical
        condition (NumPy arrays of one batch shape), then the tolerances (an error, or a
        warning within `lenient_triangle_inequality()`)."""
        failed = [c for c in self.conditions if not c.tolerance and not c.holds(values, np).all()]
        if failed:
            raise InvalidParameterError(f"{owner}: {_sentences(failed, values)}")
        broken = [c for c in self.conditions if c.tolerance and not c.holds(values, np).all()]
        if broken:
            message = f"{owner}: {_sentences(broken, values)}"
            if _STRICT.get():
                raise InvalidParameterError(message + "; measured data may be loaded with load(path, strict=False)")
            warnings.warn(message, stacklevel=2)


def _sentences(conditions: list[Condition], values: Mapping[str, np.ndarray]) -> str:
    """'a, b must be > 0; c must ...', grouping fields that fail the same requirement."""
    grouped: dict[str, list[str]] = {}
    for c in conditions:
        text = c.requirement
        if c.measure is not None:
            text = text.format(measure=float(np.max(c.measure(values, np))))
        grouped.setdefault(text, []).extend(c.fields)
    return "; ".join(f"{', '.join(dict.fromkeys(fields))} {text}" for text, fields in grouped.items())


@contextlib.contextmanager
def lenient_triangle_inequality() -> Iterator[None]:
    """Within this block the inertia tolerances (triangle inequality, a zero principal
    moment) warn instead of raising.

    Measured bicycles (BicycleParameters' Browser, Yellow, Yellowrev) break the triangle
    inequality by 1-3%, within measurement error; a tensor with a negative principal
    moment still raises.
    """
    token = _STRICT.set(False)
    try:
        yield
    finally:
        _STRICT.reset(token)
