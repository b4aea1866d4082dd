"""The global map of steady turns and the stable components of the region of stable turns
(method: docs/steady_turns.md, "The whole region"; the tongue from upright: `region`).

A steady turn is a graph over (roll, steer): at each angle pair the 2x2 solve of `steady`
gives its speed and torque, or no turn. Right turns (roll > 0; left ones mirror them) are
mapped on four sides, each a grid over the roll and a nominal speed v_n:

    steer = s e (the normal branch, |steer| < pi/2) or s (pi - e) (the handlebar turned
    round), s = +-1, e = arctan(g L tan(roll) / v_n^2), L = 1 m,

the kinematic steer of a turn of radius v_n^2 / (g tan(roll)) of a unit wheelbase, so that
log v_n is close to the log of the turn's speed near straight running (where the turns
crowd towards steer 0 and pi). A coarse grid (every side in full) and a flood fill on a
fine one around its stable nodes give the turns and their eigenvalues
(`eigen.turn_with_eigenvalues`, batched in chunks of one shape) and the margin, the largest
real part of the four eigenvalues or the excess of the speed over `MAX_SPEED` (the map's
domain). The stable set {margin < 0} of each side is contoured (contourpy, on the grid)
and every contour vertex, a point on a grid edge between a stable and an unstable (or
missing) turn, is then solved exactly on that edge (false position with the Illinois
modification on the margin): so every polygon vertex lies on the boundary, to the root's
tolerance, and is labelled by what happens there: a complex pair crossing (Hopf), a real
eigenvalue crossing (fold), turns ceasing to exist (edge), upright running (the lowest
row: the component reaches roll 0), or the map's edge (domain: the speed edge or the
grid's edge; the component goes on outside the map, so it is not closed). How fine the
grid is, and why that is enough: docs/steady_turns.md.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax.numpy as jnp
import numpy as np
from contourpy import FillType, contour_generator

from .._core.checks import Mode
from .._parameters.composed import Bicycle
from .._parameters.multibody import Multibody
from .eigen import turn_with_eigenvalues
from .steady import turn_batch

__all__ = [
    "BRANCHES",
    "SIDES",
    "BoundaryCurve",
    "TurnComponent",
    "TurnMap",
    "components_of",
    "map_turns",
    "refine_crossings",
    "speed_intervals",
]

BRANCHES = ("normal", "reversed")  # |steer| < pi/2, and the handlebar turned round
SIDES = (("normal", 1.0), ("normal", -1.0), ("reversed", 1.0), ("reversed", -1.0))  # (branch, sign of steer)
ROLLS = np.radians(np.arange(1.0, 89.5, 1.0))  # the fine map's rolls [rad]: 1, 2, ..., 89 degrees
NOMINAL_SPEEDS = np.exp(np.log(0.8) + 0.018405 * np.arange(237))  # the fine map's nominal speeds [m/s], 0.8-62
MAX_SPEED = 20.0  # the map's domain: turns up to this speed [m/s] (beyond it, an edge of kind "domain")
COARSE = (2, 4)  # the coarse map takes every 2nd roll and every 4th speed of the fine one (2 degrees, 7.6 %)
GROW = (1, 3)  # fine nodes (rolls, speeds) around every stable node evaluated per step of the flood fill
FILL_STEPS = 40  # steps of the flood fill at most
GRAVITY_LENGTH = 9.81  # g L of the nominal speed [m^2/s^2]
CHUNK = 512  # turns per compiled call (every call has this shape: one program per mode)
ILLINOIS = 8  # false-position steps per boundary point after the contour's linear estimate
OUTSIDE = 1.0  # the margin [1/s] given to grid points without a turn (unstable, for the contours)
HOPF_IMAG = 1e-6  # |imaginary part| [1/s] above which the crossing eigenvalue is a complex pair
BOUNDARY = 1e-6  # |margin| [1/s] of a solved boundary point (a stability boundary; larger: turns stop existing)


class TurnMap(NamedTuple):
    """Steady right turns and their eigenvalues on the map's fine grid: `roll` (n,) [rad],
    `nominal_speed` (m,) [m/s], and per side of `SIDES` (the first axis, 4) `steer` [rad],
    `speed` [m/s], `steer_torque` [N m], `eigenvalues` [1/s] (..., 4), `margin` (the
    largest real part [1/s], NaN without a turn or where not `evaluated`), `stable` and
    `evaluated`, each (4, n, m). Evaluated: the coarse grid (`COARSE`) and, by a flood
    fill, every fine node within `GROW` nodes of a stable one."""

    roll: np.ndarray
    nominal_speed: np.ndarray
    steer: np.ndarray
    speed: np.ndarray
    steer_torque: np.ndarray
    eigenvalues: np.ndarray
    margin: np.ndarray
    stable: np.ndarray
    evaluated: np.ndarray


class BoundaryCurve(NamedTuple):
    """A boundary segment of a stable component: `kind` ("hopf": a complex pair crossing,
    "fold": a real eigenvalue crossing, "edge": turns stop existing, "upright": roll 0,
    "domain": the map's edge) and its points' `speed` [m/s], `roll`, `steer` [rad] and
    `steer_torque` [N m], in the order of the boundary; `loop`: the index of the closed loop
    of the component's boundary it belongs to."""

    kind: str
    speed: np.ndarray
    roll: np.ndarray
    steer: np.ndarray
    steer_torque: np.ndarray
    loop: int


class TurnComponent(NamedTuple):
    """A connected component of the stable steady right turns of one branch.

    `branch` ("normal" or "reversed"); `boundary`: its `BoundaryCurve`s, one closed loop
    (holes follow as further loops); `largest_roll` [rad] and `largest_roll_speed` [m/s];
    `tips` (k, 2): the (speed [m/s], roll [rad]) where its Hopf and fold boundaries meet
    lowest (a Bogdanov-Takens point, midway between two boundary points; exact for the
    tongue); `closed`: no segment is the
    map's edge; `tongue`: the component that grows from the upright self-stable band (its
    boundary is the traced weave Hopf and capsize fold curves of `turn_region` where they
    close, the map's otherwise);
    `largest_roll_steer` [rad] the steer at the largest roll and `largest_roll_on` what
    bounds the component there ("hopf", "fold", "tip", or "hopf/domain", "fold/domain"
    where such a curve meets the map's speed edge)."""

    branch: str
    boundary: tuple[BoundaryCurve, ...]
    largest_roll: float
    largest_roll_speed: float
    tips: np.ndarray
    closed: bool
    tongue: bool
    largest_roll_steer: float
    largest_roll_on: str


# --------------------------------------------------------------------------- map coordinates and evaluation


def steer_of(sign: Any, branch: str, roll: Any, log_speed: Any) -> np.ndarray:
    """The steer [rad] at map coordinates (roll [rad], log nominal speed) of one side."""
    e = np.arctan(GRAVITY_LENGTH * np.tan(roll) / np.exp(2.0 * log_speed))
    return sign * (e if branch == "normal" else math.pi - e)


def log_speed_of(sign: Any, branch: str, roll: Any, steer: Any) -> np.ndarray:
    """The inverse of `steer_of`: the map's log nominal speed of a turn at (roll, steer)."""
    e = sign * steer if branch == "normal" else math.pi - sign * steer
    return 0.5 * np.log(GRAVITY_LENGTH * np.tan(roll) / np.tan(np.clip(e, 1e-300, math.pi / 2)))


class _Evaluated(NamedTuple):
    speed: np.ndarray
    steer_torque: np.ndarray
    eigenvalues: np.ndarray
    margin: np.ndarray  # OUTSIDE where no turn


def evaluate(
    caller: str, mb: Multibody | Bicycle, roll: np.ndarray, steer: np.ndarray, mode: Mode, max_speed: float = MAX_SPEED
) -> _Evaluated:
    """Turns and eigenvalues at (roll, steer) [rad] (any shape), in chunks of `CHUNK`
    (padded, so every call compiles to one program). The margin is max(the largest real
    part, (speed - max_speed) / 1 s): continuous, negative exactly on the stable turns
    inside the domain, so the root finders find the domain's speed edge too."""
    shape = np.shape(roll)
    flat = [np.ravel(np.asarray(x, float)) for x in (roll, steer)]
    n = flat[0].size
    size = -(-max(n, 1) // CHUNK) * CHUNK
    rolls, steers = (jnp.asarray(np.concatenate([x, np.full(size - n, v)])) for x, v in zip(flat, (0.1, 0.03)))
    turn, values = turn_batch(caller, turn_with_eigenvalues, mb, rolls, steers, mode=mode, chunk_size=CHUNK)
    values = np.asarray(values)[:n]
    speed = np.asarray(turn.speed)[:n]
    margin = np.maximum(np.max(values.real, axis=-1), speed - max_speed)
    return _Evaluated(
        speed.reshape(shape),
        np.asarray(turn.steer_torque)[:n].reshape(shape),
        values.reshape(*shape, 4),
        np.where(np.isfinite(margin), margin, OUTSIDE).reshape(shape),
    )


def map_turns(caller: str, mb: Multibody | Bicycle, mode: Mode) -> TurnMap:
    """The `TurnMap` of one bicycle: the coarse grid (4 x 45 x 67 turns), then the flood
    fill on the fine grid around the stable nodes until no new stable node appears."""
    log_v = np.log(NOMINAL_SPEEDS)
    roll, u = np.meshgrid(ROLLS, log_v, indexing="ij")
    steer = np.stack([steer_of(sign, branch, roll, u) for branch, sign in SIDES])
    rolls = np.broadcast_to(roll, steer.shape)
    shape = steer.shape
    speed, torque, margin = np.full(shape, np.nan), np.full(shape, np.nan), np.full(shape, np.nan)
    values = np.full((*shape, 4), np.nan + 0j)
    evaluated = np.zeros(shape, bool)
    todo = np.zeros(shape, bool)
    todo[:, :: COARSE[0], :: COARSE[1]] = True
    for _ in range(FILL_STEPS + 1):
        idx = np.nonzero(todo)
        out = evaluate(caller, mb, rolls[idx], steer[idx], mode)
        speed[idx], torque[idx], values[idx] = out.speed, out.steer_torque, out.eigenvalues
        margin[idx] = np.where(np.isfinite(out.speed), out.margin, np.nan)
        evaluated |= todo
        stable = evaluated & (np.nan_to_num(margin, nan=1.0) < 0)
        near = stable.copy()
        for axis, grow in ((1, GROW[0]), (2, GROW[1])):  # the neighbourhood of `GROW` nodes, axis by axis
            grown = near.copy()
            for k in range(1, grow + 1):
                grown |= _shifted(near, k, axis) | _shifted(near, -k, axis)
            near = grown
        todo = near & ~evaluated
        if not np.any(todo):
            break
    return TurnMap(ROLLS, NOMINAL_SPEEDS, steer, speed, torque, values, margin, margin < 0, evaluated)


def _shifted(a: np.ndarray, k: int, axis: int) -> np.ndarray:
    """`a` shifted by k along `axis`, False where it moved in."""
    out = np.zeros_like(a)
    source = [slice(None)] * a.ndim
    target = [slice(None)] * a.ndim
    source[axis], target[axis] = (slice(0, -k), slice(k, None)) if k > 0 else (slice(-k, None), slice(0, k))
    out[tuple(target)] = a[tuple(source)]
    return out


# --------------------------------------------------------------------------- boundary points, exactly


def kind_of(out: _Evaluated, missing: np.ndarray, max_speed: float = MAX_SPEED) -> np.ndarray:
    """What bounds the stable set at solved boundary points: "domain" where the speed
    reached `max_speed`, "hopf" or "fold" by the eigenvalue of the largest real part, or
    "edge" where the bracket's outer end still has no turn and the margin is not near zero
    (turns stop existing just outside)."""
    values = np.nan_to_num(out.eigenvalues, nan=-np.inf)
    top = np.take_along_axis(values, np.argmax(values.real, axis=-1)[..., None], axis=-1)[..., 0]
    kind = np.where(np.abs(top.imag) > HOPF_IMAG, "hopf", "fold")
    kind = np.where(out.speed - max_speed >= top.real, "domain", kind)
    return np.where(missing & ~(np.isfinite(out.speed) & (np.abs(out.margin) < BOUNDARY)), "edge", kind)


def refine_crossings(caller, mb, mode, sides, inside, outside, guess, f_inside, f_outside):
    """Boundary points on segments of map coordinates: `inside` and `outside` (k, 2) the
    ends (roll, log nominal speed) of stable and unstable (or missing) turns, with margins
    `f_inside` < 0 < `f_outside` (`OUTSIDE` where missing), `guess` (k,) the first estimate
    in [0, 1] along them, `sides` (k,) the side indices. Returns (points (k, 2), steer,
    speed, torque, kind): false position with the Illinois modification on the margin,
    `ILLINOIS` steps after the guess."""
    k = len(guess)
    lo, hi = np.zeros(k), np.ones(k)
    f_lo, f_hi = np.asarray(f_inside, float).copy(), np.asarray(f_outside, float).copy()
    t = np.clip(guess, 1e-9, 1 - 1e-9)
    branch = np.array([SIDES[s][0] for s in sides])
    sign = np.array([SIDES[s][1] for s in sides])
    last = np.zeros(k, dtype=int)  # which end moved last: 1 low, 2 high
    missing = np.asarray(f_outside) >= OUTSIDE  # the outer end has no turn (as far as known)

    best = None
    for step in range(ILLINOIS + 1):
        p = inside + t[:, None] * (outside - inside)
        steer = np.where(
            branch == "normal", steer_of(sign, "normal", p[:, 0], p[:, 1]), steer_of(sign, "reversed", p[:, 0], p[:, 1])
        )
        out = evaluate(caller, mb, p[:, 0], steer, mode)
        best = (p, steer, out)
        if step == ILLINOIS:
            break
        f = out.margin
        right = f > 0
        f_lo = np.where(~right, f, np.where(last == 2, 0.5 * f_lo, f_lo))
        f_hi = np.where(right, f, np.where(last == 1, 0.5 * f_hi, f_hi))
        lo, hi = np.where(right, lo, t), np.where(right, t, hi)
        missing = np.where(right, ~np.isfinite(out.speed), missing)
        last = np.where(right, 2, 1)
        denominator = f_hi - f_lo
        t = np.where(denominator != 0, (lo * f_hi - hi * f_lo) / np.where(denominator != 0, denominator, 1.0), t)
        t = np.clip(t, lo, hi)
    p, steer, out = best
    return p, steer, out.speed, out.steer_torque, kind_of(out, missing)


# --------------------------------------------------------------------------- components


def _ring_vertices(ring: np.ndarray, shape: tuple[int, ...]):
    """For each vertex (x, y) of a contour ring in grid indices (x: speed index, y: roll
    index): whether it is a node (on the map's edge), the ends (x, y) of its grid edge,
    and the fraction along it."""
    n_roll, n_v = shape
    x, y = ring[:, 0], ring[:, 1]
    on_x = np.abs(x - np.round(x)) < 1e-9
    on_y = np.abs(y - np.round(y)) < 1e-9
    a = np.stack([np.where(on_x, np.round(x), np.floor(x)), np.where(on_y, np.round(y), np.floor(y))], 1)
    b = a + np.stack([~on_x, ~on_y], 1)
    b = np.minimum(b, [n_v - 1, n_roll - 1])
    frac = np.where(on_x, y - np.floor(y), x - np.floor(x))
    return on_x & on_y, a.astype(int), b.astype(int), frac


def _labels(stable: np.ndarray) -> np.ndarray:
    """Labels (1, 2, ...; 0 unstable) of the components of a boolean grid, connected
    within the `GROW` neighbourhood: a band of stable turns steeper than the grid runs
    from a node to one up to `GROW` nodes aside on the next row."""
    labels = np.zeros(stable.shape, int)
    count = 0
    for start in zip(*np.nonzero(stable)):
        if labels[start]:
            continue
        count += 1
        labels[start] = count
        stack = [start]
        while stack:
            i, j = stack.pop()
            for di in range(-GROW[0], GROW[0] + 1):
                for dj in range(-GROW[1], GROW[1] + 1):
                    a, b = i + di, j + dj
                    if 0 <= a < stable.shape[0] and 0 <= b < stable.shape[1] and stable[a, b] and not labels[a, b]:
                        labels[a, b] = count
                        stack.append((a, b))
    return labels


def components_of(caller: str, mb: Multibody | Bicycle, mode: Mode, grid: TurnMap) -> list[dict]:
    """The contour pieces of the stable set of every side of the map, their boundary
    points solved exactly (one batch for all): dicts of side, label (8-connected: pieces
    that touch at a node corner share one) and loops (speed, roll, steer, torque, kind,
    map coordinates of each point, in order)."""
    log_v = np.log(grid.nominal_speed)
    shape = grid.margin.shape[1:]
    to_map = lambda idx: np.stack([grid.roll[idx[:, 1]], log_v[idx[:, 0]]], 1)  # noqa: E731
    pieces, jobs = [], []
    for s in range(len(SIDES)):
        z = np.where(np.isfinite(grid.margin[s]), grid.margin[s], OUTSIDE)
        if not np.any(z < 0):
            continue
        labels = _labels(z < 0)
        x, y = np.arange(shape[1], dtype=float), np.arange(shape[0], dtype=float)
        filled: Any = contour_generator(x, y, z, fill_type=FillType.OuterOffset).filled(-np.inf, 0.0)
        for points, offset in zip(*filled):
            piece: dict = {"side": s, "loops": []}
            for k in range(len(offset) - 1):
                ring = points[offset[k] : offset[k + 1]][:-1]
                node, a, b, frac = _ring_vertices(ring, shape)
                za, zb = z[a[:, 1], a[:, 0]], z[b[:, 1], b[:, 0]]
                swap = za > 0  # the inside (stable) node first
                inside, outside = np.where(swap[:, None], b, a), np.where(swap[:, None], a, b)
                first = inside[np.argmax(z[inside[:, 1], inside[:, 0]] < 0)]
                piece.setdefault("label", int(labels[first[1], first[0]]))
                guess = np.where(swap, 1 - frac, frac)
                jobs.append((piece, s, node, inside, outside, guess, np.minimum(za, zb), np.maximum(za, zb)))
            pieces.append(piece)
    if not jobs:
        return []
    edge = [~j[2] for j in jobs]
    sides = np.concatenate([np.full(np.sum(e), j[1]) for j, e in zip(jobs, edge)]).astype(int)
    columns = [np.concatenate([f(j, e) for j, e in zip(jobs, edge)]) for f in (
        lambda j, e: to_map(j[3][e]), lambda j, e: to_map(j[4][e]), lambda j, e: j[5][e], lambda j, e: j[6][e],
        lambda j, e: j[7][e],
    )]  # fmt: skip
    refined = refine_crossings(caller, mb, mode, sides, *columns) if len(sides) else None
    cursor = 0
    for (piece, s, node, inside, _, _, _, _), e in zip(jobs, edge):
        n = len(node)
        loop = {"map": np.zeros((n, 2)), "speed": np.zeros(n), "steer": np.zeros(n), "torque": np.zeros(n)}
        loop["kind"] = np.empty(n, dtype=object)
        m = int(np.sum(e))
        if m:
            for key, values in zip(("map", "steer", "speed", "torque", "kind"), refined):  # type: ignore[arg-type]
                loop[key][e] = values[cursor : cursor + m]
            cursor += m
        if np.any(node):
            idx = inside[node]
            loop["map"][node] = to_map(idx)
            for key, field in (("steer", grid.steer), ("speed", grid.speed), ("torque", grid.steer_torque)):
                loop[key][node] = field[s][idx[:, 1], idx[:, 0]]
            loop["kind"][node] = np.where(idx[:, 1] == 0, "upright", "domain")
        loop["roll"] = loop["map"][:, 0]
        piece["loops"].append(loop)
    return pieces


def _curves(loop: dict, index: int) -> list[BoundaryCurve]:
    """A loop split into runs of one kind (from the first change of kind, so a run never
    wraps)."""
    kind = loop["kind"]
    n = len(kind)
    starts = [k for k in range(n) if kind[k] != kind[k - 1]] or [0]
    curves = []
    for i, start in enumerate(starts):
        end = starts[(i + 1) % len(starts)]
        idx = np.arange(start, end if end > start else end + n) % n
        speed, roll, steer, torque = (np.asarray(loop[f], float)[idx] for f in ("speed", "roll", "steer", "torque"))
        curves.append(BoundaryCurve(str(kind[start]), speed, roll, steer, torque, index))
    return curves


def _lowest_tip(loops: list[dict]) -> np.ndarray:
    """(1, 2) (speed, roll) midway between the lowest consecutive Hopf and fold points of
    the loops (where the two boundaries meet: a Bogdanov-Takens point, to a map cell), or
    (0, 2)."""
    best = None
    for loop in loops:
        kind = loop["kind"]
        nxt = np.roll(np.arange(len(kind)), -1)
        switch = ((kind == "hopf") & (kind[nxt] == "fold")) | ((kind == "fold") & (kind[nxt] == "hopf"))
        for k in np.flatnonzero(switch):
            tip = ((loop["speed"][k] + loop["speed"][nxt[k]]) / 2, (loop["roll"][k] + loop["roll"][nxt[k]]) / 2)
            best = tip if best is None or tip[1] < best[1] else best
    return np.zeros((0, 2)) if best is None else np.array([best])


def _peak(loop: dict) -> tuple[float, float, float, str]:
    """(largest roll [rad], its speed [m/s], its steer [rad], what bounds it there) of a
    loop: the highest boundary point, refined by the parabola through it and its
    neighbours in (log nominal speed, roll) where all three lie on one smooth curve (one
    Hopf or fold segment); at the map's speed edge, "hopf/domain" or "fold/domain" after
    the curve that meets it there."""
    roll, u, kind, speed, steer = loop["roll"], loop["map"][:, 1], loop["kind"], loop["speed"], loop["steer"]
    k = int(np.argmax(roll))
    n = len(roll)
    a, c = (k - 1) % n, (k + 1) % n
    if kind[a] == kind[k] == kind[c] and kind[k] in ("hopf", "fold") and len({u[a], u[k], u[c]}) == 3:
        du = u[[a, k, c]] - u[k]
        coefficients = np.polyfit(du, roll[[a, k, c]], 2)
        if coefficients[0] < 0:
            top = -coefficients[1] / (2 * coefficients[0])
            if du.min() <= top <= du.max():
                order = np.argsort(du)
                at = [float(np.interp(top, du[order], x[[a, k, c]][order])) for x in (speed, steer)]
                return float(np.polyval(coefficients, top)), at[0], at[1], str(kind[k])
    on = str(kind[k])
    if on == "domain":
        curve = [str(kind[m]) for m in (a, c) if kind[m] in ("hopf", "fold")]
        on = f"{curve[0]}/domain" if curve else on
    return float(roll[k]), float(speed[k]), float(steer[k]), on


def assemble(pieces: list[dict]) -> list[TurnComponent]:
    """The `TurnComponent`s: the pieces of one side and label joined, largest roll first."""
    groups: dict[tuple[int, int], list[dict]] = {}
    for piece in pieces:
        groups.setdefault((piece["side"], piece["label"]), []).append(piece)
    out = []
    for (side, _), group in groups.items():
        loops = [loop for piece in group for loop in piece["loops"]]
        boundary = tuple(c for i, loop in enumerate(loops) for c in _curves(loop, i))
        roll, speed, steer, on = max((_peak(loop) for loop in loops), key=lambda p: p[0])
        closed = not any(c.kind == "domain" for c in boundary)
        tips = _lowest_tip(loops)
        out.append(TurnComponent(SIDES[side][0], boundary, roll, speed, tips, closed, False, steer, on))
    return sorted(out, key=lambda c: -c.largest_roll)


# --------------------------------------------------------------------------- questions answered from the components


def loops_of(component: TurnComponent) -> list[np.ndarray]:
    """The closed loops of a component's boundary, each (k, 3): speed, roll, steer."""
    loops: dict[int, list[np.ndarray]] = {}
    for c in component.boundary:
        loops.setdefault(c.loop, []).append(np.stack([c.speed, c.roll, c.steer], 1))
    return [np.concatenate(parts) for parts in loops.values()]


def speed_intervals(
    caller: str, mb: Multibody | Bicycle, mode: Mode, components: list[TurnComponent], rolls: np.ndarray
) -> list[list[tuple[int, float, float]]]:
    """For each roll [rad] >= 0 of `rolls`, the (component index, lowest, highest speed
    [m/s]) of the stable turns of every component: the loops' crossings of that roll
    (linear in (roll, steer) between boundary points), each then solved exactly on the
    line of constant roll (false position on the margin in the map's log nominal speed,
    bracketed by a fine map cell either side; all rolls in one batch), paired in their
    order along the line. At roll 0, the speeds of the components' upright edges."""
    rolls = np.atleast_1d(np.asarray(rolls, float))
    cell = float(np.log(NOMINAL_SPEEDS[1] / NOMINAL_SPEEDS[0]))
    found = []  # (roll index, component, side, u estimate)
    loops = [(index, c.branch, loop) for index, c in enumerate(components) for loop in loops_of(c)]
    for q, at_roll in enumerate(rolls):
        for number, branch, loop in loops:
            r, d = loop[:, 1], loop[:, 2]
            r2, d2 = np.roll(r, -1), np.roll(d, -1)
            hit = (r <= at_roll) != (r2 <= at_roll)  # half-open: a point exactly at the roll counts once
            w = (at_roll - r[hit]) / (r2[hit] - r[hit])
            for steer in d[hit] + w * (d2[hit] - d[hit]):
                side = SIDES.index((branch, 1.0 if steer > 0 else -1.0))
                found.append((q, number, side, float(log_speed_of(SIDES[side][1], branch, at_roll, steer))))
    out: list[list[tuple[int, float, float]]] = [[] for _ in rolls]
    for q in map(int, np.flatnonzero(rolls == 0)):
        for number, c in enumerate(components):
            for curve in c.boundary:
                if curve.kind == "upright":
                    out[q].append((number, float(np.min(curve.speed)), float(np.max(curve.speed))))
    if not found:
        return out
    columns = list(zip(*found))
    which: Any = np.array(columns[0], dtype=int)
    index: Any = np.array(columns[1], dtype=int)
    sides: Any = np.array(columns[2], dtype=int)
    u0: Any = np.array(columns[3], dtype=float)
    roll = rolls[which]
    ends = np.stack([u0 - cell, u0, u0 + cell], 1)
    steers = np.stack([_steer_at(sides, roll, ends[:, k]) for k in range(3)], 1)
    at = evaluate(caller, mb, np.repeat(roll[:, None], 3, 1), steers, mode)
    margin = at.margin
    bracketed = (margin[:, 0] < 0) != (margin[:, 2] < 0)
    first_inside = margin[:, 0] < 0

    def pick(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.where(first_inside, a, b)

    inside = np.stack([roll, pick(ends[:, 0], ends[:, 2])], 1)
    outside = np.stack([roll, pick(ends[:, 2], ends[:, 0])], 1)
    f_in, f_out = pick(margin[:, 0], margin[:, 2]), pick(margin[:, 2], margin[:, 0])
    guess = f_in / np.where(f_in != f_out, f_in - f_out, 1.0)
    _, _, speed, _, _ = refine_crossings(caller, mb, mode, sides, inside, outside, guess, f_in, f_out)
    speed = np.where(bracketed, speed, at.speed[:, 1])  # two crossings within a cell: the estimate's turn
    for q in np.unique(which):
        for c in np.unique(index[which == q]):
            mine = np.flatnonzero((which == q) & (index == c))
            order = mine[np.argsort(u0[mine])]
            for a, b in zip(order[0::2], order[1::2]):
                lo, hi = sorted((float(speed[a]), float(speed[b])))
                out[q].append((int(c), lo, hi))
    return out


def _steer_at(sides: np.ndarray, roll: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The steer at map coordinates of each point's side."""
    branch = np.array([SIDES[s][0] for s in sides])
    sign = np.array([SIDES[s][1] for s in sides])
    return np.where(branch == "normal", steer_of(sign, "normal", roll, u), steer_of(sign, "reversed", roll, u))
