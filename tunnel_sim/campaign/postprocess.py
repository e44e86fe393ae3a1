"""The campaign's post-processing: the theory, then per rig calibrate -> flutter -> report, summary.json, and
the optional Rerun file last; each step isolated (:func:`_step`), so that a failed step never costs the others
their outputs.

The analysis steps are separate processes, run :data:`ANALYSIS_JOBS` at a time: every rig's calibration
starts at once, then its report, which also writes the flutter onset (``analysis report --flutter-json``:
the dwell analysis, the larger part of both, done once); with fewer rigs than slots each report identifies
its dwells in the slots left over (``--jobs``: one rig, two processes). Their outcomes are recorded in the sequential order
whatever order they finish in (per rig calibrate, flutter, report), so summary.json reads the same as when
they ran one after another.

The optional Rerun file of a rig needs only its calibration: it starts as soon as that is done, one replay
at a time, beside the report (outside the analysis slots: the conversion mostly waits on the file and
Rerun's encoder). summary.json is written when the science steps are done, whatever the
replay is doing, and written again with the replays' outcomes once they have finished.
"""

from __future__ import annotations

import dataclasses
import math
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Sequence

from daq.wire import strict_json
from tunnel_sim.campaign.background import BackgroundCall
from tunnel_sim.campaign.options import CampaignError, CampaignOptions, CampaignResult, StepOutcome
from tunnel_sim.campaign.processes import python_module_command, run_checked, run_id_of

if TYPE_CHECKING:
    from tunnel_sim.config import SimConfig

__all__ = [
    "ANALYSIS_JOBS",
    "compute_theory",
    "summary_rows",
    "format_summary",
    "run_step",
    "write_summary",
    "theory_lco_model",
    "post_process",
    "analyse_rig",
    "analyse_rigs",
    "RigAnalysis",
    "WhenReady",
    "AnalysisThread",
]

ANALYSIS_JOBS = 2
"""Analysis processes run at a time (the two cores the campaign is sized for; each is single-threaded)."""


def summary_rows(flutter_json: dict, theory: dict | None) -> list[dict[str, Any]]:
    """Per angle: measured onset (and uncertainty, subcritical estimate) beside the theory's flutter speeds."""
    rows = []
    for a in flutter_json.get("angles", []):
        alpha = a.get("alpha_deg")
        row = {
            "alpha_deg": alpha,
            "onset_speed_mps": a.get("onset_speed_mps"),
            "onset_uncertainty_mps": a.get("onset_speed_uncertainty_mps", a.get("onset_uncertainty_mps")),
            "onset_frequency_hz": a.get("onset_frequency_hz"),
            "subcritical_estimate_mps": a.get("subcritical_estimate_mps"),
        }
        for bc in ("zero", "full"):
            match = [r for r in (theory or {}).get("flutter", []) if r["inplane_bc"] == bc and abs(r["alpha_deg"] - alpha) < 1e-6]
            row[f"theory_{bc}_mps"] = match[0]["flutter_speed_mps"] if match else None
            row[f"theory_{bc}_hz"] = match[0]["flutter_frequency_hz"] if match else None
            row[f"theory_{bc}_status"] = match[0].get("status", "found") if match else "not computed"
        rows.append(row)
    return rows


def _fmt(x: Any, spec: str = "6.1f") -> str:
    return format(x, spec) if isinstance(x, (int, float)) and x == x else " " * (int(spec.split(".")[0]) - 1) + "-"


def format_summary(rows: list[dict[str, Any]]) -> str:
    """The summary table for people."""
    lines = [f"{'rig':>8} {'alpha':>6} | {'onset m/s':>10} {'+/-':>5} {'f Hz':>6} {'subcrit':>8} | {'theory zero':>11} {'f Hz':>6} | {'theory full':>11}"]
    for r in rows:
        lines.append(
            f"{r.get('rig', ''):>8} {r['alpha_deg']:6g} | {_fmt(r['onset_speed_mps'], '10.1f')} {_fmt(r['onset_uncertainty_mps'], '5.1f')} "
            f"{_fmt(r['onset_frequency_hz'], '6.1f')} {_fmt(r['subcritical_estimate_mps'], '8.1f')} | "
            f"{_fmt(r['theory_zero_mps'], '11.2f')} {_fmt(r['theory_zero_hz'], '6.1f')} | {_fmt(r['theory_full_mps'], '11.2f')}"
        )
    return "\n".join(lines)


def _step(result: "CampaignResult", name: str, fn: Callable[[], Any], log: Callable[[str], None], *,
          log_path: Path | None = None, needs: Sequence[str] = (), optional: bool = False) -> Any:
    """Run one post-processing step in isolation; record its outcome in ``result.steps``.

    A step whose prerequisites (``needs``: names of earlier steps) did not succeed is skipped. Any exception
    of the step is caught and recorded (one line, with the log path): a failed step never takes the outputs
    of the others with it. Returns the step's value, or None when it failed or was skipped.
    """
    missing = [n for n in needs if result.step_status(n) != "ok"]
    outcome, value = run_step(name, fn, log, log_path=log_path, missing=missing, optional=optional)
    result.steps.append(outcome)
    return value


def run_step(name: str, fn: Callable[[], Any], log: Callable[[str], None], *, log_path: Path | None = None,
              missing: Sequence[str] = (), optional: bool = False) -> tuple[StepOutcome, Any]:
    """:func:`_step` without the bookkeeping: the step's outcome and value (None unless ok); ``missing`` names
    the prerequisites that did not succeed (then the step is skipped)."""
    log_name = str(log_path) if log_path else None
    if missing:
        return StepOutcome(name, "skipped", message=f"needs {', '.join(missing)}", log=log_name, optional=optional), None
    t0 = time.perf_counter()
    try:
        value = fn()
    except Exception as exc:  # noqa: BLE001 - a step's failure is reported, never propagated
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        message = first if isinstance(exc, CampaignError) else f"{type(exc).__name__}: {first}"
        outcome = StepOutcome(name, "failed", time.perf_counter() - t0, message, log_name, optional)
        where = f" (log: {log_path})" if log_path else ""
        log(f"campaign: step {name} FAILED: {outcome.message}{where}")
        return outcome, None
    return StepOutcome(name, "ok", time.perf_counter() - t0, "", log_name, optional), value


class WhenReady:
    """A value handed from one thread to others: :meth:`get` waits until :meth:`set` (the first value counts)."""

    def __init__(self) -> None:
        self._event = threading.Event()
        self._value: Any = None

    def set(self, value: Any) -> None:
        if not self._event.is_set():
            self._value = value
            self._event.set()

    def get(self) -> Any:
        self._event.wait()
        return self._value


class AnalysisThread:
    """An analysis (:func:`analyse_rigs`, :func:`analyse_rig`) on a thread of its own, started before the
    theory is written: ``fn(*args, theory_dir=..., started=..., **kwargs)``, where ``theory_dir`` is a function
    that waits for :meth:`give_theory` (when ``theory``; else None) and ``started`` collects its processes, so
    that :meth:`kill` ends them (an interruption) -- also one that starts afterwards."""

    def __init__(self, fn: Callable[..., Any], *args: Any, theory: bool, **kwargs: Any) -> None:
        self._theory = WhenReady()
        self._procs: list[Any] = []
        self._killed = threading.Event()
        self.t_start = time.perf_counter()
        self.seconds = 0.0
        self._pool = ThreadPoolExecutor(max_workers=1)
        self._future = self._pool.submit(fn, *args, theory_dir=self._theory.get if theory else None,
                                         started=self._started, **kwargs)

    def _started(self, proc: Any) -> None:
        self._procs.append(proc)
        if self._killed.is_set():
            proc.kill()

    def when_done(self, fn: Callable[[], None]) -> None:
        """Call ``fn()`` (on some thread) once the analysis has ended, however it ended."""
        self._future.add_done_callback(lambda _: fn())

    def give_theory(self, folder: Path | None) -> None:
        """The theory's folder, now written (None: the reports go without the theory)."""
        self._theory.set(folder)

    def result(self) -> Any:
        """Wait for the analysis; its value (``seconds`` is then its wall time from the start)."""
        try:
            return self._future.result()
        finally:
            self.seconds = time.perf_counter() - self.t_start
            self._pool.shutdown(wait=True)

    def kill(self) -> None:
        """End its processes now and wait for the thread (a no-op once it has finished)."""
        self._killed.set()
        self._theory.set(None)
        for proc in list(self._procs):
            if proc.poll() is None:
                proc.kill()
        self._pool.shutdown(wait=True)


@dataclass
class RigAnalysis:
    """One rig's analysis steps (calibrate, flutter, report): their outcomes in the recorded order, and the
    onset document."""

    rig: str
    where: Path
    outcomes: list[StepOutcome] = field(default_factory=list)
    flutter_json: dict | None = None


def analyse_rig(rig: str, where: Path, recording: "Path | Sequence[Path]",
                theory_dir: "Path | Callable[[], Path | None] | None",
                 log: Callable[[str], None], slots: threading.Semaphore,
                 on_calibrated: Callable[[str, Path | None], None] | None = None,
                 report_jobs: int = 1, started: Callable[[Any], None] | None = None) -> RigAnalysis:
    """calibrate, then the report, which also writes the onset document (``--flutter-json``): one dwell
    analysis for both. Each process holds one of ``slots`` while it runs; the report identifies its dwells in
    ``report_jobs`` processes (``analysis report --jobs``). ``on_calibrated(rig, calibration or None)`` is
    called between the two. ``theory_dir`` may be a function that returns the theory's folder (or None) once it
    is written: the report then reads it on its standard input when it needs it (``--theory-on-stdin``), so
    that it analyses the dwells while the theory is finished. ``started(proc)`` is given each process.
    ``recording`` may be several recordings (the angles of a split campaign): the calibration is the first's,
    the report is over all of them.

    The flutter step is ok when the report process wrote ``flutter.json`` (it does so before its figures, so
    a failed figure costs the report, not the onset); its seconds are those until the file was there.
    """
    sel = ["--rig", rig]
    recordings = [recording] if isinstance(recording, Path) else list(recording)
    cal = where / "calibration.json"
    analysis = python_module_command("analysis.cli")

    def checked(cmd: list[str], log_path: Path, what: str, stdin_line: Callable[[], str] | None = None):
        with slots:
            return run_checked(cmd, log_path, what, stdin_line=stdin_line, started=started)

    cal_log = where / "analysis-calibrate.log"
    cal_outcome, _ = run_step(f"calibrate:{rig}", lambda: checked(analysis + ["calibrate", str(recordings[0]), "--out",
                                                                                 str(cal)] + sel,
                                                                      cal_log, f"analysis calibrate ({rig})"),
                               log, log_path=cal_log)
    missing = [] if cal_outcome.status == "ok" else [f"calibrate:{rig}"]
    if on_calibrated is not None:
        on_calibrated(rig, cal if cal_outcome.status == "ok" else None)
    onset_path = where / "flutter.json"
    onset_path.unlink(missing_ok=True)  # only this run's onset counts
    report_log = where / "analysis-report.log"
    report_cmd = analysis + ["report", *map(str, recordings), "--calibration", str(cal), "--out", str(where / "report"),
                             "--flutter-json", str(onset_path), "--jobs", str(max(1, int(report_jobs)))] + sel
    stdin_line: Callable[[], str] | None = None
    if callable(theory_dir):
        report_cmd += ["--theory-on-stdin"]
        folder_when_ready = theory_dir

        def theory_line() -> str:
            folder = folder_when_ready()
            return "" if folder is None else str(folder)

        stdin_line = theory_line
    elif theory_dir is not None:
        report_cmd += ["--theory", str(theory_dir)]
    started_at = time.time()
    report_outcome, _ = run_step(f"report:{rig}", lambda: checked(report_cmd, report_log,
                                                                    f"analysis report ({rig})", stdin_line),
                                  log, log_path=report_log, missing=missing)
    flutter_json = None
    if report_outcome.status == "skipped":
        flutter_outcome = dataclasses.replace(report_outcome, name=f"flutter:{rig}")
    else:
        try:
            flutter_json = strict_json.load_file(onset_path, "flutter onset document")
            seconds = max(0.0, onset_path.stat().st_mtime - started_at)
            flutter_outcome = StepOutcome(f"flutter:{rig}", "ok", seconds, "", str(report_log))
        except (OSError, strict_json.JsonInputError):
            message = report_outcome.message or f"the report wrote no onset document {str(onset_path)!r}"
            flutter_outcome = dataclasses.replace(report_outcome, name=f"flutter:{rig}", status="failed",
                                                  message=message)
            log(f"campaign: step flutter:{rig} FAILED: {message} (log: {report_log})")
    return RigAnalysis(rig, where, [cal_outcome, flutter_outcome, report_outcome], flutter_json)


def analyse_rigs(rigs: Sequence[str], wheres: Sequence[Path], recording: Path,
                  theory_dir: "Path | Callable[[], Path | None] | None",
                  log: Callable[[str], None], jobs: int = ANALYSIS_JOBS,
                  on_calibrated: Callable[[str, Path | None], None] | None = None,
                  started: Callable[[Any], None] | None = None) -> list[RigAnalysis]:
    """Every rig's :func:`analyse_rig`, at most ``jobs`` analysis processes at a time; in the order of ``rigs``.

    The slots a rig's report would leave idle (fewer rigs than ``jobs``: one rig on two cores) are its own:
    each report identifies its dwells in ``jobs // len(rigs)`` processes (at least one; the same results)."""
    slots = threading.Semaphore(max(1, int(jobs)))
    report_jobs = max(1, int(jobs) // max(1, len(rigs)))
    with ThreadPoolExecutor(max_workers=max(1, len(rigs))) as pool:
        futures = [pool.submit(analyse_rig, rig, where, recording, theory_dir, log, slots, on_calibrated,
                               report_jobs, started) for rig, where in zip(rigs, wheres)]
        return [f.result() for f in futures]


class _Replays:
    """The optional Rerun files, one rig at a time in a worker thread, each started once its rig is calibrated."""

    def __init__(self, opts: "CampaignOptions", recording: Path, wheres: dict[str, Path],
                 log: Callable[[str], None]) -> None:
        self._opts, self._recording, self._wheres, self._log = opts, recording, wheres, log
        self._pool = ThreadPoolExecutor(max_workers=1)
        self._futures: dict[str, Any] = {}
        self._lock = threading.Lock()

    def start(self, rig: str, calibration: Path | None) -> None:
        """Queue the replay of ``rig`` (with its calibration when it has one)."""
        i = list(self._opts.rigs).index(rig)
        where = self._wheres[rig]
        replay_log = where / "replay.log"
        cmd = python_module_command("daq.cli") + ["replay", str(self._recording), "--save", str(where / "campaign.rrd"),
                                                  "--force", "--run", run_id_of(rig, self._opts.seed + i)]
        if calibration is not None:  # the sensors in physical units only: the .rrd of a plain replay's size
            cmd += ["--calibration", str(calibration), "--physical-only"]
        with self._lock:
            self._futures[rig] = self._pool.submit(
                run_step, f"replay:{rig}", lambda: run_checked(cmd, replay_log, f"daq replay ({rig})"), self._log,
                log_path=replay_log, optional=True)

    def cancel(self) -> None:
        """Drop the replays not started yet (an interrupted analysis); a running one ends with its process."""
        self._pool.shutdown(wait=False, cancel_futures=True)

    def finish(self, result: "CampaignResult") -> None:
        """Wait for every replay; record the outcomes in the order of the rigs."""
        self._pool.shutdown(wait=True)
        for rig in self._opts.rigs:
            future = self._futures.get(rig)
            if future is None:  # the rig's analysis never reached its calibration
                result.steps.append(StepOutcome(f"replay:{rig}", "skipped", message="its analysis did not run",
                                                optional=True))
                continue
            outcome, value = future.result()
            result.steps.append(outcome)
            if value is not None and result.rrd is None:
                result.rrd = self._wheres[rig] / "campaign.rrd"


def write_summary(out: Path, result: "CampaignResult") -> None:
    """summary.json: onset per angle, timings, notes, and which steps succeeded (strict JSON)."""
    doc = {"summary": result.summary, "timings_s": result.timings_s, "notes": result.notes,
           "steps": [s.as_dict() for s in result.steps],
           "failed_steps": [s.name for s in result.steps if s.status != "ok"]}
    (out / "summary.json").write_text(strict_json.dumps(doc, indent=1), encoding="utf-8")


def compute_theory(config: "SimConfig | Path | str | None", alphas_deg: Sequence[float], speeds_mps: Sequence[float],
                   flutter_model: str, lco_model: str) -> dict[str, Any]:
    """The theory of a campaign's plan (:func:`tunnel_sim.aeroelastic.solvers.theory.theory_dataset`): JSON-ready dict.

    The LCO is taken where the recording measures it, at the accelerometer of the nodes' configuration
    (RunInfo publishes the same position), as well as at the tip. The structural roots are tracked over the
    plan's speeds at every angle with the flutter model's aerodynamics (``root_sweeps``): the model's V-g and
    V-f curves, which the report draws beside the modes identified at the same speeds and angles (like with
    like: the same speeds, angle and configuration as each dwell). Module-level and picklable, so that
    :class:`~tunnel_sim.campaign.background.BackgroundCall` runs it in its own process while the nodes fly.
    """
    from tunnel_sim.aeroelastic.options.build import build_setup
    from tunnel_sim.aeroelastic.solvers.theory import theory_dataset
    from tunnel_sim.config_toml import load_config
    from tunnel_sim.aero.rom_cache import rom_source_from_environment

    from tunnel_sim.config import SimConfig

    cfg = config if isinstance(config, SimConfig) else load_config(config)
    acc = cfg.instruments.accelerometer
    return theory_dataset(build_setup(cfg, rom_source=rom_source_from_environment()), alphas_deg, speeds_mps, flutter_model, lco_model,
                          point_m=[acc.x_m, acc.y_m], point_label="accelerometer", sweep_model=flutter_model)


def theory_lco_model(opts: "CampaignOptions") -> str:
    """The theory's LCO aerodynamics: the nodes' model unless the options name another."""
    return opts.model if opts.theory_lco_model is None else opts.theory_lco_model


def _theory_step(opts: "CampaignOptions", result: "CampaignResult", theory: BackgroundCall | None,
                 log: Callable[[str], None]) -> dict[str, Any] | None:
    """The theory step (collected from ``theory``, computed while the nodes flew, or computed now), its outputs
    in ``out/theory/``; the data set, or None when it failed or is not asked for."""
    t0 = time.perf_counter()
    theory_data = None
    if opts.theory:
        out, plan = opts.out_dir, opts.plan

        def theory_step() -> Any:
            from tunnel_sim.outputs.theory_outputs import write_theory_outputs

            if theory is not None:
                log("campaign: collecting the theory (computed while the nodes ran) ...")
                data = theory.result()
            else:
                log("campaign: computing the theory for the flown angles and speeds ...")
                data = compute_theory(opts.config, plan.alphas_deg, plan.speeds_mps, opts.theory_flutter_model,
                                      theory_lco_model(opts))
            write_theory_outputs(data, out / "theory")
            return data

        theory_data = _step(result, "theory", theory_step, log)
        if theory_data is not None:
            result.theory = out / "theory" / "theory.json"
    result.timings_s["theory"] = time.perf_counter() - t0
    return theory_data


def post_process(opts: "CampaignOptions", result: "CampaignResult", recording: Path,
                  log: Callable[[str], None], theory: BackgroundCall | None = None) -> None:
    """Theory, then per rig calibrate -> flutter -> report, then summary.json; the optional .rrd last.

    The science outputs (calibration, theory, report, summary.json) are complete whatever the replay does:
    the replay runs after summary.json is written, and summary.json is rewritten with its outcome.
    """
    lco_keys = ("speed_mps", "is_lco", "envelope_trend", "amplitude_at_accelerometer_over_h",
                "theory_amplitude_at_accelerometer_over_h", "frequency_at_accelerometer_hz",
                "theory_frequency_at_accelerometer_hz", "amplitude_tip_model_based_over_h",
                "theory_amplitude_tip_over_h", "rel_diff_amplitude_at_accelerometer",
                "rel_diff_frequency_at_accelerometer", "rel_diff_amplitude_tip_model_based",
                "accelerometer_position_m", "recording_aero_model", "theory_lco_model", "theory_note",
                "static_tip_deflection_strain_over_h", "static_tip_deflection_model_corrected_over_h",
                "theory_mean_tip_deflection_over_h")

    def lco_comparison(path: Path) -> list[dict[str, Any]]:
        """The report's per-dwell LCO comparison (``lco_comparison.json``), trimmed for summary.json."""
        try:
            doc = strict_json.load_file(path, "LCO comparison")
        except (OSError, strict_json.JsonInputError):
            return []
        if not isinstance(doc, dict) or not isinstance(doc.get("dwells", []), list):
            return []
        return [{"alpha_deg": d.get("alpha_deg"), **{k: d.get(k) for k in lco_keys}} for d in doc.get("dwells", [])]

    out = opts.out_dir
    several = len(opts.rigs) > 1
    wheres = []
    for rig in opts.rigs:
        # one rig: everything at the top of --out; several: one folder per rig
        where = out / rig if several else out
        where.mkdir(exist_ok=True)
        wheres.append(where)
    replays = _Replays(opts, recording, dict(zip(opts.rigs, wheres)), log) if opts.replay else None
    # the analysis starts now, beside the theory's last part: the reports identify the dwells meanwhile and
    # are given the theory's folder on their standard input once it is written (None: without the theory)
    analysis_run = AnalysisThread(analyse_rigs, opts.rigs, wheres, recording, theory=opts.theory, log=log,
                                  on_calibrated=replays.start if replays is not None else None)
    try:
        theory_data = _theory_step(opts, result, theory, log)
        analysis_run.give_theory(out / "theory" if result.theory else None)
        analyses = analysis_run.result()
    except BaseException:  # interrupted: the analysis processes end, the replays still queued are not started
        analysis_run.kill()
        if replays is not None:
            replays.cancel()
        raise
    result.timings_s["analysis"] = analysis_run.seconds  # (from before the theory's end)
    for rig, where, analysis in zip(opts.rigs, wheres, analyses):
        result.steps.extend(analysis.outcomes)
        flutter_json = analysis.flutter_json
        if result.step_status(f"calibrate:{rig}") == "ok" and result.calibration is None:
            result.calibration = where / "calibration.json"
        if result.report is None and result.step_status(f"report:{rig}") == "ok":
            result.report = next(iter(sorted((where / "report").glob("*.md"))), None)
        if flutter_json is not None:
            comparison = lco_comparison(where / "report" / "lco_comparison.json")
            angles = {a.get("alpha_deg"): a for a in flutter_json.get("angles", [])}
            for row in summary_rows(flutter_json, theory_data):
                # like with like: the onset's growing dwells, the models on both sides, and per dwell the LCO
                # at the accelerometer beside the theory there (and the model-based tip beside the theory's tip)
                angle = angles.get(row["alpha_deg"], {})
                row["onset_used_growing_dwells"] = angle.get("onset_used_growing_dwells")
                row["theory_flutter_model"] = (theory_data or {}).get("flutter_model")
                row["theory_lco_model"] = (theory_data or {}).get("lco_model")
                row["lco"] = [d for d in comparison if abs(d.get("alpha_deg", math.inf) - row["alpha_deg"]) < 1e-6]
                result.summary.append({"rig": rig, **row})
    write_summary(out, result)
    if replays is None:
        return
    # the optional step: the replays started beside the analysis; what is left of them after it
    t0 = time.perf_counter()
    replays.finish(result)
    result.timings_s["replay"] = time.perf_counter() - t0
    write_summary(out, result)
