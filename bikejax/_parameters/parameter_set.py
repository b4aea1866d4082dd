"""A flat, immutable pytree of named physical parameters, validated at the boundary.

Every leaf is a number or an array (so `jax.jit`, `jax.vmap`, `jax.grad` and optax work
on it directly). Checks run when a user constructs one (keywords, `replace`, `from_dict`,
a file) from concrete values, and are skipped for traced values inside `jit`/`vmap`/
`grad`, where Python cannot branch on them. Pytree operations (`jax.tree.map`, the
gradient that `jax.grad` returns, optimizer updates) rebuild instances without checks,
since their leaves need not be a bicycle (a gradient may be zero or negative); call
`validate()` on such a result to check it.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import warnings
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar, TypeVar

import jax
import numpy as np

__all__ = ["InvalidParameterError", "ParameterSet", "lenient_triangle_inequality", "parameter_set"]

_STRICT_TRIANGLE = contextvars.ContextVar("strict_triangle_inequality", default=True)

P = TypeVar("P", bound="ParameterSet")


class InvalidParameterError(ValueError):
    """A parameter value is missing, unknown, non-finite or physically invalid.

    The message always names the offending parameter(s).
    """


def _concrete(value: Any) -> np.ndarray | None:
    """`value` as a float64 NumPy array, or None if it is traced or not numeric."""
    if isinstance(value, jax.core.Tracer):
        return None
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, (int, float, np.number, np.ndarray, jax.Array)):
        try:
            return np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError):
            return None
    return None


def parameter_set(cls: type[P]) -> type[P]:
    """Class decorator: a frozen dataclass whose fields are all pytree leaves.

    Unflattening bypasses `__init__` (and so the checks), see the module docstring.
    """
    cls = dataclasses.dataclass(frozen=True, repr=False)(cls)
    names = tuple(f.name for f in dataclasses.fields(cls))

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

    Subclasses are decorated with `parameter_set` and implement `_check(values)`, which
    receives every field as a float64 NumPy array (broadcast to a common batch shape)
    and raises `InvalidParameterError`.
    """

    units: ClassVar[Mapping[str, str]] = {}
    descriptions: ClassVar[Mapping[str, str]] = {}

    def __post_init__(self) -> None:
        self.validate()

    def validate(self: P) -> P:
        """Check concrete values (skipped if any is traced); return `self` or raise
        `InvalidParameterError` naming the offending parameter."""
        values = {}
        for name in self.names():
            array = _concrete(getattr(self, name))
            if array is None:
                return self  # traced or placeholder leaves: checks happen at the boundary only
            values[name] = array
        bad = [name for name, a in values.items() if not np.all(np.isfinite(a))]
        if bad:
            raise InvalidParameterError(f"{type(self).__name__}: non-finite value for {', '.join(bad)}")
        try:
            arrays = np.broadcast_arrays(*values.values())
        except ValueError as error:
            shapes = {n: a.shape for n, a in values.items() if a.shape}
            raise InvalidParameterError(
                f"{type(self).__name__}: parameter shapes do not broadcast: {shapes}"
            ) from error
        self._check(dict(zip(values, arrays)))
        return self

    def _check(self, values: dict[str, np.ndarray]) -> None:
        raise NotImplementedError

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
    array = _concrete(value)
    if array is None:
        return type(value).__name__
    if array.ndim == 0:
        return f"{float(array):.12g}"
    return f"array{array.shape}"


def check_positive(values: dict[str, np.ndarray], names: tuple[str, ...], owner: str) -> None:
    """Raise naming every parameter in `names` that is not > 0 (anywhere in a batch)."""
    bad = [n for n in names if not np.all(values[n] > 0)]
    if bad:
        raise InvalidParameterError(f"{owner}: {', '.join(bad)} must be > 0")


def check_inertia(tensor: np.ndarray, label: str, owner: str) -> None:
    """Raise if a (..., 3, 3) inertia tensor is not positive definite or breaks the
    triangle inequality of principal moments (each <= the sum of the other two)."""
    tensor = np.asarray(tensor, dtype=np.float64)
    principal = np.linalg.eigvalsh(tensor)
    scale = np.max(np.abs(principal), axis=-1, keepdims=True)
    if not np.all(principal > 0):
        raise InvalidParameterError(f"{owner}: inertia tensor of {label} is not positive definite")
    total = np.sum(principal, axis=-1, keepdims=True)
    excess = np.max((2 * principal - total) / scale)
    if excess > 1e-12:
        message = (
            f"{owner}: inertia tensor of {label} breaks the triangle inequality "
            f"(a principal moment exceeds the sum of the other two by {excess:.2%} of the largest)"
        )
        if _STRICT_TRIANGLE.get():
            raise InvalidParameterError(message + "; measured data may be loaded with load(path, strict=False)")
        warnings.warn(message, stacklevel=2)


@contextlib.contextmanager
def lenient_triangle_inequality() -> Iterator[None]:
    """Within this block a broken inertia triangle inequality warns instead of raising.

    Measured bicycles (BicycleParameters' Browser, Yellow, Yellowrev) break it by 1-3%,
    within measurement error; a non positive-definite tensor still raises.
    """
    token = _STRICT_TRIANGLE.set(False)
    try:
        yield
    finally:
        _STRICT_TRIANGLE.reset(token)
