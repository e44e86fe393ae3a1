"""Independent calls on a Dask cluster (a LocalCluster of processes, or an existing scheduler), and the theory's
angles as such calls (``tunnel-sim theory --workers N | --scheduler ADDR``)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from tunnel_sim.fleet.runner import FleetOptions, FleetCluster, describe_error
from tunnel_sim.fleet.spec import FleetError

__all__ = ["map_on_cluster", "theory_at_angle", "merge_theory"]


def map_on_cluster(fn: Callable[..., Any], calls: Sequence[tuple[Any, ...]], workers: int | None = None,
                   scheduler: str | None = None,
                   log: Callable[[str], None] = lambda m: print(m, file=sys.stderr, flush=True)) -> list[Any]:
    """``[fn(*args) for args in calls]``, each call a task on the cluster; the values in the order of ``calls``.

    Raises
    ------
    FleetError
        The scheduler cannot be reached, or a call failed (its one-line error, the call's index).
    """
    cluster = FleetCluster(FleetOptions(out_dir=Path("."), workers=workers, scheduler=scheduler))
    try:
        futures = [cluster.client.submit(fn, *args, pure=False) for args in calls]
        log(f"cluster: {len(futures)} task(s) on {cluster.slots()} worker thread(s)")
        out = []
        for i, f in enumerate(futures):
            try:
                out.append(f.result())
            except Exception as exc:
                raise FleetError(f"task {i} ({fn.__name__}{calls[i]!r}) failed: {describe_error(exc)}") from None
        return out
    except KeyboardInterrupt:
        try:
            cluster.client.cancel(futures, force=True)
        except Exception:
            pass
        raise
    finally:
        cluster.close()


def theory_at_angle(config: Any, alpha_deg: float, speeds_mps: Sequence[float], flutter_model: str,
                    lco_model: str, inplane_bc: str | None, duration_s: float, point_m: Sequence[float] | None,
                    point_label: str, sweep_model: str | None = None) -> dict[str, Any]:
    """The theory data set of one angle (:func:`tunnel_sim.aeroelastic.solvers.theory.theory_dataset`);
    ``config`` a :class:`~tunnel_sim.config.SimConfig` (picklable: a remote worker needs no file) or a path."""
    from tunnel_sim.aero.rom_cache import rom_source_from_environment
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.theory import theory_dataset
    from tunnel_sim.config_toml import load_config

    from tunnel_sim.config import SimConfig

    cfg = config if isinstance(config, SimConfig) else load_config(config)
    setup = build_setup(cfg, rom_source=rom_source_from_environment())
    return theory_dataset(setup, [alpha_deg], speeds_mps, flutter_model, lco_model, inplane_bc, duration_s,
                          point_m=point_m, point_label=point_label, sweep_model=sweep_model)


def merge_theory(parts: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The theory data sets of single angles as one, in the order of one data set over every angle: the flutter
    records by in-plane condition, then angle; the LCO records (and the root sweeps) by angle, then speed."""
    merged = dict(parts[0])
    bcs = list(dict.fromkeys(r["inplane_bc"] for r in parts[0]["flutter"]))
    merged["flutter"] = [r for bc in bcs for p in parts for r in p["flutter"] if r["inplane_bc"] == bc]
    merged["lco"] = [r for p in parts for r in p["lco"]]
    if "root_sweeps" in parts[0]:  # per angle, in angle order
        merged["root_sweeps"] = [r for p in parts for r in p["root_sweeps"]]
    return merged
