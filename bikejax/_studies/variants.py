"""Variants of one bicycle: rows of parameter values, their names and their validity.

Conventions and validity rules: `docs/studies.md`."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from .._parameters.benchmark import Benchmark
from .._parameters.multibody import Multibody, benchmark_inertias, frame_lengths, inertia_tensors

Bike = Multibody | Benchmark

TIED = ("x_G1", "y_G1", "z_G1", "x_G4", "y_G4", "z_G4")
ASYMMETRIC = tuple(f"y_G{i}" for i in (2, 3)) + tuple(
    f"I_{a}{i}" for i in range(1, 5) for a in ("xz", "yz")
) + ("I_xy1", "I_xy4")  # fmt: skip


def base_row(bike: Bike) -> np.ndarray:
    if not isinstance(bike, (Multibody, Benchmark)):
        raise TypeError(f"expected a Multibody or Benchmark, got {type(bike).__name__}")
    leaves = [np.asarray(x, dtype=np.float64) for x in jax.tree.leaves(bike)]
    if any(x.ndim for x in leaves):
        raise ValueError("the base bicycle must be a single bicycle (scalar fields), not a batch")
    return np.array(leaves)


def check_names(kind: type, names: Sequence[str]) -> list[int]:
    fields = kind.names()
    unknown = [n for n in names if n not in fields]
    if unknown:
        raise ValueError(f"unknown {kind.__name__} parameter(s) {', '.join(unknown)}")
    if kind is Multibody:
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
    columns = check_names(type(bike), list(changes))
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


def unchecked(kind: type, values: Sequence[Array]) -> Bike:
    """A parameter set from traced values (inside jit no validation runs)."""
    fields = dict(zip(kind.names(), values))
    if kind is Multibody:
        fields |= {"x_G1": 0.0 * fields["R_r"], "y_G1": 0.0 * fields["R_r"], "z_G1": fields["R_r"]}
        fields |= {"x_G4": fields["W_b"], "y_G4": 0.0 * fields["W_b"], "z_G4": fields["R_f"]}
    return kind(**fields)


def positive_definite(tensors: Array) -> Array:
    """Sylvester's criterion on (..., 3, 3) symmetric tensors."""
    t = tensors
    minor2 = t[..., 0, 0] * t[..., 1, 1] - t[..., 0, 1] * t[..., 1, 0]
    return jnp.all((t[..., 0, 0] > 0) & (minor2 > 0) & (jnp.linalg.det(t) > 0), axis=-1)


def is_valid(bike: Bike) -> Array:
    """Whether a (traced) variant is a physical bicycle (module docstring)."""
    finite = jnp.all(jnp.isfinite(jnp.stack(jax.tree.leaves(bike))))
    if isinstance(bike, Multibody):
        b = bike
        positive = jnp.stack([b.R_r, b.R_f, b.W_b, b.g, b.m_1, b.m_2, b.m_3, b.m_4])
        lengths = jnp.stack(frame_lengths(b.R_r, b.R_f, b.W_b, b.H_f, b.beta, b.epsilon))
        angles = (jnp.abs(b.epsilon) < math.pi / 2) & (jnp.cos(b.beta - b.epsilon) > 0)
        shape = angles & jnp.all(lengths > 0)
        tensors = inertia_tensors(b)
    else:
        b = bike
        positive = jnp.stack([b.w, b.g, b.rR, b.rF, b.mR, b.mB, b.mH, b.mF])
        shape = (b.lam > 0) & (b.lam < math.pi / 2)
        tensors = benchmark_inertias(b)
    return finite & jnp.all(positive > 0) & shape & positive_definite(tensors)
