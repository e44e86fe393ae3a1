"""A fleet's report: figures (matplotlib, Agg) and a Markdown page, from ``fleet.json`` only.

:func:`write_fleet_report` writes into ``out``: ``fleet.md``, ``fleet_analysis.json`` (the statistics of
:mod:`analysis.fleet.statistics`, strict JSON) and the figures: the onset speed over the seeds per angle and
configuration with the model's flutter speed beside it (``onset_alpha<A>.png``), each result against each
``--vary`` key (``sensitivity_<key>.png``), and, where predictions with intervals exist, the intervals against
the model's flutter speed (``coverage.png``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

from matplotlib.figure import Figure  # noqa: E402

from analysis.fleet.document import FleetData, load_fleet  # noqa: E402
from analysis.fleet.statistics import summarise  # noqa: E402
from daq.wire import strict_json  # noqa: E402

__all__ = ["write_fleet_report", "analyse_fleet"]

_LABELS = {"onset_speed_mps": "measured onset speed, m/s", "onset_frequency_hz": "measured onset frequency, Hz",
           "model_flutter_speed_mps": "model flutter speed, m/s"}


def _fmt(x: Any, spec: str = ".2f") -> str:
    return "-" if x is None else (format(x, spec) if isinstance(x, float) else str(x))


def _config_label(overrides: dict[str, Any]) -> str:
    return ", ".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in overrides.items()) or "base"


def _onset_figure(dists: list[dict[str, Any]], alpha: float) -> Figure:
    at = [d for d in dists if d["alpha_deg"] == alpha]
    fig = Figure(figsize=(max(5.0, 1.2 * len(at) + 2), 4.0))
    ax = fig.add_subplot()
    for i, d in enumerate(at):
        speeds = [v for v in d["values"]["onset_speed_mps"] if v is not None]
        jitter = [i + 0.08 * ((k % 5) - 2) for k in range(len(speeds))]
        ax.plot(jitter, speeds, "o", color="C0", alpha=0.7, label="measured onset (one seed)" if i == 0 else None)
        model = [v for v in d["values"]["model_flutter_speed_mps"] if v is not None]
        if model:
            ax.plot([i - 0.3, i + 0.3], [model[0], model[0]], "--", color="C3",
                    label="model flutter speed" if i == 0 else None)
    ax.set_xticks(range(len(at)), [_config_label(d["overrides"]) for d in at], rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("speed, m/s")
    ax.set_title(f"flutter onset over the seeds, alpha = {alpha:g} deg")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def _sensitivity_figure(sens: list[dict[str, Any]], key: str) -> Figure | None:
    entries = [s for s in sens if s["key"] == key and s["quantity"] in ("onset_speed_mps", "model_flutter_speed_mps")]
    numeric = all(isinstance(b["value"], (int, float)) and not isinstance(b["value"], bool)
                  for s in entries for b in s["by_value"])
    if not entries:
        return None
    fig = Figure(figsize=(6.0, 4.0))
    ax = fig.add_subplot()
    for s in entries:
        pts = [(b["value"], b["mean"], b["sd"] or 0.0) for b in s["by_value"] if b["mean"] is not None]
        if not pts:
            continue
        xs = [p[0] if numeric else i for i, p in enumerate(pts)]
        style = "o-" if s["quantity"] == "onset_speed_mps" else "s--"
        ax.errorbar(xs, [p[1] for p in pts], yerr=[p[2] for p in pts], fmt=style, capsize=3,
                    label=f"{_LABELS[s['quantity']]}, alpha {s['alpha_deg']:g} deg")
        if not numeric:
            ax.set_xticks(range(len(pts)), [str(p[0]) for p in pts])
    ax.set_xlabel(key)
    ax.set_ylabel("speed, m/s (mean +/- sd over seeds)")
    ax.set_title(f"sensitivity to {key}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return fig


def _coverage_figure(data: FleetData) -> Figure | None:
    rows = [(r, p) for r in data.rows for p in r.predictions
            if p.interval_90_mps is not None and r.model_flutter_speed_mps is not None]
    if not rows:
        return None
    methods = sorted({p.method for _, p in rows})
    fig = Figure(figsize=(7.0, 1.0 + 1.8 * len(methods)))
    for k, method in enumerate(methods):
        ax = fig.add_subplot(len(methods), 1, k + 1)
        mine = [(r, p) for r, p in rows if p.method == method]
        for i, (r, p) in enumerate(mine):
            lo, hi = p.interval_90_mps
            hit = lo <= r.model_flutter_speed_mps <= hi
            ax.plot([i, i], [lo, hi], "-", color="C2" if hit else "C3", lw=2)
            ax.plot(i, r.model_flutter_speed_mps, "k_", ms=8)
        ax.set_ylabel("m/s")
        ax.set_title(f"{method}: 90 % intervals (green: hold the model's flutter speed, black)", fontsize=8)
    fig.tight_layout()
    return fig


def analyse_fleet(path: str | Path) -> tuple[FleetData, dict[str, Any]]:
    """Read ``fleet.json`` (or its folder) and compute its statistics: ``(data, summary)``."""
    data = load_fleet(path)
    return data, summarise(data.rows, data.vary_keys)


def _save(fig: Figure, path: Path) -> str:
    fig.savefig(path, dpi=110)
    return path.name


def write_fleet_report(path: str | Path, out: str | Path) -> Path:
    """Write the fleet's report into ``out`` (see the module docstring); returns the Markdown page's path."""
    data, summary = analyse_fleet(path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "fleet_analysis.json").write_text(strict_json.dumps(summary, indent=1), encoding="utf-8")
    figures = []
    for alpha in sorted({d["alpha_deg"] for d in summary["distributions"]}):
        figures.append(_save(_onset_figure(summary["distributions"], alpha), out / f"onset_alpha{alpha:g}.png"))
    for key in data.vary_keys:
        fig = _sensitivity_figure(summary["sensitivity"], key)
        if fig is not None:
            figures.append(_save(fig, out / f"sensitivity_{re.sub(r'[^A-Za-z0-9_.-]', '_', key)}.png"))
    fig = _coverage_figure(data)
    if fig is not None:
        figures.append(_save(fig, out / "coverage.png"))
    lines = [f"# Fleet report: {data.source}", "",
             f"{data.n_members} member(s), {data.model} aerodynamics: "
             + ", ".join(f"{n} {s}" for s, n in sorted(data.statuses.items())) + ".", ""]
    if data.failed:
        lines += ["Failed members:", ""] + [f"- `{name}`: {reason}" for name, reason in data.failed] + [""]
    lines += ["## Distributions over the seeds", "",
              "| configuration | alpha, deg | seeds | onset mean, m/s | sd | min | max | no onset | "
              "onset f mean, Hz | sd | model flutter, m/s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in summary["distributions"]:
        u, f, m = d["onset_speed_mps"], d["onset_frequency_hz"], d["model_flutter_speed_mps"]
        lines.append(f"| {_config_label(d['overrides'])} | {d['alpha_deg']:g} | {len(d['seeds'])} | {_fmt(u['mean'])} | "
                     f"{_fmt(u['sd'])} | {_fmt(u['min'])} | {_fmt(u['max'])} | {u['n_missing']} | {_fmt(f['mean'])} | "
                     f"{_fmt(f['sd'])} | {_fmt(m['mean'], '.3f')} |")
    if data.vary_keys:
        lines += ["", "## Sensitivity to each --vary key", "",
                  "Mean over the seeds (and the other keys) at each value; slope by least squares over every member.",
                  "", "| key | alpha, deg | result | means by value | range | slope | slope se |",
                  "|---|---|---|---|---|---|---|"]
        for s in summary["sensitivity"]:
            means = ", ".join(f"{b['value']}: {_fmt(b['mean'])}" for b in s["by_value"])
            lines.append(f"| {s['key']} | {s['alpha_deg']:g} | {s['quantity']} | {means} | {_fmt(s['range'])} | "
                         f"{_fmt(s['slope'], '.4g')} | {_fmt(s['slope_se'], '.3g')} |")
    lines += ["", "## Coverage of the model's flutter speed by the predicted 90 % intervals", ""]
    if summary["coverage"]:
        lines += ["| method | intervals | hold it | fraction | 90 % interval of the fraction | mean half-width, m/s |",
                  "|---|---|---|---|---|---|"]
        for c in summary["coverage"]:
            lo_hi = c["fraction_interval_90"]
            lines.append(f"| {c['method']} | {c['n']} | {c['covered']} | {c['fraction']:.2f} | "
                         f"{lo_hi[0]:.2f}-{lo_hi[1]:.2f} | {c['mean_half_width_mps']:.2f} |")
    else:
        lines.append("No member carries a predicted flutter speed with an interval (and the model's speed): "
                     "nothing to cover.")
    lines += ["", "## Figures", ""] + [f"![{name}]({name})" for name in figures] + [""]
    page = out / "fleet.md"
    page.write_text("\n".join(lines), encoding="utf-8")
    return page
