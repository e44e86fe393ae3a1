"""A fleet's statistics from its result rows (pure: records in, plain dicts out).

- :func:`distributions`: per configuration (the ``--vary`` values) and angle, each result over the seeds: count,
  mean, sample standard deviation, median, extremes, and how many seeds found no value;
- :func:`sensitivity`: per ``--vary`` key and angle, each result's mean and spread at every value of the key
  (pooled over the seeds and the other keys), and, for numeric values, the least-squares slope d(result)/d(value)
  with its standard error;
- :func:`coverage`: per prediction method, the fraction of 90 % intervals that hold the model's flutter speed
  for the member's configuration, with a 90 % Wilson interval on that fraction.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from analysis.fleet.document import ResultRow

__all__ = ["QUANTITIES", "distributions", "sensitivity", "coverage", "summarise", "wilson_interval"]

QUANTITIES = ("onset_speed_mps", "onset_frequency_hz", "model_flutter_speed_mps")
"""The results whose distributions and sensitivities are computed."""


def _stats(values: Sequence[float | None]) -> dict[str, Any]:
    x = np.array([v for v in values if v is not None], dtype=float)
    out: dict[str, Any] = {"n": int(x.size), "n_missing": int(len(values) - x.size)}
    if x.size:
        out.update(mean=float(np.mean(x)), median=float(np.median(x)), min=float(np.min(x)), max=float(np.max(x)),
                   sd=float(np.std(x, ddof=1)) if x.size > 1 else None)
    else:
        out.update(mean=None, median=None, min=None, max=None, sd=None)
    return out


def _config_key(row: ResultRow, keys: Sequence[str]) -> tuple:
    return tuple(row.overrides.get(k) for k in keys)


def distributions(rows: Sequence[ResultRow], vary_keys: Sequence[str],
                  quantities: Sequence[str] = QUANTITIES) -> list[dict[str, Any]]:
    """Per configuration and angle: ``{"overrides", "alpha_deg", "seeds", <quantity>: stats, "values": {...}}``."""
    groups: dict[tuple, list[ResultRow]] = {}
    for r in rows:
        groups.setdefault((_config_key(r, vary_keys), r.alpha_deg), []).append(r)
    out = []
    for (config, alpha), members in sorted(groups.items(), key=lambda kv: (repr(kv[0][0]), kv[0][1])):
        members = sorted(members, key=lambda r: r.seed)
        entry: dict[str, Any] = {"overrides": dict(zip(vary_keys, config)), "alpha_deg": alpha,
                                 "seeds": [r.seed for r in members]}
        for q in quantities:
            entry[q] = _stats([getattr(r, q) for r in members])
        entry["values"] = {q: [getattr(r, q) for r in members] for q in quantities}
        out.append(entry)
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _slope(x: np.ndarray, y: np.ndarray) -> tuple[float | None, float | None]:
    """Least-squares slope of y on x and its standard error (None when undetermined)."""
    if x.size < 2 or np.ptp(x) == 0:
        return None, None
    xm, ym = x.mean(), y.mean()
    sxx = float(np.sum((x - xm) ** 2))
    b = float(np.sum((x - xm) * (y - ym)) / sxx)
    if x.size < 3:
        return b, None
    resid = y - (ym + b * (x - xm))
    return b, float(math.sqrt(float(np.sum(resid ** 2)) / (x.size - 2) / sxx))


def sensitivity(rows: Sequence[ResultRow], vary_keys: Sequence[str],
                quantities: Sequence[str] = QUANTITIES) -> list[dict[str, Any]]:
    """Per key, angle and quantity: ``{"key", "alpha_deg", "quantity", "by_value": [{"value", stats}],
    "slope", "slope_se", "range"}``; ``range`` is the largest minus the smallest mean over the values."""
    out = []
    alphas = sorted({r.alpha_deg for r in rows})
    for key in vary_keys:
        values = sorted({repr(r.overrides.get(key)): r.overrides.get(key) for r in rows}.values(),
                        key=lambda v: (not _is_number(v), v if _is_number(v) else repr(v)))
        for alpha in alphas:
            at = [r for r in rows if r.alpha_deg == alpha]
            for q in quantities:
                by_value = []
                for v in values:
                    st = _stats([getattr(r, q) for r in at if r.overrides.get(key) == v])
                    by_value.append({"value": v, **st})
                means = [b["mean"] for b in by_value if b["mean"] is not None]
                pairs = [(r.overrides.get(key), getattr(r, q)) for r in at
                         if _is_number(r.overrides.get(key)) and getattr(r, q) is not None]
                slope, se = _slope(np.array([p[0] for p in pairs], float), np.array([p[1] for p in pairs], float))
                out.append({"key": key, "alpha_deg": alpha, "quantity": q, "by_value": by_value, "slope": slope,
                            "slope_se": se, "range": (max(means) - min(means)) if len(means) > 1 else None})
    return out


def wilson_interval(k: int, n: int, z: float = 1.6448536269514722) -> tuple[float, float] | None:
    """Wilson score interval of a binomial proportion k/n (default 90 %: z of the 95th percentile)."""
    if n <= 0:
        return None
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def coverage(rows: Sequence[ResultRow]) -> list[dict[str, Any]]:
    """Per prediction method (and over all angles): how often the 90 % interval holds the model's flutter speed.

    Only rows with both an interval and the model's flutter speed count. Returns ``[{"method", "n", "covered",
    "fraction", "fraction_interval_90", "mean_half_width_mps", "by_alpha": {alpha: {"n", "covered"}}}]``.
    """
    per: dict[str, dict[str, Any]] = {}
    for r in rows:
        if r.model_flutter_speed_mps is None:
            continue
        for p in r.predictions:
            if p.interval_90_mps is None:
                continue
            lo, hi = p.interval_90_mps
            hit = lo <= r.model_flutter_speed_mps <= hi
            e = per.setdefault(p.method, {"method": p.method, "n": 0, "covered": 0, "half_widths": [],
                                          "by_alpha": {}})
            e["n"] += 1
            e["covered"] += int(hit)
            e["half_widths"].append((hi - lo) / 2)
            a = e["by_alpha"].setdefault(repr(r.alpha_deg), {"n": 0, "covered": 0})
            a["n"] += 1
            a["covered"] += int(hit)
    out = []
    for method in sorted(per):
        e = per[method]
        out.append({"method": method, "n": e["n"], "covered": e["covered"], "fraction": e["covered"] / e["n"],
                    "fraction_interval_90": wilson_interval(e["covered"], e["n"]),
                    "mean_half_width_mps": float(np.mean(e["half_widths"])), "by_alpha": e["by_alpha"]})
    return out


def summarise(rows: Sequence[ResultRow], vary_keys: Sequence[str]) -> dict[str, Any]:
    """The three analyses in one JSON-ready document."""
    return {"distributions": distributions(rows, vary_keys), "sensitivity": sensitivity(rows, vary_keys),
            "coverage": coverage(rows)}
