"""Deprecated names and keywords: each dated, with the version that removes it and what
to write instead (in the style of optax's `_deprecations`).

A deprecation lives one minor version: deprecated in 0.2.0, removed in 0.3.0.
"""

from __future__ import annotations

import warnings
from typing import NamedTuple

__all__ = ["Deprecation", "warn_deprecated"]


class Deprecation(NamedTuple):
    """What is deprecated (`old`), what to write instead (`new`), when (`since`, an ISO
    date and the version, e.g. "2026-12-17, 0.2.0") and the version that removes it."""

    old: str
    new: str
    since: str
    removed_in: str

    @property
    def message(self) -> str:
        return f"{self.old} is deprecated since {self.since} and will be removed in {self.removed_in}: {self.new}"


def warn_deprecated(deprecation: Deprecation, *, stacklevel: int = 3) -> None:
    """Warn with `DeprecationWarning` (pointing at the caller's caller by default)."""
    warnings.warn(deprecation.message, DeprecationWarning, stacklevel=stacklevel)
