"""Variants of one bicycle: rows of parameter values, their names and their validity.

Conventions: the `sweep` module docstring. Validity: each class's `validity` table
(`bikejax/_parameters/validity.py`), read here, never restated."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import jax
import numpy as np
from jaxtyping import Array, ArrayLike

from .._parameters.benchmark import Benchmark
from .._parameters.composed import Bicycle, parameter_names
from .._parameters.multibody import Multibody

Bike = Multibody | Benchmark | Bicycle


@dataclasses.dataclass(frozen=True)
class Layout:
    """The variants' structure of a `Bicycle`: its pytree structure, its base's class and
    its parameter names (`parameter_names`: "R_f", "arms.stiffness"); hashable, static
    like a bare base's class."""

    treedef: Any
    base: type[Benchmark | Multibody]
    fields: tuple[str, ...]

    @property
    def __name__(self) -> str:
        return f"Bicycle on a {self.base.__name__}"

    def names(self) -> tuple[str, ...]:
        return self.fields


Kind = type[Benchmark] | type[Multibody] | Layout


def kind_of(bike: Bike) -> Kind:
    """What `unchecked` rebuilds a variant of `bike` from: its class, or its `Layout`."""
    if isinstance(bike, Bicycle):
        return Layout(jax.tree.structure(bike), type(bike.base), parameter_names(bike))
    return type(bike)


TIED = tuple(Multibody.validity.tied)  # the wheel mass centres, set from R_r, R_f, W_b
ASYMMETRIC = tuple(f"y_G{i}" for i in (2, 3)) + tuple(
    f"I_{a}{i}" for i in range(1, 5) for a in ("xz", "yz")
) + ("I_xy1", "I_xy4")  # fmt: skip


def base_row(bike: Bike) -> np.ndarray:
    if not isinstance(bike, (Multibody, Benchmark, Bicycle)):
        raise TypeError(f"expected a Multibody, Benchmark or Bicycle, got {type(bike).__name__}")
    leaves = [np.asarray(x, dtype=np.float64) for x in jax.tree.leaves(bike)]
    if any(x.ndim for x in leaves):
        raise ValueError("the base bicycle must be a single bicycle (scalar fields), not a batch")
    return np.array(leaves)


def check_names(kind: Kind, names: Sequence[str]) -> list[int]:
    fields = kind.names()
    unknown = [n for n in names if n not in fields]
    if unknown:
        raise ValueError(f"unknown {kind.__name__} parameter(s) {', '.join(unknown)}")
    if (kind.base if isinstance(kind, Layout) else kind) is Multibody:
        tied = [n for n in names if n in TIED]
        if tied:
            raise ValueError(f"{', '.join(tied)}: the wheel mass centres follow their axles; vary R_r, R_f or W_b")
        asymmetric = [n for n in names if n in ASYMMETRIC]
        if asymmetric:
            raise ValueError(
                f"{', '.join(asymmetric)}: break the symmetry the upright linear model assumes "
                "(left-right, or a wheel's about its axle); they cannot be swept"
            )
    return [fields.index(n) for n in names]


def variant_rows(bike: Bike, changes: Mapping[str, ArrayLike]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(n, n_fields) rows of parameter values: the base bicycle with `changes` applied."""
    if not changes:
        raise ValueError("nothing to sweep: give at least one parameter and its values")
    columns = check_names(kind_of(bike), list(changes))
    values = {n: np.atleast_1d(np.asarray(v, dtype=np.float64)) for n, v in changes.items()}
    shapes = {n: v.shape for n, v in values.items()}
    if any(len(s) != 1 for s in shapes.values()) or len(set(shapes.values())) != 1:
        raise ValueError(f"the values of the swept parameters must be 1-D arrays of one length, got {shapes}")
    rows = np.tile(base_row(bike), (len(next(iter(values.values()))), 1))
    rows[:, columns] = np.stack(list(values.values()), axis=-1)
    return rows, values


def grid(axes: Mapping[str, ArrayLike]) -> dict[str, np.ndarray]:
    """The Cartesian product of 1-D value arrays, flattened for `sweep` (first name slowest):
    `sweep(mb, grid({"R_f": r, "epsilon": e}))` evaluates every (R_f, epsilon) pair."""
    mesh = np.meshgrid(*(np.asarray(v, dtype=np.float64) for v in axes.values()), indexing="ij")
    return {n: m.ravel() for n, m in zip(axes, mesh)}


def unchecked(kind: Kind, values: Sequence[Array]) -> Bike:
    """A parameter set (or a `Bicycle`) from traced values (inside jit no validation runs),
    the base's tied fields following."""
    if isinstance(kind, Layout):
        bike = jax.tree.unflatten(kind.treedef, list(values))
        return bike.replace(base=unchecked(kind.base, jax.tree.leaves(bike.base)))
    fields = dict(zip(kind.names(), values))
    return kind(**fields | kind.validity.tie(fields))


def is_valid(bike: Bike) -> Array:
    """Whether a (traced) variant is a physical bicycle: `bike.valid()`, the class's
    validity rules without the inertia tolerances (triangle inequality, zero moments)."""
    return bike.valid()
