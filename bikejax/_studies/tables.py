"""Study results as CSV and JSON tables."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from .influence import Elasticities, InfluenceIndex
from .measured import MeasuredSpeeds
from .recovery import Recovery
from .sweep import Sweep


def _plain(value: Any) -> Any:
    """JSON-safe value: NaN and infinities become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_csv(result: Sweep | InfluenceIndex | Elasticities | Recovery | MeasuredSpeeds, path: str | Path) -> None:
    """Write `result.rows()` as CSV (one row per variant, parameter or speed; NaN as "nan")."""
    records = result.rows()
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(records[0]))
        writer.writeheader()
        writer.writerows(records)


def write_json(result: Sweep | InfluenceIndex | Elasticities | Recovery, path: str | Path) -> None:
    """Write `result.rows()` as JSON (NaN as null); an InfluenceIndex also writes its
    curves: {"kappa": [...], "curves": {name: {"weave": [...], "capsize": [...]}}}."""
    payload: dict[str, Any] = {"rows": [{k: _plain(v) for k, v in r.items()} for r in result.rows()]}
    if isinstance(result, InfluenceIndex):
        payload["kappa"] = result.kappa.tolist()
        payload["curves"] = {
            n: {key: [_plain(float(x)) for x in getattr(result, key)[h]] for key in ("weave", "capsize")}
            for h, n in enumerate(result.names)
        }
    Path(path).write_text(json.dumps(payload, indent=1))
