"""How far to trust the flutter prediction: N seeds per case, the paper's plan and the clearance plan, on the fleet.

Cases (issue 29): alpha 0 and 2 deg at modal damping 0.04; modal damping 0.02 and 0.08 at 0 deg. Each case is
flown with ``--seeds`` seeds twice: once with the paper's plan (10 to 52 m/s in 2 m/s steps, 30 s dwells; the
predictions then come from :func:`analysis.prediction.predict_from_recording` on each member's recording, every
dwell below the onset the methods detect) and once with the clearance plan (its own final predictions, from the
member's ``clearance.json``). The truth is the model's own flutter speed U_f of each member's configuration and
angle, which the fleet computes beside the members (``model_flutter_speed_mps`` in ``fleet.json``, the same
function as ``tunnel-sim flutter --json`` with the same aerodynamics) and which the plans never see.

The members run on the Dask fleet (``tunnel-sim fleet``, issue 30): per plan and angle one fleet, ``--seeds 1:N``
x ``--vary structure.modal_damping=...``, on a LocalCluster of ``--workers`` processes (or ``--scheduler``, a
cluster's address), each member on its own Zenoh endpoint in its own process group. A second run with more seeds
(``--resume``) flies only the new members; ``--repredict`` computes the paper plan's predictions again from the
kept recordings (after a change to the prediction code) without flying anything.

Per case, plan and method it prints: how many seeds gave a flutter speed, the bias and RMS error relative to U_f
(%), the mean half-width of the 90 % interval (% of U_f, over the seeds where both ends are finite), its coverage
(fraction of the seeds whose interval holds U_f; a seed without a finite interval -- no crossing seen, or an
interval unbounded above -- counts as a miss), the fraction of seeds with a finite interval (``fin``) and the
coverage among those (``c|fin``: is a finite interval honest?), the coverage of the one-sided 90 % lower bound (fraction with the bound at or below U_f), the overshoots (dwells flown at or above U_f,
summed over the seeds) and the simulated minutes per angle (mean).

ROM node by default (``--model rom``): the reduced-order aerodynamics, about 10x faster than the full lattice;
U_f is then the ROM's own.

Usage::

    nice python benchmarks/bench_flutter_prediction.py --seeds 20 --workers 2 --out /tmp/bench_flutter
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

CASES = {
    "a0_z0.04": (0.0, 0.04),
    "a2_z0.04": (2.0, 0.04),
    "a0_z0.02": (0.0, 0.02),
    "a0_z0.08": (0.0, 0.08),
}
"""Case name -> (angle of attack, deg; modal damping ratio)."""

PLANS = ("paper", "clearance")
METHODS = ("zimmerman_weissenburger", "damping_extrapolation", "arma_jury", "noiray_envelope")
DAMPING_KEY = "structure.modal_damping"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def fleets_of(cases: list[str]) -> dict[float, list[float]]:
    """The fleets to fly per plan: angle of attack (deg) -> the modal dampings of its cases."""
    out: dict[float, list[float]] = {}
    for c in cases:
        alpha, zeta = CASES[c]
        out.setdefault(alpha, []).append(zeta)
    return out


def case_of(alpha_deg: float, zeta: float) -> str | None:
    return next((c for c, (a, z) in CASES.items() if abs(a - alpha_deg) < 1e-9 and abs(z - zeta) < 1e-12), None)


def fly_fleet(out: Path, plan: str, alpha_deg: float, zetas: list[float], seeds: str, model: str,
              workers: int | None, scheduler: str | None, clearance_config: str | None) -> tuple[Path, int, float]:
    """``tunnel-sim fleet`` of one plan at one angle (``--resume``): its folder, exit code and wall time, s."""
    where = out / "fleets" / f"{plan}_a{alpha_deg:g}"
    cmd = [sys.executable, "-m", "tunnel_sim.cli", "fleet", "--seeds", seeds, "--alphas", repr(alpha_deg),
           "--model", model, "--vary", f"{DAMPING_KEY}=" + ",".join(repr(z) for z in zetas),
           "--no-theory", "--no-replay", "--out", str(where)]
    cmd += ["--paper"] if plan == "paper" else ["--clearance"] + (
        ["--clearance-config", clearance_config] if clearance_config else [])
    cmd += ["--scheduler", scheduler] if scheduler else (["--workers", str(workers)] if workers else [])
    if (where / "fleet.json").exists():
        cmd.append("--resume")
    print(f"$ {' '.join(cmd[2:])}", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    code = subprocess.run(cmd, env=_env()).returncode
    return where, code, time.perf_counter() - t0


def _paper_predictions(recording: str, calibration: str) -> list[dict]:
    from analysis.calibration.io import load_calibration
    from analysis.prediction import predict_from_recording

    doc = predict_from_recording(recording, load_calibration(calibration))
    angles = doc.get("angles", [])
    return list(angles[0].get("predictions", [])) if angles else []


def _predict_job(job: tuple[str, str, str]) -> tuple[str, list[dict] | None, str | None]:
    cache, recording, calibration = job
    try:
        preds = _paper_predictions(recording, calibration)
    except Exception as exc:  # noqa: BLE001 - a member that cannot be predicted is reported, not fatal
        return cache, None, f"{type(exc).__name__}: {exc}"[:300]
    Path(cache).write_text(json.dumps(preds, indent=1), encoding="utf-8")
    return cache, preds, None


def collect(out: Path, fleet_dirs: list[tuple[str, Path]], cases: list[str], seeds: set[int], jobs: int,
            repredict: bool) -> tuple[list[dict], dict[str, float]]:
    """Every member of the fleets as a record (case, plan, seed, predictions, speeds flown, simulated s), and
    U_f per case from the fleets' model flutter speeds."""
    from tunnel_sim.campaign import PAPER_PLAN

    records: list[dict] = []
    truths: dict[str, float] = {}
    todo: list[tuple[str, str, str]] = []
    for plan, where in fleet_dirs:
        doc = json.loads((where / "fleet.json").read_text(encoding="utf-8"))
        for m in doc["members"]:
            zeta = float(m["overrides"][DAMPING_KEY])
            res = (m.get("results") or [{}])[0]
            case = case_of(float(res.get("alpha_deg", math.nan)), zeta) if res else None
            if case is None or case not in cases or m["seed"] not in seeds:
                continue
            rec: dict = {"member": {"case": case, "plan": plan, "seed": m["seed"]}, "wall_s": m.get("wall_time_s"),
                         "directory": str(where / m["directory"])}
            if m["status"] != "complete":
                rec["error"] = f"{m['status']}: {m.get('reason')}"
                records.append(rec)
                continue
            if res.get("model_flutter_speed_mps") is not None:
                truths.setdefault(case, float(res["model_flutter_speed_mps"]))
            if plan == "clearance":
                flown = res.get("clearance") or {}
                rec["predictions"] = res.get("predictions") or []
                rec["speeds_flown_mps"] = flown.get("speeds_flown_mps", [])
                rec["simulated_s_per_angle"] = flown.get("simulated_s") or math.nan
                rec["stop_reason"] = flown.get("stop_reason")
            else:
                rec["speeds_flown_mps"] = list(PAPER_PLAN.speeds_mps)
                rec["simulated_s_per_angle"] = PAPER_PLAN.sweep_length_s - PAPER_PLAN.spin_down_s
                folder = where / m["directory"]
                (out / "predictions").mkdir(parents=True, exist_ok=True)
                cache = out / "predictions" / f"{case}_s{m['seed']}.json"
                if cache.exists() and not repredict:
                    rec["predictions"] = json.loads(cache.read_text(encoding="utf-8"))
                else:
                    todo.append((str(cache), str(folder / "recording.mcap"), str(folder / "calibration.json")))
                    rec["predictions_cache"] = str(cache)
            records.append(rec)
    if todo:
        print(f"predicting {len(todo)} paper-plan recording(s), {jobs} at a time", file=sys.stderr, flush=True)
        done: dict[str, tuple[list[dict] | None, str | None]] = {}
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for cache, preds, err in pool.map(_predict_job, todo):
                done[cache] = (preds, err)
        for rec in records:
            cache = rec.pop("predictions_cache", None)
            if cache is not None:
                preds, err = done[cache]
                if err is not None:
                    rec["error"] = err
                else:
                    rec["predictions"] = preds
    return records, truths


def _frac(x: float) -> str:
    return f"{x:5.2f}" if math.isfinite(x) else "    –"


def _pct(x: float) -> str:
    return f"{x:+6.1f}" if math.isfinite(x) else "     –"


def summarise(records: list[dict], truths: dict[str, float]) -> list[dict]:
    """Per case, plan and method: the statistics of the module docstring."""
    rows = []
    for case in CASES:
        for plan in PLANS:
            recs = [r for r in records if r["member"]["case"] == case and r["member"]["plan"] == plan
                    and "error" not in r]
            if not recs:
                continue
            u_f = truths[case]
            overs = sum(sum(1 for u in r["speeds_flown_mps"] if u >= u_f) for r in recs)
            minutes = sum(r["simulated_s_per_angle"] for r in recs) / len(recs) / 60.0
            for method in METHODS:
                errs, halves, covered, lb_ok, finite = [], [], 0, 0, 0
                for r in recs:
                    p = next((p for p in r["predictions"] if p.get("method") == method), None)
                    if p is None:
                        continue
                    if p.get("flutter_speed_mps") is not None:
                        errs.append(100.0 * (p["flutter_speed_mps"] - u_f) / u_f)
                    iv = p.get("interval_90_mps")
                    if iv and all(v is not None and math.isfinite(v) for v in iv):
                        halves.append(100.0 * 0.5 * (iv[1] - iv[0]) / u_f)
                        covered += int(iv[0] <= u_f <= iv[1])
                        finite += 1
                    lb = p.get("lower_bound_90_mps")
                    lb_ok += int(lb is not None and lb <= u_f)
                n = len(recs)
                bias = sum(errs) / len(errs) if errs else math.nan
                rms = math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else math.nan
                rows.append({"case": case, "plan": plan, "method": method, "seeds": n, "with_speed": len(errs),
                             "u_f_mps": u_f, "bias_pct": bias, "rms_pct": rms,
                             "half_width_pct": sum(halves) / len(halves) if halves else math.nan,
                             "coverage": covered / n, "finite_intervals": finite / n,
                             "coverage_of_finite": covered / finite if finite else math.nan,
                             "lower_bound_coverage": lb_ok / n, "overshoots": overs,
                             "minutes_per_angle": minutes})
    return rows


def format_table(rows: list[dict]) -> str:
    head = (f"{'case':<9} {'plan':<9} {'method':<24} {'N':>3} {'w/U':>4} {'U_f':>6} {'bias%':>6} {'rms%':>6} "
            f"{'half%':>6} {'cover':>5} {'fin':>5} {'c|fin':>5} {'LBcov':>5} {'over':>4} {'min/ang':>7}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['case']:<9} {r['plan']:<9} {r['method']:<24} {r['seeds']:>3} {r['with_speed']:>4} "
                     f"{r['u_f_mps']:6.2f} {_pct(r['bias_pct'])} {_pct(r['rms_pct'])} "
                     f"{_pct(r['half_width_pct'])} {r['coverage']:5.2f} {r['finite_intervals']:5.2f} "
                     f"{_frac(r['coverage_of_finite'])} {r['lower_bound_coverage']:5.2f} "
                     f"{r['overshoots']:>4} {r['minutes_per_angle']:7.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds per case and plan (default 20)")
    ap.add_argument("--first-seed", type=int, default=1)
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=2, help="worker processes of the fleets' LocalCluster (default 2)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786", help="fly on this Dask cluster instead")
    ap.add_argument("--jobs", type=int, default=2, help="paper-plan recordings predicted at a time (default 2)")
    ap.add_argument("--model", choices=("rom", "full"), default="rom", help="aerodynamics of the node (default rom)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {', '.join(CASES)}")
    ap.add_argument("--plans", default=",".join(PLANS), help="paper,clearance or one of them")
    ap.add_argument("--clearance-config", default=None, metavar="FILE",
                    help="a [clearance] TOML for the clearance plan (default: the plan's documented defaults)")
    ap.add_argument("--repredict", action="store_true",
                    help="predict the paper plan again from the kept recordings (nothing is flown again)")
    ap.add_argument("--out", default="/tmp/bench_flutter_prediction", help="working folder (kept, resumable)")
    args = ap.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    plans = [p.strip() for p in args.plans.split(",") if p.strip()]
    bad = [c for c in cases if c not in CASES] + [p for p in plans if p not in PLANS]
    if bad or args.seeds < 1 or args.jobs < 1 or (args.workers is not None and args.workers < 1):
        print(f"bench_flutter_prediction: bad --cases/--plans/--seeds/--workers/--jobs ({bad})", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = f"{args.first_seed}:{args.first_seed + args.seeds - 1}"
    t0 = time.perf_counter()
    fleet_dirs, fleet_walls = [], {}
    for plan in plans:
        for alpha, zetas in fleets_of(cases).items():
            where, code, wall = fly_fleet(out, plan, alpha, zetas, seeds, args.model, args.workers, args.scheduler,
                                          args.clearance_config)
            if not (where / "fleet.json").exists():
                print(f"bench_flutter_prediction: the {plan} fleet at {alpha:g} deg did not start (exit {code})",
                      file=sys.stderr)
                return 1
            fleet_dirs.append((plan, where))
            fleet_walls[f"{plan}_a{alpha:g}"] = wall
    fly_s = time.perf_counter() - t0
    records, truths = collect(out, fleet_dirs, cases, set(range(args.first_seed, args.first_seed + args.seeds)),
                              args.jobs, args.repredict)
    missing = [c for c in cases if c not in truths]
    if missing:
        print(f"bench_flutter_prediction: no model flutter speed for {missing}", file=sys.stderr)
        return 1
    failed = [r for r in records if "error" in r]
    rows = summarise(records, truths)
    print(f"\nflutter prediction against the model's U_f ({args.model} node), seeds {seeds}, on the Dask fleet "
          f"({args.scheduler or f'LocalCluster, {args.workers} worker(s)'}); members {len(records)}, failed "
          f"{len(failed)}; flying {fly_s:.0f} s wall this run, then predicting {time.perf_counter() - t0 - fly_s:.0f} s")
    for c in cases:
        print(f"  U_f {c}: {truths[c]:.3f} m/s")
    print(format_table(rows))
    for r in failed:
        m = r["member"]
        print(f"  failed: {m['case']}_{m['plan']}_s{m['seed']}: {r['error']}")
    strict = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()} for r in rows]
    (out / "summary.json").write_text(json.dumps({"truths": truths, "rows": strict, "seeds": seeds,
                                                  "fleet_wall_s": fleet_walls}, indent=1, allow_nan=False),
                                      encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
