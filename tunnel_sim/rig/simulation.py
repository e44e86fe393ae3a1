"""The rig simulation: tunnel + aeroelastic model + instruments + fixtures + protection, stepped in DAQ blocks.

Pure and deterministic: no I/O, no wall clock, no threads. Given the configuration, the seed and the sequence
of commands with the block boundary at which each is applied, every output (sensor, truth, state and event
data) is a function of those alone. The Zenoh node (:mod:`tunnel_sim.node.node`) wraps it: it applies the
commands it receives between two blocks and publishes what :meth:`RigSimulation.step_block` returns, either as
fast as possible or paced to the wall clock; the outputs are the same bytes either way.

Time and blocks
---------------
The DAQ clock is fixed (``fs``, 2 kHz); block ``k`` holds DAQ samples ``k N .. k N + N - 1`` (``N`` =
``instruments.daq.block_samples``), at ``t_j = j / fs``. Commands take effect at block boundaries
``t = k N / fs``. Inside a block the aeroelastic stepper marches in chunks of aerodynamic steps ``dt = d / U``
at the fan speed at the chunk's start; a chunk ends when the lagged fan has moved by one speed quantum
(``node.speed_quantum_mps``) or when the DAQ samples of the block are covered. The fan is integrated exactly
(closed form) over every chunk, and the frozen gust field advances one sample per aerodynamic step. The
resampler turns the aero states into DAQ samples (cubic Hermite); samples past the block end are kept for the
next block.

Run states
----------
``idle`` (start: tunnel off) -> ``running`` (fan follows the set point) -> ``stopped`` (fan set to zero, the
plate keeps responding while the fan spins down) -> ``running`` ... ; ``calibrating`` (a fixture is on: only
with the tunnel off); ``alarm`` (protection tripped: fan to zero, the plate reset to rest and held there, in
still air, until the operator acknowledges with ``stop``). Commands that do not fit the state are refused with
:class:`CommandRefused` and change nothing.

Calibration fixtures
--------------------
- Piston (``calibrate_accelerometer``): the accelerometer is off the wing and reads the piston's motion
  ``z = Z sin(2 pi f (t - t0))`` from the boundary ``t0`` on; the event carries Z, f and t0, never the true
  sensitivity.
- Static load (``calibrate_strain``): a tip point load holds the plate at the set tip deflection (nonlinear
  static solution); the strain gauge reads it. The plate is held (no dynamics) until ``calibrate_end``
  releases it from that shape at rest, so the strain record shows the release's free decay. The event
  carries the set deflection and the load; the release is a static-load event with zero deflection.

Added mass: see :mod:`tunnel_sim.rig.added_mass`. The per-block outputs: :mod:`tunnel_sim.rig.blocks`. The
run states, the operator's commands and the protection trip: :mod:`tunnel_sim.rig.control` (this module: the
state they act on and the stepping).
"""

from __future__ import annotations

import math
from concurrent.futures import Executor
from typing import Any

import numpy as np

from tunnel_sim.aeroelastic.options.build import AeroelasticSetup
from tunnel_sim.aeroelastic.marchers.marching import MarchState, NewtonDivergence
from tunnel_sim.aeroelastic.marchers.stepper import AeroelasticStepper
from tunnel_sim.aeroelastic.model.system import AeroelasticModel
from tunnel_sim.arrays import Array
from tunnel_sim.config import SimConfig
from tunnel_sim.rig.added_mass import loaded_model
from tunnel_sim.rig.blocks import BlockOutput, EventData, SensorBlockData, StateData, TruthBlockData
from tunnel_sim.rig.control import RUN_STATES, CommandRefused, RigControl
from tunnel_sim.rig.fan import fan_lag_speeds, fan_step

_ALPHA_STEP_DEG = 0.02
"""Largest change of the mount's angle over one marching chunk while it slews, deg (each chunk is marched at its
mid-chunk angle, so the angle the model sees is within 0.01 deg of the linear slew)."""
from tunnel_sim.rig.fixtures import PistonSetting, modal_data_from_model
from tunnel_sim.rig.instruments import Accelerometer, StrainGauge, digitise, gauge_strain_from_modal, lsb_v
from tunnel_sim.rig.protection import check_state
from tunnel_sim.rig.resample import DaqResampler
from tunnel_sim.rig.turbulence import FrozenGustField

__all__ = ["RUN_STATES", "CommandRefused", "RigSimulation"]


_SENSOR_KINDS = {"accelerometer": "velocity_accelerometer", "strain": "strain_gauge"}


class RigSimulation(RigControl):
    """The virtual rig, advanced one DAQ block at a time; commands between blocks.

    Parameters
    ----------
    setup : AeroelasticSetup
        Structure, lattice and models of ``setup.cfg`` (built once: :func:`tunnel_sim.aeroelastic.options.build.build_setup`).
    seed : int
        Seed of the turbulence and the sensors' noise (>= 0).
    aero_model : str, optional
        ``"full"`` or ``"rom"``; default ``cfg.node.aero_model``.
    model : AeroelasticModel, optional
        Use this model instead of ``setup.model(aero_model)`` (tests: e.g. a damping change).

    Attributes
    ----------
    cfg : SimConfig
    run_state : str
        One of :data:`RUN_STATES`.
    block_index : int
        Index of the next block to produce.
    finished : bool
        True after ``end_run``.
    """

    def __init__(self, setup: AeroelasticSetup, seed: int, aero_model: str | None = None,
                 model: AeroelasticModel | None = None) -> None:
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"rig: seed must be a non-negative integer, got {seed!r}")
        cfg: SimConfig = setup.cfg
        self.cfg = cfg
        self.setup = setup
        self.seed = int(seed)
        daq = cfg.instruments.daq
        self.fs_hz = float(daq.sample_rate_hz)
        self.block_samples = int(daq.block_samples)
        self.block_duration_s = self.block_samples / self.fs_hz
        self._truth_decim = _whole(self.fs_hz / cfg.node.truth_rate_hz, "node.truth_rate_hz must divide the DAQ rate")
        if self.block_samples % self._truth_decim:
            raise ValueError(f"rig: a DAQ block of {self.block_samples} samples is not a whole number of truth "
                             f"periods ({self._truth_decim} samples)")
        # States at every DAQ index that is a multiple of the state period: zero, one or more per block.
        self._state_decim = _whole(self.fs_hz / cfg.node.state_rate_hz, "node.state_rate_hz must divide the DAQ rate")
        self.aero_model = cfg.node.aero_model if aero_model is None else aero_model
        base = setup.model(self.aero_model) if model is None else model
        if base.aero_options is not None:  # the vortex lift flies; the geometric options are refused in one line
            base.aero_options.require_compiled_march("the tunnel node")
        structure = setup.structure
        acc, sg = cfg.instruments.accelerometer, cfg.instruments.strain_gauge
        shapes = structure.evaluate(np.array([[acc.x_m, acc.y_m], [sg.x_m, sg.y_m]]))
        self.phi_accelerometer = shapes.w[0].copy()
        self.gauge_curvatures = np.vstack([shapes.d2w_dx2[1], shapes.d2w_dy2[1], shapes.d2w_dxdy[1]])
        self.tip_mode_values = np.asarray(setup.tip_mode_values, dtype=float)
        self.model, self.basis = loaded_model(base, acc.added_mass_kg, self.phi_accelerometer)
        self._basis_inv = np.linalg.inv(self.basis)
        self.n_modes = self.model.n_modes
        # The stepper's own grid is fine (0.02 m/s); the node picks the speeds on its coarser grid.
        self.stepper = AeroelasticStepper(self.model, cfg.tunnel.speed_min_running_mps, 0.02)
        ss = np.random.SeedSequence(self.seed)
        s_gust, s_acc, s_strain = (int(c.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1)) for c in ss.spawn(3))
        lat = setup.lattice
        d = lat.grid_step_m
        self.gust = FrozenGustField(cfg.tunnel.turbulence, s_gust, d, x_origin_m=0.75 * d, x_min_m=0.0,
                                    x_max_m=max(v[0] for v in cfg.planform.vertices_m()),
                                    y_origin_m=0.5 * d, y_min_m=0.0, y_max_m=cfg.planform.semi_span_m)
        self.gust_probe = self.gust.probe(lat.collocation_m)
        self.accelerometer = Accelerometer(acc, self.fs_hz, s_acc)
        self.strain_gauge = StrainGauge(sg, self.fs_hz, s_strain)
        self.thickness_m = cfg.material.thickness_m
        self.static_modal = modal_data_from_model(structure, setup.tip_point_m, [sg.x_m, sg.y_m])
        # Run state
        self.run_state = "idle"
        self.speed_set_mps = 0.0
        self.alpha_set_deg = float(min(max(0.0, cfg.mount.alpha_min_deg), cfg.mount.alpha_max_deg))
        self._alpha_from_deg, self._alpha_t0_s = self.alpha_set_deg, 0.0
        self.estop_latched, self.estop_cause = False, ""
        self.fan_speed_mps = 0.0
        self.segment_id = 0
        self.block_index = 0
        self.finished = False
        self._piston: PistonSetting | None = None
        self._static_q: Array | None = None
        self._static_event: dict[str, Any] | None = None
        self._pre_calibration_state = "idle"
        self._events: list[EventData] = []
        self._event_seq = 0
        self._state_seq = 0
        self._rows: dict[str, list[Array]] = {"t": [], "q": [], "qd": [], "u": []}
        self._rows_next = 0  # global DAQ index of the next row to produce
        self._offset = 0  # global DAQ index of the resampler's sample 0
        self._resampler = DaqResampler(self.fs_hz, 0.0, self.n_modes)
        st0 = self.stepper.state
        first = self._resampler.push(np.array([0.0]), (st0.q @ self.basis.T)[None, :], (st0.v @ self.basis.T)[None, :])
        self._collect(first, np.zeros(first.times_s.size))  # DAQ sample 0: the plate at rest
        self.emit("run_start", "run started", {"seed": self.seed, "aero_model": self.aero_model})

    # ------------------------------------------------------------------ stepping
    def _boundary_index(self) -> int:
        return self.block_index * self.block_samples

    def _drop_rows_from(self, index: int) -> None:
        """Forget produced DAQ rows with global index >= ``index``."""
        keep = index - (self._rows_next - self._n_rows())
        if keep < self._n_rows():
            cat = {k: np.concatenate(v) if v else np.empty((0,)) for k, v in self._rows.items()}
            for k in self._rows:
                self._rows[k] = [cat[k][:keep]] if keep > 0 else []
            self._rows_next = index

    def _n_rows(self) -> int:
        return sum(len(t) for t in self._rows["t"])

    def _reseat(self, q: Array, v: Array, index: int) -> None:
        """Restart the plate at state (q, v) (original basis), at rest aerodynamically, at DAQ sample ``index``."""
        self._drop_rows_from(index)
        t = index / self.fs_hz
        p, pv = self._basis_inv @ q, self._basis_inv @ v
        self.stepper.reset()
        self.stepper.state = MarchState(np.zeros(self.model.n_aero_states), p, pv, t)
        self._offset = index
        self._resampler = DaqResampler(self.fs_hz, t, self.n_modes)
        blk = self._resampler.push(np.array([t]), q[None, :], v[None, :])
        self._rows_next = index
        self._collect(blk, np.full(blk.times_s.size, self.fan_speed_mps))

    def _collect(self, blk, speed_rows: Array) -> None:
        """Append the rows of a resampler block with their speeds (shape (m,), m/s)."""
        n = blk.times_s.size
        if n:
            self._rows["t"].append(blk.times_s)
            self._rows["q"].append(blk.q)
            self._rows["qd"].append(blk.qdot)
            self._rows["u"].append(np.asarray(speed_rows, dtype=float).reshape(n))
            self._rows_next = self._offset + blk.first_index + n

    def _march_until(self, need_index: int) -> None:
        """March the aeroelastic model until the DAQ rows up to ``need_index`` (exclusive) exist."""
        cfg = self.cfg
        tau = cfg.tunnel.fan_time_constant_s
        quantum = cfg.node.speed_quantum_mps
        turb = cfg.tunnel.turbulence
        gust_on = turb.intensity > 0.0 and (turb.vertical or turb.streamwise)
        brake_mps2 = cfg.tunnel.estop_deceleration_mps2
        slew = cfg.mount.slew_rate_deg_per_s
        while self._rows_next < need_index:
            st = self.stepper.state
            t = st.t_s
            target = self.fan_target_at(t)  # a protection trip inside the block sets it to zero
            braking = self.fan_braking  # the emergency-stop brake: constant deceleration to zero
            if tau == 0.0 and not braking:
                self.fan_speed_mps = target  # a fan without lag follows at once
            u_now = self.fan_speed_mps
            u_model = 0.0 if self.run_state == "alarm" else self._model_speed(u_now, target, quantum)
            dt = self.stepper.dt_s(u_model)
            t_need = (need_index - 1) / self.fs_hz
            n = max(1, int(math.ceil((t_need - t) / dt - 1e-9)))
            err = abs(u_now - target)
            if braking:
                n = min(n, max(1, int(quantum / brake_mps2 / dt)))
            elif err > 0.5 * quantum and tau > 0.0:
                n = min(n, max(1, int(quantum * tau / err / dt)))
            moving = self.alpha_at(t) != self.alpha_set_deg
            if moving:  # the mount turns: chunks of at most ALPHA_STEP_DEG, each at its mid-chunk angle
                n = min(n, max(1, int(_ALPHA_STEP_DEG / slew / dt)))
            n = min(n, 4096)
            alpha_chunk_deg = self.alpha_at(t + 0.5 * n * dt) if moving else self.alpha_set_deg
            gw = gu = None
            if gust_on and u_model >= self.stepper.min_speed_mps:
                self.gust.advance(1)
                scale = turb.intensity * self.stepper.quantised_speed(u_model)
                gw = self.gust_probe.normalised_block("vertical", n, scale) if turb.vertical else None
                gu = self.gust_probe.normalised_block("streamwise", n, scale) if turb.streamwise else None
                self.gust.advance(n - 1)
            else:
                self.gust.advance(n)
            before = st.copy()
            try:
                res = self.stepper.advance(u_model, math.radians(alpha_chunk_deg), n, gw, gu)
            except NewtonDivergence as exc:
                self.stepper.state = before
                self._trip(f"simulation diverged near t = {t:.4f} s ({exc}); tunnel stopped, plate reset to rest")
                continue
            q_hist = res.q @ self.basis.T
            v_hist = res.v @ self.basis.T
            reason = self._protection(q_hist, v_hist, res.t_s)
            if reason is not None:
                self.stepper.state = before
                self._trip(reason)
                continue
            # Fan: exact over the chunk; the speed at each DAQ row from the closed form.
            blk = self._resampler.push(res.t_s, q_hist, v_hist)
            if braking:
                u_rows = np.maximum(u_now - brake_mps2 * (blk.times_s - t), 0.0)
                self.fan_speed_mps = fan_step(u_now, 0.0, float(res.t_s[-1] - t), 0.0, brake_mps2)
            else:
                if u_now == target or blk.times_s.size == 0:
                    u_rows = np.full(blk.times_s.size, u_now)
                else:
                    u_rows = fan_lag_speeds(u_now, target, blk.times_s - t, tau)
                self.fan_speed_mps = fan_step(u_now, target, float(res.t_s[-1] - t), tau)
            self._collect(blk, u_rows)

    @staticmethod
    def _model_speed(u_now: float, target: float, quantum: float) -> float:
        """Speed the discrete system is built at: the set point once within half a quantum, else the grid."""
        if abs(u_now - target) <= 0.5 * quantum:
            return target
        return round(u_now / quantum) * quantum

    def prefetch_turbulence_with(self, executor: Executor | None) -> None:
        """Compute the turbulence's next pages on ``executor`` while blocks march (None: in the block, as needed).

        The outputs are the same bit for bit (:class:`~tunnel_sim.rig.gust_stream.GustStream`); the executor is
        the caller's (the node's), who shuts it down.
        """
        self.gust.prefetch_with(executor)

    def warm_up(self) -> None:
        """Compile the marcher and build the still-air system on a scratch stepper (state untouched)."""
        scratch = AeroelasticStepper(self.model, self.cfg.tunnel.speed_min_running_mps, self.cfg.node.speed_quantum_mps)
        scratch.advance(0.0, 0.0, 2)
        scratch.advance(max(self.stepper.min_speed_mps, 10.0), 0.0, 2)

    def _protection(self, q_hist: Array, v_hist: Array, t_hist: Array) -> str | None:
        tip = q_hist @ self.tip_mode_values
        # The usual chunk: every value finite (a sum of finite values is finite or overflows, never NaN, and
        # an overflow takes the full check) and the tip inside the limit. Anything else takes the full check.
        limit_m = self.cfg.protection.max_tip_deflection_over_h * self.thickness_m
        if math.isfinite(float(q_hist.sum()) + float(v_hist.sum())) and float(np.abs(tip).max(initial=0.0)) <= limit_m:
            return None
        finite = np.isfinite(q_hist).all(axis=1) & np.isfinite(v_hist).all(axis=1)
        if not finite.all():
            i = int(np.flatnonzero(~finite)[0])
        else:
            i = int(np.argmax(np.abs(tip)))
        return check_state(self.cfg.protection, q_hist[i], v_hist[i], float(tip[i]), self.thickness_m, float(t_hist[i]))

    def _hold_until(self, need_index: int) -> None:
        """Static fixture: the plate held at its static shape; DAQ rows synthesised."""
        tau = self.cfg.tunnel.fan_time_constant_s
        j = np.arange(self._rows_next, need_index)
        t = j / self.fs_hz
        t_from = self._boundary_index() / self.fs_hz
        u0 = self.fan_speed_mps
        u = fan_lag_speeds(u0, 0.0, np.maximum(t - t_from, 0.0), tau)
        self._rows["t"].append(t)
        self._rows["q"].append(np.repeat(self._static_q[None, :], j.size, axis=0))
        self._rows["qd"].append(np.zeros((j.size, self.n_modes)))
        self._rows["u"].append(u)
        self._rows_next = need_index
        t_end = need_index / self.fs_hz
        self.fan_speed_mps = fan_step(u0, 0.0, t_end - t_from, tau)
        # Keep the stepper's clock with the DAQ (the release reseats it anyway).
        self.stepper.state = MarchState(np.zeros(self.model.n_aero_states), self._basis_inv @ self._static_q,
                                        np.zeros(self.n_modes), t_end)

    def step_block(self) -> BlockOutput:
        """Advance one DAQ block and return everything it produced.

        Returns
        -------
        BlockOutput
            Sensor blocks (one per channel), the truth block, the state(s) and the events recorded since
            the last :meth:`take_events` (commands applied at this block's start boundary, protection trips,
            run end), in time order.
        """
        if self.finished:
            raise RuntimeError("rig: the run has ended")
        k = self.block_index
        n_blk = self.block_samples
        j0 = k * n_blk
        need = j0 + n_blk
        if self._static_q is not None:
            self._hold_until(need)
        else:
            self._march_until(need)
        cat = {key: np.concatenate(v) for key, v in self._rows.items()}
        start_global = self._rows_next - cat["t"].size
        i0 = j0 - start_global
        if i0 != 0:
            raise AssertionError(f"rig: DAQ row bookkeeping lost sync ({start_global} != {j0})")
        t, q, qd, u = (cat[key][:n_blk] for key in ("t", "q", "qd", "u"))
        for key in self._rows:
            rest = cat[key][n_blk:]
            self._rows[key] = [rest] if rest.shape[0] else []
        # Sensors
        daq = self.cfg.instruments.daq
        if self._piston is not None:
            v_sensor = self._piston.velocity_mps(t)
        else:
            v_sensor = qd @ self.phi_accelerometer
        strain = gauge_strain_from_modal(q, self.gauge_curvatures, self.thickness_m,
                                         math.radians(self.cfg.instruments.strain_gauge.angle_deg))
        period = 1.0 / self.fs_hz
        sensors = []
        for name, volts in (("accelerometer", self.accelerometer.read(v_sensor)), ("strain", self.strain_gauge.read(strain))):
            dig = digitise(daq, volts)
            sensors.append(SensorBlockData(name, k, j0 * period, period, dig.volts.astype(np.float32), int(dig.clipped.sum())))
        dec = self._truth_decim
        truth = TruthBlockData(k, j0 * period, dec * period, q[::dec].copy(), qd[::dec].copy(),
                               q[::dec] @ self.tip_mode_values, u[::dec].copy())
        states = []
        turb = self.cfg.tunnel.turbulence
        first_state = (-j0) % self._state_decim
        for i in range(first_state, n_blk, self._state_decim):
            t_state = (j0 + i) * period
            states.append(StateData(self._state_seq, t_state, self.speed_set_mps, float(u[i]), self.alpha_at(t_state),
                                    self.cfg.flow.air_density_kg_m3, turb.intensity, turb.length_scale_m, turb.spectrum,
                                    self.run_state, self.segment_id, self.estop_latched, self.estop_cause))
            self._state_seq += 1
        self.block_index += 1
        return BlockOutput(k, j0 * period, sensors, truth, states, self.take_events())

    # ------------------------------------------------------------------ run description
    def instruments(self) -> list[dict[str, Any]]:
        """The instruments for RunInfo: name, kind, position (m), unit, rate (Hz), description."""
        acc, sg, daq = self.cfg.instruments.accelerometer, self.cfg.instruments.strain_gauge, self.cfg.instruments.daq
        return [
            {"name": "accelerometer", "kind": _SENSOR_KINDS["accelerometer"], "x_m": acc.x_m, "y_m": acc.y_m,
             "unit": "V", "sample_rate_hz": self.fs_hz,
             "description": f"velocity-mode accelerometer, AC coupled at {acc.highpass_hz:g} Hz, +/-{daq.range_v:g} V "
                            f"{daq.bits}-bit (LSB {lsb_v(daq):.3g} V); sensitivity unknown: calibrate with the piston"},
            {"name": "strain", "kind": _SENSOR_KINDS["strain"], "x_m": sg.x_m, "y_m": sg.y_m, "unit": "V",
             "sample_rate_hz": self.fs_hz,
             "description": f"root strain gauge at {sg.angle_deg:g} deg from x, quarter bridge, amplifier; "
                            "calibrate with the static tip load"},
        ]

    def model_summary(self) -> dict[str, Any]:
        """Further model facts for RunInfo (JSON-ready, SI units in the keys)."""
        return {
            "aero_model": self.aero_model,
            "n_aero_states": int(self.model.n_aero_states),
            "grid_step_m": float(self.model.grid_step_m),
            "tip_point_m": [float(v) for v in self.setup.tip_point_m],
            "added_mass_kg": float(self.cfg.instruments.accelerometer.added_mass_kg),
            "loaded_frequencies_hz": [float(w / (2 * math.pi)) for w in self.model.structure.omega_rad_s],
            "truth_rate_hz": self.fs_hz / self._truth_decim,
            "block_samples": self.block_samples,
            "q_modal_basis": "structural model's mass-normalised in-vacuo modes (unloaded plate)",
        }


def _whole(ratio: float, message: str) -> int:
    r = int(round(ratio))
    if r < 1 or abs(ratio - r) > 1e-9 * max(1.0, ratio):
        raise ValueError(f"rig: {message} (ratio {ratio:g})")
    return r
