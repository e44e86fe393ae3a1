"""The Rerun layout shared by ``daq replay`` and ``daq monitor``: entity paths, timeline, blueprint.

A run looks the same recorded and live: :mod:`viewer.replay.convert` (an MCAP file) and :mod:`viewer.monitor.live` (the rig's
Zenoh channels) log to the entity paths named here, on the timeline :data:`TIMELINE`, and send the
blueprint of :func:`build_blueprint`.

Entities
--------
=========================================  ==========================================================
``/sensors/voltage_V``                     every digitised sample of every channel, V: one Scalars row per
                                           sample time of the DAQ's clock, one named series per sensor
                                           (:attr:`LayoutFacts.sensor_series` gives the order; a sample a
                                           channel lacks at that time, a gap, is NaN)
``/sensors/physical``                      with a calibration, the same rows in physical units, one series
                                           per calibrated sensor: accelerometer V / sensitivity, m/s (AC
                                           coupling not undone); strain factor * (V - baseline), tip
                                           deflection in m (the static load's factor: an estimate under
                                           aerodynamic load)
``/sensors/<name>/voltage_V``              a channel that first appeared after the shared rows had started
                                           (never in a rig's own recordings): its volts on their own
``/tunnel/speed/set_mps``, ``/actual_mps``  TunnelState, m/s
``/tunnel/alpha_deg``                      root angle of attack, deg
``/tunnel/run_state``                      :data:`daq.wire.RunState` number (legend in ``/tunnel/legend``)
``/events``                                every Event as a TextLog (alarms at ``ERROR``); recording gaps,
                                           a truncation, other runs at ``WARN``
``/truth/tip_deflection_m``                the simulator's tip deflection at the full truth rate, m
``/plate/mesh``                            Mesh3D: triangles static, vertex positions and colours per
                                           (decimated) truth sample; z = exaggeration * w
``/plate/sensors``                         Points3D at the instruments, riding on the drawn plate
``/plate/lattice``                         optional LineStrips3D: the vortex-lattice plate panels (z = 0)
``/recording``                             TextDocument: run, source, exaggeration, mesh rate, notes
``/live/spectrum/...``                     ``daq monitor`` only: the accelerometer's live spectrum and
                                           its dominant frequency and LCO amplitude
=========================================  ==========================================================

One entity for all channels, not one per channel: Rerun stores a row id (16 B), a time (8 B) and a list
offset (4 B) for every row, which cost about 14 B per row after compression, more than the value itself.
The channels share the DAQ's sample clock, so they share the rows, and each plot of the blueprint shows one
of the series (``visible_series``; the others are in its legend, hidden). Measured on the paper campaign's
recording: 11.4 B per sample instead of 18.5 B.

Nothing here needs the physics: the module imports rerun (lazily) and numpy only.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

__all__ = [
    "SUPPORTED_RERUN_LINE", "check_rerun_version", "APPLICATION_ID", "TIMELINE", "time_column", "SENSOR_ROOT", "TUNNEL_ROOT",
    "SENSOR_VOLTS", "SENSOR_PHYSICAL", "EVENTS", "TRUTH_TIP", "PLATE_ROOT", "PLATE_MESH", "PLATE_SENSORS", "PLATE_LATTICE", "RECORDING_DOC",
    "LIVE_ROOT", "LIVE_SPECTRUM", "LIVE_DOMINANT_HZ", "LIVE_LCO_AMPLITUDE", "PHYSICAL", "sensor_entity",
    "physical_entity", "sensor_series_label", "physical_series_label", "sensor_order", "LayoutFacts",
    "build_blueprint",
]

APPLICATION_ID = "vwt-replay"
"""Rerun application id of the replay and the monitor alike: the viewer keeps one layout per application."""

TIMELINE = "sim_time"
"""Name of the simulation-time timeline (a duration timeline, s since the run start)."""

SENSOR_ROOT = "/sensors"
SENSOR_VOLTS = "/sensors/voltage_V"
"""Every DAQ channel's volts: one named series per sensor, in the order of :attr:`LayoutFacts.sensor_series`."""
SENSOR_PHYSICAL = "/sensors/physical"
"""The calibrated channels in physical units: one named series each (:attr:`LayoutFacts.physical_series`)."""
TUNNEL_ROOT = "/tunnel"
EVENTS = "/events"
TRUTH_TIP = "/truth/tip_deflection_m"
PLATE_ROOT = "/plate"
PLATE_MESH = "/plate/mesh"
PLATE_SENSORS = "/plate/sensors"
PLATE_LATTICE = "/plate/lattice"
RECORDING_DOC = "/recording"
LIVE_ROOT = "/live"
LIVE_SPECTRUM = "/live/spectrum/accelerometer_V"
"""The live accelerometer spectrum (``daq monitor``): a BarChart of the one-sided amplitude, V, per bin."""
LIVE_DOMINANT_HZ = "/live/dominant_hz"
LIVE_LCO_AMPLITUDE = "/live/lco_amplitude_V"

#: per sensor name: (entity leaf, plot label) of its calibrated channel
PHYSICAL = {
    "accelerometer": ("velocity_mps", "velocity, m/s (calibrated; AC coupling not undone)"),
    "strain": ("tip_deflection_m", "tip deflection from strain, m (static-load factor)"),
}

#: The Rerun minor line this replay is written and tested for (pyproject.toml pins ``rerun-sdk`` to it). Rerun's
#: Python API and its .rrd format change with each minor release; a viewer opens the files of its own line.
SUPPORTED_RERUN_LINE = "0.46"


def check_rerun_version(version: str | None = None) -> str:
    """Return the installed ``rerun-sdk`` version, or raise if it is not of :data:`SUPPORTED_RERUN_LINE`.

    Parameters
    ----------
    version : str, optional
        The version to check (default: ``rerun.__version__``).

    Raises
    ------
    RuntimeError
        One line naming the installed and the supported version, and the fix.
    """
    if version is None:
        import rerun as rr

        version = str(rr.__version__)
    line = ".".join(version.split(".")[:2])
    if line != SUPPORTED_RERUN_LINE:
        raise RuntimeError(f"rerun-sdk {version} is installed, but this replay is written for Rerun "
                           f"{SUPPORTED_RERUN_LINE}.x (pip install 'rerun-sdk>={SUPPORTED_RERUN_LINE}.1,<0.47')")
    return version


def sensor_entity(name: str) -> str:
    """Entity of the volts of a channel outside :data:`SENSOR_VOLTS` (one that first appeared late)."""
    return f"{SENSOR_ROOT}/{name}/voltage_V"


def physical_entity(name: str) -> str | None:
    """Entity of a late channel in physical units (``None``: the channel has no calibrated form)."""
    return f"{SENSOR_ROOT}/{name}/{PHYSICAL[name][0]}" if name in PHYSICAL else None


def sensor_series_label(name: str) -> str:
    """The series name of a channel's volts (legend of the sensor plots)."""
    return f"{name}, V"


def physical_series_label(name: str) -> str:
    """The series name of a calibrated channel (legend of its physical-units plot)."""
    return PHYSICAL[name][1]


def time_column(t_s: np.ndarray):
    """``rr.TimeColumn`` on :data:`TIMELINE` from simulation times in s.

    The seconds are rounded to the nearest nanosecond here and passed as ``timedelta64[ns]``: Rerun stores
    durations as integer ns and truncates float seconds (0.33 s would become 329999999 ns).
    """
    import rerun as rr

    ns = np.rint(np.asarray(t_s, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


class LayoutFacts(Protocol):
    """What the blueprint needs to know of a run (a :class:`viewer.replay.log.ReplaySummary` is one)."""

    sensor_samples: dict[str, int]
    sensor_series: list[str]
    calibrated: list[str]
    physical_series: list[str]
    state_rows: int
    truth_samples: int
    exaggeration: float
    plate_bounds_m: tuple[float, float, float, float] | None

    @property
    def has_mesh(self) -> bool: ...


def build_blueprint(summary: LayoutFacts, live: bool = False):
    """The layout the viewer opens on: plate (3D), sensor plots, tunnel state, event log.

    The viewer's play state is not part of a Rerun 0.46 blueprint (``TimePanel(play_state=...)`` was removed;
    the play state is now a live-viewer control, ``rerun.Viewer.set_time(play_state=...)``), so a file opens
    with the viewer's default: playing from the start (a live stream follows its newest data).

    Left: the deforming plate (when the truth channel was recorded), the truth tip deflection and the
    event log; right: one plot per sensor (tabs V / physical units when calibrated), tunnel speed (set
    and actual), angle of attack and run state. The time panel is on the simulation-time timeline.
    ``live``: the accelerometer plot is a tab beside the live spectrum and its dominant frequency and
    LCO amplitude (``daq monitor``).
    """
    import rerun.blueprint as rrb

    left: list[Any] = []
    if summary.has_mesh:
        left.append(rrb.Spatial3DView(origin=PLATE_ROOT, name=f"Plate (deflection x{summary.exaggeration:g})",
                                      eye_controls=_plate_eye(summary.plate_bounds_m)))
    if summary.truth_samples:
        left.append(rrb.TimeSeriesView(origin=TRUTH_TIP, name="Tip deflection, truth (m)"))
    left.append(rrb.TextLogView(origin=EVENTS, name="Events and alarms"))
    left.append(rrb.TextDocumentView(origin=RECORDING_DOC, name="Recording"))
    right: list[Any] = []
    order = sorted(summary.sensor_samples, key=sensor_order)
    for name in order:
        views = []
        if name not in getattr(summary, "physical_only", ()):
            views.append(_channel_view(name, f"{name} (V)", SENSOR_VOLTS, summary.sensor_series, sensor_entity(name)))
        if name in summary.calibrated:
            views.append(_channel_view(name, f"{name}: {PHYSICAL[name][1]}", SENSOR_PHYSICAL,
                                       summary.physical_series, physical_entity(name)))
        if live and name == "accelerometer":
            views.append(rrb.Vertical(
                rrb.BarChartView(origin=LIVE_SPECTRUM, name="accelerometer spectrum, live (V per bin)"),
                rrb.TimeSeriesView(origin=LIVE_ROOT, contents=[LIVE_DOMINANT_HZ, LIVE_LCO_AMPLITUDE],
                                   name="dominant frequency (Hz), LCO amplitude (V)"), row_shares=[2, 1]))
        right.append(views[0] if len(views) == 1 else rrb.Tabs(*views, active_tab=len(views) - 1 if live else None))
    if summary.state_rows:
        right.append(rrb.TimeSeriesView(origin=f"{TUNNEL_ROOT}/speed", name="Tunnel speed, set and actual (m/s)"))
        right.append(rrb.TimeSeriesView(origin=TUNNEL_ROOT, contents=[f"{TUNNEL_ROOT}/alpha_deg",
                                                                       f"{TUNNEL_ROOT}/run_state"],
                                        name="Angle of attack (deg), run state"))
    left_shares = [4 if summary.has_mesh else 0, 1 if summary.truth_samples else 0, 2, 1]
    left_shares = [s for s in left_shares if s]
    columns = [rrb.Vertical(*left, row_shares=left_shares)]
    if right:
        columns.append(rrb.Vertical(*right))
    return rrb.Blueprint(rrb.Horizontal(*columns, column_shares=[3, 2][:len(columns)]),
                         rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"), rrb.BlueprintPanel(state="collapsed"),
                         collapse_panels=False)


def sensor_order(name: str) -> tuple[int, str]:
    """Sort key of the sensor channels: accelerometer, strain, then the others by name."""
    return {"accelerometer": 0, "strain": 1}.get(name, 2), name


def _channel_view(name: str, title: str, shared_entity: str, series: list[str], own_entity: str | None):
    """One channel's plot: its series of ``shared_entity`` (the others hidden), or its own entity."""
    import rerun as rr
    import rerun.blueprint as rrb

    if name in series:
        visible = [n == name for n in series]
        return rrb.TimeSeriesView(origin=shared_entity, name=title,
                                  overrides={shared_entity: rr.SeriesLines.from_fields(visible_series=visible)})
    return rrb.TimeSeriesView(origin=own_entity, name=title)


def _plate_eye(bounds_m):
    """A 3D camera that frames the plate: from upstream, outboard of the root and above."""
    import rerun.blueprint as rrb

    x0, x1, y0, y1 = bounds_m
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    size = max(x1 - x0, y1 - y0)
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=centre + size * np.array([-0.5, -1.0, 0.7]),
                             look_target=centre, eye_up=[0.0, 0.0, 1.0])
