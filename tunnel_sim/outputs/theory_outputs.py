"""The theory data set's files: ``theory.json`` and the two plots (flutter boundary, LCO map).

Written by ``tunnel-sim theory`` and by the campaign (:mod:`tunnel_sim.campaign.runner`).
"""

from __future__ import annotations

from pathlib import Path

from daq.wire import strict_json

__all__ = ["PAPER_FLUTTER", "write_theory_outputs"]

PAPER_FLUTTER = {"zero in-plane": ([0, 2, 4], [42.8, 46.0, 44.1]), "full in-plane": ([0, 2, 4], [42.8, 58.5, 110.0])}
"""The paper's theoretical flutter speeds versus angle (Section 4.1), for the overlay."""


def write_theory_outputs(data: dict, out: str | Path) -> list[Path]:
    """Write ``theory.json``, ``flutter_vs_alpha.png`` and ``lco_vs_speed.png`` into ``out``."""
    from tunnel_sim.outputs.plots import plot_flutter_vs_alpha, plot_lco_map

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "theory.json", out / "flutter_vs_alpha.png", out / "lco_vs_speed.png"]
    paths[0].write_text(strict_json.dumps(data, indent=1), encoding="utf-8")
    flutter, lco = data["flutter"], data["lco"]
    alphas = sorted({r["alpha_deg"] for r in flutter})
    curves = {}
    for bc in ("zero", "full"):
        rows = sorted((r for r in flutter if r["inplane_bc"] == bc), key=lambda r: r["alpha_deg"])
        curves[f"theory, {bc} in-plane"] = ([r["flutter_speed_mps"] for r in rows], [r["flutter_frequency_hz"] for r in rows])
    plot_flutter_vs_alpha(alphas, curves, paths[1], PAPER_FLUTTER)
    speeds = sorted({r["speed_mps"] for r in lco})
    by_alpha = {}
    for a in sorted({r["alpha_deg"] for r in lco}):
        rows = sorted((r for r in lco if r["alpha_deg"] == a), key=lambda r: r["speed_mps"])
        by_alpha[a] = ([r["amplitude_over_h"] for r in rows], [r["frequency_hz"] for r in rows])
    plot_lco_map(speeds, by_alpha, paths[2])
    return paths
