"""What a campaign is asked to do (:class:`CampaignOptions`) and what it produced (:class:`CampaignResult`,
with one :class:`StepOutcome` per post-processing step), and its error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tunnel_sim.campaign.plan import CampaignPlan
from tunnel_sim.config import SimConfig

__all__ = ["CampaignError", "CampaignOptions", "CampaignResult", "StepOutcome"]


class CampaignError(RuntimeError):
    """The campaign could not be carried out (a node failed, an output is missing); the message says why."""


@dataclass
class CampaignOptions:
    """How to run a campaign.

    Attributes
    ----------
    plan : CampaignPlan
    out_dir : Path
        Everything is written here (recording, script, logs, calibration, theory, report, .rrd).
    rigs : tuple of str
        Rig names; one tunnel node each, all recorded by one DAQ (seeds differ by rig).
    fast : bool
        Fast clock (as fast as possible); False runs the nodes in real time.
    model : str
        Aerodynamics of the nodes: ``"full"`` or ``"rom"``.
    config : SimConfig, path or None
        Configuration for the nodes and the theory: a :class:`~tunnel_sim.config.SimConfig` (written to
        ``out_dir/config.toml``, which the nodes and the theory then read), a TOML file, or None (the defaults).
    seed : int
        Seed of the first rig (turbulence and noise).
    node_listen : list of str or None
        Endpoints for the (single) node to listen on; default a free loopback port.
    theory_flutter_model : str
        Aerodynamics of the theory's flutter boundary (the campaign command uses the node's model, so that
        measured and predicted onset come from the same physics).
    theory_lco_model : str or None
        Aerodynamics of the theory's LCO map; None (default): the nodes' model (``model``), so that the
        measured and predicted LCO come from the same physics.
    theory : bool
        Compute the theory (flutter and LCO) for the comparison.
    replay : bool
        Write the Rerun ``.rrd``.
    force : bool
        Overwrite an existing output directory's recording.
    node_timeout_s : float
        Wall-clock limit for the nodes' run (a hung node is stopped and reported).
    analysis : bool
        Post-process the recording (theory, calibrate, flutter, report, .rrd); False: fly and record only,
        summary.json holding the run's timings and notes.
    lockstep : bool
        Start the node with ``--lockstep`` (it steps only up to the hold its ``run_until`` sets): the
        clearance plan commands it dwell by dwell.
    """

    plan: CampaignPlan
    out_dir: Path
    rigs: tuple[str, ...] = ("default",)
    fast: bool = True
    model: str = "full"
    config: "SimConfig | str | Path | None" = None
    seed: int = 1
    node_listen: list[str] | None = None
    theory_flutter_model: str = "full"
    theory_lco_model: str | None = None
    theory: bool = True
    replay: bool = True
    force: bool = False
    node_timeout_s: float = 3600.0
    analysis: bool = True
    lockstep: bool = False


@dataclass
class CampaignResult:
    """What a campaign produced (paths) and its summary."""

    out_dir: Path
    recording: Path
    completed: bool
    calibration: Path | None = None
    report: Path | None = None
    rrd: Path | None = None
    theory: Path | None = None
    summary: list[dict[str, Any]] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    steps: list["StepOutcome"] = field(default_factory=list)

    def step_status(self, name: str) -> str | None:
        """``ok``, ``failed``, ``skipped`` or None (the step did not run)."""
        for step in self.steps:
            if step.name == name:
                return step.status
        return None

    @property
    def failed_steps(self) -> list["StepOutcome"]:
        """The post-processing steps that failed or were skipped."""
        return [s for s in self.steps if s.status != "ok"]


@dataclass
class StepOutcome:
    """One post-processing step of a campaign and how it ended.

    Attributes
    ----------
    name : str
        ``theory``, ``calibrate``, ``flutter``, ``report``, ``summary`` or ``replay`` (with the rig:
        ``calibrate:rigA``).
    status : str
        ``ok``, ``failed`` or ``skipped`` (a step it needs failed).
    seconds : float
        Wall-clock time of the step.
    message : str
        Why it failed or was skipped (empty when ok).
    log : str or None
        The step's log file.
    optional : bool
        An optional step (the ``.rrd``): its failure never costs the science outputs.
    """

    name: str
    status: str
    seconds: float = 0.0
    message: str = ""
    log: str | None = None
    optional: bool = False

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "status": self.status, "seconds": round(self.seconds, 3),
                "message": self.message, "log": self.log, "optional": self.optional}
