"""How far to trust the flutter prediction: N seeds per case, the paper's plan and the clearance plan.

Cases (issue 29): alpha 0 and 2 deg at modal damping 0.04; modal damping 0.02 and 0.08 at 0 deg. Each case
is flown with ``--seeds`` seeds twice: once with the paper's plan (``tunnel-sim campaign --paper``: 10 to 52
m/s in 2 m/s steps, 30 s dwells; the predictions then come from ``analysis.prediction.predict_from_recording``
on its recording, every dwell below the onset the methods detect) and once with ``--clearance`` (its own final
predictions, from ``clearance.json``). The truth is the model's own flutter speed U_f (``tunnel-sim flutter
--json`` with the same aerodynamics and configuration), which the plans never see.

Per case, plan and method it prints: how many seeds gave a flutter speed, the bias and RMS error relative to
U_f (%), the mean half-width of the 90 % interval (% of U_f, over the seeds where both ends are finite), its
coverage (fraction of the seeds whose interval holds U_f; a seed without an interval counts as a miss), the
coverage of the one-sided 90 % lower bound (fraction with the bound at or below U_f), the overshoots (dwells
flown at or above U_f, summed over the seeds) and the simulated minutes per angle (mean).

The members run in parallel as separate ``tunnel-sim campaign`` processes (a process pool of ``--jobs``), each
in its own output folder with its own rig name (so two campaigns on one host never exchange a message even if
they were to meet on an endpoint; each node listens on a free loopback port of its own). Results are kept per
member in ``--out`` (``members/*.json``): a second run with more seeds flies only the new ones.

ROM node by default (``--model rom``): the reduced-order aerodynamics, about 10x faster than the full lattice;
U_f is then the ROM's own.

Usage::

    nice python benchmarks/bench_flutter_prediction.py --seeds 20 --jobs 2 --out /tmp/bench_flutter
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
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


@dataclass(frozen=True)
class Member:
    case: str
    plan: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.case}_{self.plan}_s{self.seed}"

    @property
    def rig(self) -> str:
        return "b" + "".join(ch for ch in self.name if ch.isalnum())[:40]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def _tunnel_sim(*args: str, timeout_s: float = 7200.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tunnel_sim.cli", *args], capture_output=True, text=True,
                          env=_env(), timeout=timeout_s)


def case_config(out: Path, case: str) -> Path:
    """The case's configuration TOML (the modal damping; everything else the paper's)."""
    _, zeta = CASES[case]
    path = out / "configs" / f"{case}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"[structure]\nmodal_damping = {zeta!r}\n", encoding="utf-8")
    return path


def truth(out: Path, case: str, model: str) -> float:
    """U_f of the case from ``tunnel-sim flutter --json`` (same model and configuration as the node), m/s."""
    alpha, _ = CASES[case]
    proc = _tunnel_sim("flutter", "--json", "--model", model, "--alpha", str(alpha), "--config",
                       str(case_config(out, case)))
    if proc.returncode != 0:
        raise RuntimeError(f"tunnel-sim flutter failed for {case}: {proc.stderr.strip()[-300:]}")
    doc = json.loads(proc.stdout)
    if doc.get("flutter_speed_mps") is None:
        raise RuntimeError(f"tunnel-sim flutter found no flutter speed for {case}")
    return float(doc["flutter_speed_mps"])


def _paper_predictions(where: Path) -> list[dict]:
    from analysis.calibration.io import load_calibration
    from analysis.prediction import predict_from_recording

    doc = predict_from_recording(where / "recording.mcap", load_calibration(where / "calibration.json"))
    angles = doc.get("angles", [])
    return list(angles[0].get("predictions", [])) if angles else []


def fly(member: Member, out: Path, model: str, clearance_config: str | None = None) -> dict:
    """Fly one member and return its record (predictions, speeds flown, simulated time), or its error."""
    alpha, _ = CASES[member.case]
    where = out / "runs" / member.name
    args = ["campaign", "--alphas", str(alpha), "--model", model, "--seed", str(member.seed), "--config",
            str(case_config(out, member.case)), "--no-theory", "--no-replay", "--rigs", member.rig, "--out",
            str(where), "--force"]
    args += ["--paper"] if member.plan == "paper" else ["--clearance"] + (
        ["--clearance-config", clearance_config] if clearance_config else [])
    t0 = time.perf_counter()
    proc = None
    for _attempt in range(2):  # a port taken between its choice and the node's bind: fly it again
        proc = _tunnel_sim(*args)
        if proc.returncode in (0, 2, 3):
            break
    wall = time.perf_counter() - t0
    rec: dict = {"member": member.__dict__, "wall_s": wall, "exit": proc.returncode if proc else None}
    if proc is None or proc.returncode not in (0, 2, 3):
        rec["error"] = (proc.stderr.strip().splitlines() or ["no output"])[-1] if proc else "not run"
        return rec
    try:
        if member.plan == "paper":
            from tunnel_sim.campaign import PAPER_PLAN

            rec["predictions"] = _paper_predictions(where)
            rec["speeds_flown_mps"] = list(PAPER_PLAN.speeds_mps)
            rec["simulated_s_per_angle"] = PAPER_PLAN.sweep_length_s - PAPER_PLAN.spin_down_s
        else:
            doc = json.loads((where / "clearance.json").read_text(encoding="utf-8"))
            angle = doc["angles"][0]
            rec["predictions"] = angle.get("final_predictions", [])
            rec["speeds_flown_mps"] = [d["speed_mps"] for d in angle["dwells"]]
            rec["simulated_s_per_angle"] = angle["simulated_s"]
            rec["stop_reason"] = angle.get("stop_reason")
    except Exception as exc:  # noqa: BLE001 - a member that cannot be read is reported, not fatal
        rec["error"] = f"{type(exc).__name__}: {exc}"
    return rec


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
                errs, halves, covered, lb_ok = [], [], 0, 0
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
                    lb = p.get("lower_bound_90_mps")
                    lb_ok += int(lb is not None and lb <= u_f)
                n = len(recs)
                bias = sum(errs) / len(errs) if errs else math.nan
                rms = math.sqrt(sum(e * e for e in errs) / len(errs)) if errs else math.nan
                rows.append({"case": case, "plan": plan, "method": method, "seeds": n, "with_speed": len(errs),
                             "u_f_mps": u_f, "bias_pct": bias, "rms_pct": rms,
                             "half_width_pct": sum(halves) / len(halves) if halves else math.nan,
                             "coverage": covered / n, "lower_bound_coverage": lb_ok / n, "overshoots": overs,
                             "minutes_per_angle": minutes})
    return rows


def format_table(rows: list[dict]) -> str:
    head = (f"{'case':<9} {'plan':<9} {'method':<24} {'N':>3} {'w/U':>4} {'U_f':>6} {'bias%':>6} {'rms%':>6} "
            f"{'half%':>6} {'cover':>5} {'LBcov':>5} {'over':>4} {'min/ang':>7}")
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(f"{r['case']:<9} {r['plan']:<9} {r['method']:<24} {r['seeds']:>3} {r['with_speed']:>4} "
                     f"{r['u_f_mps']:6.2f} {_pct(r['bias_pct'])} {_pct(r['rms_pct'])} "
                     f"{_pct(r['half_width_pct'])} {r['coverage']:5.2f} {r['lower_bound_coverage']:5.2f} "
                     f"{r['overshoots']:>4} {r['minutes_per_angle']:7.1f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="seeds per case and plan (default 20)")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2, help="campaigns flown at a time (default 2)")
    ap.add_argument("--model", choices=("rom", "full"), default="rom", help="aerodynamics of the node (default rom)")
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated subset of {', '.join(CASES)}")
    ap.add_argument("--plans", default=",".join(PLANS), help="paper,clearance or one of them")
    ap.add_argument("--clearance-config", default=None, metavar="FILE",
                    help="a [clearance] TOML for the clearance plan (default: the plan's documented defaults)")
    ap.add_argument("--out", default="/tmp/bench_flutter_prediction", help="working folder (kept, resumable)")
    args = ap.parse_args(argv)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    plans = [p.strip() for p in args.plans.split(",") if p.strip()]
    bad = [c for c in cases if c not in CASES] + [p for p in plans if p not in PLANS]
    if bad or args.seeds < 1 or args.jobs < 1:
        print(f"bench_flutter_prediction: bad --cases/--plans/--seeds/--jobs ({bad})", file=sys.stderr)
        return 2
    out = Path(args.out)
    (out / "members").mkdir(parents=True, exist_ok=True)
    truths = {c: truth(out, c, args.model) for c in cases}
    for c, u in truths.items():
        print(f"U_f {c}: {u:.3f} m/s ({args.model})", file=sys.stderr)
    members = [Member(c, p, s) for s in range(args.first_seed, args.first_seed + args.seeds) for c in cases
               for p in plans]
    records, todo = [], []
    for m in members:
        path = out / "members" / f"{m.name}.json"
        if path.exists():
            records.append(json.loads(path.read_text(encoding="utf-8")))
        else:
            todo.append(m)
    print(f"{len(members)} members, {len(records)} done before, {len(todo)} to fly, {args.jobs} at a time",
          file=sys.stderr)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = {pool.submit(fly, m, out, args.model, args.clearance_config): m for m in todo}
        for fut in as_completed(futures):
            m = futures[fut]
            rec = fut.result()
            (out / "members" / f"{m.name}.json").write_text(json.dumps(rec, indent=1), encoding="utf-8")
            records.append(rec)
            status = rec.get("error") or f"{len(rec.get('speeds_flown_mps', []))} dwells"
            print(f"[{time.perf_counter() - t0:6.0f} s] {m.name}: {status} ({rec['wall_s']:.0f} s)", file=sys.stderr)
    records = [r for r in records if Member(**r["member"]) in members]
    failed = [r for r in records if "error" in r]
    rows = summarise(records, truths)
    print(f"\nflutter prediction against the model's U_f ({args.model} node), seeds "
          f"{args.first_seed}..{args.first_seed + args.seeds - 1}; failed members: {len(failed)}")
    print(format_table(rows))
    for r in failed:
        print(f"  failed: {Member(**r['member']).name}: {r['error']}")
    strict = [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in r.items()} for r in rows]
    (out / "summary.json").write_text(json.dumps({"truths": truths, "rows": strict}, indent=1, allow_nan=False),
                                      encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
