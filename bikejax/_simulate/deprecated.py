"""`simulate`'s keywords of 0.1 (`dt`, positional or not, `rtol`, `atol`, `method`, `dt0`,
`max_steps`, `save_every`, `unroll`): they still work, with a `DeprecationWarning` that
writes the solver object to pass instead, until 0.3.0."""

from __future__ import annotations

from typing import Any

from .._core.deprecations import Deprecation, warn_deprecated
from .solvers import DOP853, RK4, Solver, Tsit5

__all__ = ["OLD_KEYWORDS", "REMOVED_IN", "SINCE", "solver_from_keywords"]

SINCE, REMOVED_IN = "2026-12-17, 0.2.0", "0.3.0"
OLD_KEYWORDS = ("dt", "rtol", "atol", "method", "dt0", "max_steps", "save_every", "unroll")
_ADAPTIVE = {"dop853": DOP853, "tsit5": Tsit5}
_FIELDS = {RK4: ("dt", "save_every", "unroll", "max_steps"), DOP853: ("rtol", "atol", "dt0", "max_steps")}


def _call(cls: type, fields: dict[str, Any]) -> str:
    return f"bikejax.{cls.__name__}(" + ", ".join(f"{k}={v!r}" for k, v in fields.items()) + ")"


def solver_from_keywords(caller: str, solver: Solver | None, positional: tuple, keywords: dict[str, Any]) -> Any:
    """The solver that the old keywords (and a positional `dt`) describe, with the
    deprecation warning; `solver` unchanged when there are none."""
    unknown = [k for k in keywords if k not in OLD_KEYWORDS]
    if unknown:
        raise TypeError(f"{caller}() got an unexpected keyword argument {unknown[0]!r}")
    if len(positional) > 1:
        raise TypeError(f"{caller}() takes 3 positional arguments (mb, speed, t_final), got {3 + len(positional)}")
    if positional:
        if "dt" in keywords:
            raise TypeError(f"{caller}() got multiple values for argument 'dt'")
        keywords = {"dt": positional[0], **keywords}
    if not keywords:
        return solver
    if solver is not None:
        raise ValueError(f"{caller}: pass either solver= or the deprecated keywords {', '.join(keywords)}, not both")
    cls: type[Solver]
    if keywords.get("dt") is not None:
        cls = RK4
        fields = {k: keywords[k] for k in _FIELDS[RK4] if keywords.get(k) is not None}
    else:
        method = keywords.get("method", "dop853")
        if method not in _ADAPTIVE:
            raise ValueError(f"{caller}: method must be 'tsit5' or 'dop853', got {method!r}")
        if keywords.get("save_every", 1) != 1:
            raise ValueError(f"{caller}: save_every is for fixed steps (dt=); adaptive runs save at saveat")
        cls = _ADAPTIVE[method]
        fields = {k: keywords[k] for k in _FIELDS[DOP853] if keywords.get(k) is not None}
    old = ", ".join(f"{k}=" for k in keywords) + (" (dt positional)" if positional else "")
    new = f"write solver={_call(cls, fields)} instead"
    warn_deprecated(Deprecation(f"{caller}'s keywords {old}", new, SINCE, REMOVED_IN), stacklevel=4)
    return cls(**fields)
