"""Rotation matrices as (..., 3, 3) arrays: the elementary rotations of Pappalardo et al.
(2021), Eqs. 4-5, the Z-X-Y attitude used throughout, and Rodrigues' axis rotation."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

Vector3 = Float[Array, "3"]
Matrix3 = Float[Array, "3 3"]


def plane_rotation(angle: ArrayLike, i: int, j: int) -> Matrix3:
    """Rotation by `angle` in the (i, j) coordinate plane (from axis i towards axis j);
    a batch of angles gives a (..., 3, 3) stack."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    rows = [[jnp.ones_like(c) if r == k else jnp.zeros_like(c) for k in range(3)] for r in range(3)]
    rows[i][i], rows[i][j], rows[j][i], rows[j][j] = c, -s, s, c
    return jnp.stack([jnp.stack(r, -1) for r in rows], -2)


def rot_x(angle: ArrayLike) -> Matrix3:
    """Right-handed rotation about x by `angle` [rad] (Pappalardo et al. 2021, Eq. 4)."""
    return plane_rotation(angle, 1, 2)


def rot_y(angle: ArrayLike) -> Matrix3:
    """Right-handed rotation about y by `angle` [rad] (Pappalardo et al. 2021, Eq. 4)."""
    return plane_rotation(angle, 2, 0)


def rot_z(angle: ArrayLike) -> Matrix3:
    """Right-handed rotation about z by `angle` [rad] (Pappalardo et al. 2021, Eq. 5)."""
    return plane_rotation(angle, 0, 1)


def rotation(theta: Vector3) -> Matrix3:
    """`Rz(yaw) Rx(lean) Ry(pitch)` for `theta = (yaw, lean, pitch)` [rad] (Z-X-Y angles)."""
    return rot_z(theta[0]) @ rot_x(theta[1]) @ rot_y(theta[2])


def axis_rotation(axis: Vector3, angle: ArrayLike) -> Matrix3:
    """Right-handed rotation by `angle` [rad] about the unit vector `axis` (Rodrigues)."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    skew = jnp.cross(axis, jnp.eye(3)).T  # column k: axis x e_k
    return c * jnp.eye(3) + s * skew + (1 - c) * jnp.outer(axis, axis)
