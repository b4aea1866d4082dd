"""A flat, immutable pytree of named physical parameters, validated at the boundary.

Every leaf is a real number or an array of real numbers (so `jax.jit`, `jax.vmap`,
`jax.grad` and optax work on it directly; an array is a batch of bicycles). Checks run
when a user constructs one (keywords, `replace`, `from_dict`, a file) from concrete
values: a value of any other type (bool, complex, str, None, a list or tuple: use
`np.array([...])` for a batch, since a list would be a pytree node rather than a leaf)
raises `InvalidParameterError` naming the parameter, and so does a value that breaks the
class's `validity` rules (`validity.py`). Checks are skipped for traced values inside
`jit`/`vmap`/`grad`, where Python cannot branch on them; there `valid()` gives the rules
as a traceable flag. Pytree operations (`jax.tree.map`, the gradient that `jax.grad`
returns, optimizer updates) rebuild instances without checks, since their leaves need not
be a bicycle (a gradient may be zero or negative); call `validate()` on such a result to
check it, or `valid()` to flag its members.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar, TypeAlias, TypeVar, dataclass_transform

import jax
import numpy as np
from jaxtyping import Array

from .validity import InvalidParameterError, Validity, lenient_triangle_inequality

__all__ = ["InvalidParameterError", "ParameterSet", "Value", "lenient_triangle_inequality", "parameter_set"]

P = TypeVar("P", bound="ParameterSet")

Value: TypeAlias = float | np.ndarray | Array
"""A parameter's value: a real number, or an array of real numbers (a batch of bicycles)."""


def _real_array(name: str, value: Any, owner: str) -> np.ndarray | None:
    """`value` as a float64 NumPy array; None if it is traced; raises if it is not a real
    number or an array of real numbers."""
    if isinstance(value, jax.core.Tracer):
        return None
    if isinstance(value, (int, float, np.integer, np.floating, np.ndarray, jax.Array)) and not isinstance(
        value, (bool, np.bool_)
    ):
        array = np.asarray(value)
        if array.dtype.kind in "iuf":
            return array.astype(np.float64)
        kind = f"an array of {array.dtype}"
    else:
        kind = type(value).__name__
    hint = "; use np.array([...]) for a batch" if isinstance(value, (list, tuple)) else ""
    raise InvalidParameterError(
        f"{owner}: {name} must be a real number or an array of real numbers, got {kind} {value!r:.60}{hint}"
    )


@dataclass_transform(frozen_default=True)
def parameter_set(cls: type[P]) -> type[P]:
    """Class decorator: a frozen dataclass whose fields are all pytree leaves.

    Unflattening bypasses `__init__` (and so the checks), see the module docstring.
    """
    cls = dataclasses.dataclass(frozen=True, repr=False)(cls)
    names = tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    def flatten(obj):
        return tuple(getattr(obj, n) for n in names), None

    def unflatten(_, leaves):
        obj = object.__new__(cls)
        for name, leaf in zip(names, leaves):
            object.__setattr__(obj, name, leaf)
        return obj

    jax.tree_util.register_pytree_node(cls, flatten, unflatten)
    return cls


class ParameterSet:
    """Base of the parameter pytrees (`Benchmark`, `Multibody`).

    Subclasses are decorated with `parameter_set` and set `validity`, the table of their
    rules (`validity.Validity`), which both `validate()` and `valid()` read.
    """

    units: ClassVar[Mapping[str, str]] = {}
    descriptions: ClassVar[Mapping[str, str]] = {}
    validity: ClassVar[Validity]

    def __post_init__(self) -> None:
        self.validate()

    def validate(self: P) -> P:
        """Check concrete values (skipped if any is traced); return `self` or raise
        `InvalidParameterError` naming the offending parameter."""
        owner = type(self).__name__
        values = {}
        for name in self.names():
            array = _real_array(name, getattr(self, name), owner)
            if array is None:
                return self  # traced leaves: checks happen at the boundary only
            values[name] = array
        bad = [name for name, a in values.items() if not np.all(np.isfinite(a))]
        if bad:
            raise InvalidParameterError(f"{owner}: non-finite value for {', '.join(bad)}")
        try:
            arrays = np.broadcast_arrays(*values.values())
        except ValueError as error:
            shapes = {n: a.shape for n, a in values.items() if a.shape}
            raise InvalidParameterError(f"{owner}: parameter shapes do not broadcast: {shapes}") from error
        self.validity.check(dict(zip(values, arrays)), owner)
        return self

    def valid(self) -> Array:
        """Whether each member is a physical bicycle (`validity.py`: every rule but the
        inertia tolerances), as a boolean array of the batch shape; traceable."""
        return self.validity.holds(self.to_dict())

    # --- names and dictionaries -------------------------------------------------------

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Field names in their canonical order."""
        return tuple(f.name for f in dataclasses.fields(cls))  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        """The parameters as an ordered `{name: value}` dict."""
        return {name: getattr(self, name) for name in self.names()}

    @classmethod
    def from_dict(cls: type[P], values: Mapping[str, Any]) -> P:
        """Build from a mapping holding exactly the field names (errors name what is wrong)."""
        names = cls.names()
        unknown = sorted(set(values) - set(names))
        missing = [n for n in names if n not in values]
        if unknown:
            raise InvalidParameterError(f"{cls.__name__}: unknown parameter(s) {', '.join(unknown)}")
        if missing:
            raise InvalidParameterError(f"{cls.__name__}: missing parameter(s) {', '.join(missing)}")
        return cls(**{n: values[n] for n in names})

    def replace(self: P, **changes: Any) -> P:
        """A copy with some parameters changed (validated like a new instance)."""
        unknown = sorted(set(changes) - set(self.names()))
        if unknown:
            raise InvalidParameterError(f"{type(self).__name__}: unknown parameter(s) {', '.join(unknown)}")
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def __repr__(self) -> str:
        items = ", ".join(f"{n}={_short(getattr(self, n))}" for n in self.names())
        return f"{type(self).__name__}({items})"


def _short(value: Any) -> str:
    if isinstance(value, jax.core.Tracer):
        return type(value).__name__
    array = np.asarray(value) if isinstance(value, (int, float, np.ndarray, np.generic, jax.Array)) else None
    if array is None or array.dtype.kind not in "biuf":
        return type(value).__name__
    if array.ndim == 0:
        return f"{float(array):.12g}"
    return f"array{array.shape}"
