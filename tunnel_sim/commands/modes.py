"""``tunnel-sim modes``: natural frequencies and mode shapes of the plate."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tunnel_sim.commands._common import add_config_argument, config_from_args, print_json

__all__ = ["add_parser", "run", "PAPER_TABLE3_HZ", "load_model"]

PAPER_TABLE3_HZ = (7.54, 30.00, 34.58, 71.35, 86.18, 109.39, 136.26, 148.23, 156.82, 186.56)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("modes", help="natural frequencies (and mode-shape plots) of the plate")
    add_config_argument(p)
    p.add_argument("--json", action="store_true", help='print {"frequencies_hz": [...], "mesh": {...}} as JSON')
    p.add_argument("--plot", metavar="DIR", default=None, help="save PNG plots of the mode shapes in DIR")
    p.add_argument("--no-cache", action="store_true", help="build the model even if a cached one exists")
    p.set_defaults(func=run)


def _progress_printer(stream=None):
    """A build-progress callback printing ``stage ... percent`` lines on ``stream`` (default stderr)."""

    def report(stage: str, fraction: float) -> None:
        out = stream if stream is not None else sys.stderr
        print(f"  structure: {stage:<32s} {100 * fraction:5.1f} %", file=out, flush=True)

    return report


def load_model(cfg, no_cache: bool = False):
    """The structural model of ``cfg`` (cached unless ``no_cache``), with progress on stderr."""
    from tunnel_sim.structure import build_structural_model, load_structural_model

    if no_cache:
        return build_structural_model(cfg, progress=_progress_printer())
    return load_structural_model(cfg, progress=_progress_printer())


def _plot_modes(model, out_dir: str | Path) -> list[Path]:
    """Save one PNG per mode (filled contours of phi over the planform); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri
    import numpy as np

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tri = mtri.Triangulation(model.mesh_points_m[:, 0], model.mesh_points_m[:, 1], model.mesh_triangles)
    x0, x1 = model.planform.clamp_x_m
    paths = []
    for o in range(model.n_modes):
        fig, ax = plt.subplots(figsize=(5, 4.5))
        w = model.vertex_w[:, o]
        cs = ax.tricontourf(tri, w / abs(w).max(), levels=np.linspace(-1.0, 1.0, 21), cmap="RdBu_r")
        ax.tricontour(tri, w, levels=[0.0], colors="k", linewidths=0.8)
        ax.plot([x0, x1], [0, 0], color="k", linewidth=4, solid_capstyle="butt", label="clamp")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, streamwise)")
        ax.set_ylabel("y (m, spanwise)")
        ax.set_title(f"mode {o + 1}: {model.frequencies_hz[o]:.2f} Hz (nodal line black)")
        fig.colorbar(cs, ax=ax, label="phi / max|phi|")
        path = out / f"mode_{o + 1:02d}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    return paths


def run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    model = load_model(cfg, args.no_cache)
    freqs = model.frequencies_hz
    if args.plot:
        paths = _plot_modes(model, args.plot)
        print(f"saved {len(paths)} mode plots in {args.plot}", file=sys.stderr)
    if args.json:
        print_json({"frequencies_hz": freqs, "mesh": model.mesh_info})
        return 0
    info = model.mesh_info
    print(
        f"plate modes: {info['element']} elements, {info['n_triangles']} triangles, {info['n_dofs']} DOFs "
        f"(divisions {info['divisions']}, clamp refinement {info['clamp_refinement_levels']})"
    )
    print(f"{'mode':>4}  {'f (Hz)':>9}  {'paper T3':>9}  {'diff %':>7}")
    for o, f in enumerate(freqs):
        if o < len(PAPER_TABLE3_HZ):
            ref = PAPER_TABLE3_HZ[o]
            print(f"{o + 1:>4}  {f:9.3f}  {ref:9.2f}  {100 * (f / ref - 1):+7.2f}")
        else:
            print(f"{o + 1:>4}  {f:9.3f}")
    return 0
