"""The rig simulation of the tunnel node (pure, no Zenoh): instruments against the truth, fixtures, protection,
command refusals, determinism, added mass, and the turbulence response of the plate below flutter."""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from tunnel_sim.aeroelastic.options.build import build_setup
from tunnel_sim.aeroelastic.model.roots import roots_at_speed
from tunnel_sim.aeroelastic.marchers.marching import NewtonDivergence
from tunnel_sim.config import (AccelerometerConfig, InstrumentsConfig, ProtectionConfig, SimConfig)
from tunnel_sim.rig.added_mass import loaded_model
from tunnel_sim.rig.simulation import CommandRefused, RigSimulation
from tunnel_sim.rig.fixtures import solve_static_tip_load
from tunnel_sim.rig.instruments import gauge_strain_from_modal, lsb_v, strain_from_quarter_bridge


@pytest.fixture(scope="module")
def base_setup():
    return build_setup(SimConfig())


def quiet_cfg(turbulence: float = 0.005, **sections) -> SimConfig:
    """Noise, drift and AC coupling off: the sensors are deterministic functions of the truth."""
    cfg = SimConfig()
    inst = InstrumentsConfig(
        accelerometer=dataclasses.replace(cfg.instruments.accelerometer, noise_v_rms=0.0, highpass_hz=0.0),
        strain_gauge=dataclasses.replace(cfg.instruments.strain_gauge, noise_v_rms=0.0, drift_v_per_s=0.0),
        daq=cfg.instruments.daq)
    tunnel = dataclasses.replace(cfg.tunnel, turbulence=dataclasses.replace(cfg.tunnel.turbulence, intensity=turbulence))
    return cfg.replace(instruments=inst, tunnel=tunnel, **sections)


def make_sim(base_setup, cfg: SimConfig, seed: int = 1) -> RigSimulation:
    # Only rig sections differ from the setup's configuration: the structure and lattice are shared.
    return RigSimulation(dataclasses.replace(base_setup, cfg=cfg), seed)


def run_blocks(sim: RigSimulation, n: int):
    return [sim.step_block() for _ in range(n)]


def test_accelerometer_and_strain_read_the_truth(base_setup):
    cfg = quiet_cfg(turbulence=0.01)
    sim = make_sim(base_setup, cfg)
    sim.set_alpha(1.0)
    while sim.mount_moving:  # the mount turns with the tunnel off, then the fan starts
        sim.step_block()
    sim.set_speed(25.0)
    sim.start()
    blocks = run_blocks(sim, 12)
    daq = cfg.instruments.daq
    acc, sg = cfg.instruments.accelerometer, cfg.instruments.strain_gauge
    dec = sim._truth_decim
    v_err, eps_err, v_scale, eps_scale = [], [], [], []
    for b in blocks:
        volts = {s.channel: s.volts.astype(float) for s in b.sensors}
        v_truth = b.truth.qdot_modal @ sim.phi_accelerometer  # plate normal velocity at the sensor, m/s
        v_meas = volts["accelerometer"][::dec] / acc.sensitivity_v_per_mps
        v_err.append(np.max(np.abs(v_meas - v_truth)))
        v_scale.append(np.max(np.abs(v_truth)))
        eps_truth = gauge_strain_from_modal(b.truth.q_modal, sim.gauge_curvatures, cfg.material.thickness_m,
                                            math.radians(sg.angle_deg))
        ratio = volts["strain"][::dec] / (sg.amplifier_gain * sg.bridge_excitation_v)
        eps_meas = strain_from_quarter_bridge(ratio, sg.gauge_factor)
        eps_err.append(np.max(np.abs(eps_meas - eps_truth)))
        eps_scale.append(np.max(np.abs(eps_truth)))
    lsb = lsb_v(daq)
    # Quantisation is the only difference: half an LSB in volts.
    assert max(v_err) <= 0.5 * lsb / acc.sensitivity_v_per_mps * 1.001
    eps_per_volt = 4.0 / (sg.gauge_factor * sg.amplifier_gain * sg.bridge_excitation_v)
    assert max(eps_err) <= 0.5 * lsb * eps_per_volt * 1.01
    # ... and the signals are far above it (the test would catch a wrong mode or sign).
    assert max(v_scale) > 30 * lsb / acc.sensitivity_v_per_mps
    assert max(eps_scale) > 100 * lsb * eps_per_volt


def test_piston_calibration_reads_set_motion_and_event_has_no_sensitivity(base_setup):
    cfg = quiet_cfg()
    sim = make_sim(base_setup, cfg)
    sim.step_block()
    sim.calibrate_accelerometer(1e-3, 10.0)
    events = sim.take_events()
    cal = [e for e in events if e.kind == "calibration"]
    assert len(cal) == 1 and cal[0].payload["fixture"] == "piston"
    assert cal[0].payload["displacement_amplitude_m"] == 1e-3 and cal[0].payload["frequency_hz"] == 10.0
    assert cal[0].payload["start_time_s"] == pytest.approx(0.1)
    assert not any("sensitivity" in k for k in cal[0].payload)
    blocks = run_blocks(sim, 5)
    t = np.concatenate([b.sensors[0].t0_s + np.arange(b.sensors[0].volts.size) / sim.fs_hz for b in blocks])
    v = np.concatenate([b.sensors[0].volts for b in blocks]).astype(float)
    expected = cfg.instruments.accelerometer.sensitivity_v_per_mps * 2 * np.pi * 10.0 * 1e-3 * np.cos(2 * np.pi * 10.0 * (t - 0.1))
    assert np.max(np.abs(v - expected)) <= 0.5 * lsb_v(cfg.instruments.daq) * 1.001
    with pytest.raises(CommandRefused, match="calibration is in progress"):
        sim.start()
    sim.calibrate_end()
    assert sim.run_state == "idle"


def test_static_load_holds_the_tip_and_release_rings_down(base_setup):
    cfg = quiet_cfg()
    sim = make_sim(base_setup, cfg)
    sim.step_block()
    w_set = 0.01
    sim.calibrate_strain(w_set)
    ev = [e for e in sim.take_events() if e.kind == "calibration"][0]
    assert ev.payload["fixture"] == "static_load" and ev.payload["tip_deflection_m"] == w_set and ev.payload["load_n"] > 0
    held = run_blocks(sim, 3)
    for b in held:
        np.testing.assert_allclose(b.truth.tip_deflection_m, w_set, rtol=1e-10)
    # Linear static check: the load F gives a tip deflection F * sum(phi_tip^2 / omega^2) up to the cubic stiffening.
    st = base_setup.structure
    q_lin, f_lin = solve_static_tip_load(w_set, st.omega_rad_s, base_setup.tip_mode_values)
    assert ev.payload["load_n"] >= f_lin * 0.999  # the von Karman force stiffens: more load for the same tip
    sim.calibrate_end()
    rel = [e for e in sim.take_events() if e.kind == "calibration"]
    assert rel and rel[0].payload == {"fixture": "static_load", "tip_deflection_m": 0.0, "load_n": 0.0}
    free = run_blocks(sim, 10)
    tip = np.concatenate([b.truth.tip_deflection_m for b in free])
    assert tip[0] == pytest.approx(w_set, rel=1e-6)  # released from the held shape, at rest
    # Free decay in still air: oscillates about zero at about the first natural frequency, decaying.
    crossings = np.flatnonzero(np.diff(np.sign(tip)) != 0)
    f_est = 0.5 * (crossings.size - 1) / ((crossings[-1] - crossings[0]) / 200.0)
    assert f_est == pytest.approx(st.frequencies_hz[0], rel=0.05)
    assert np.max(np.abs(tip[-100:])) < np.max(np.abs(tip[:100]))


def test_refused_commands_change_nothing(base_setup):
    sim = make_sim(base_setup, quiet_cfg())
    before = sim.status()
    for call, match in [
        (lambda: sim.set_speed(75.0), "outside the allowed range"),
        (lambda: sim.set_speed(float("nan")), "finite"),
        (lambda: sim.set_alpha(4.5), "outside the allowed range"),
        (lambda: sim.stop(), "not running"),
        (lambda: sim.calibrate_end(), "no calibration"),
        (lambda: sim.calibrate_accelerometer(0.0, 10.0), "amplitude"),
        (lambda: sim.calibrate_accelerometer(1e-3, 1500.0), "Nyquist"),
        (lambda: sim.calibrate_strain(1.0), "protection limit"),
    ]:
        with pytest.raises(CommandRefused, match=match):
            call()
    assert sim.status() == before
    assert sim.take_events()[0].kind == "run_start"
    sim.set_speed(20.0)
    sim.start()
    with pytest.raises(CommandRefused, match="already running"):
        sim.start()
    with pytest.raises(CommandRefused, match="tunnel is running"):
        sim.calibrate_strain(0.01)


def test_same_seed_same_output_different_seed_different(base_setup):
    cfg = quiet_cfg(turbulence=0.01)

    def record(seed):
        sim = make_sim(base_setup, cfg, seed)
        sim.set_speed(30.0)
        sim.start()
        out = run_blocks(sim, 4)
        sim.set_speed(35.0)
        out += run_blocks(sim, 3)
        return np.concatenate([b.truth.q_modal for b in out]), np.concatenate([b.sensors[1].volts for b in out])

    q1, s1 = record(3)
    q2, s2 = record(3)
    q3, _ = record(4)
    assert np.array_equal(q1, q2) and np.array_equal(s1, s2)
    assert not np.allclose(q1, q3)


def test_turbulence_pages_computed_ahead_on_a_thread_give_the_same_rig_bit_for_bit(base_setup):
    # the node computes the turbulence's next page on a second thread: a flight, a stretch with the tunnel off
    # (the field advanced unread, a jump past what was made) and a restart take pages ahead and skip some
    cfg = SimConfig()  # the default rig: both components, spanwise isotropic, sensor noise on

    def record(prefetch: bool):
        sim = make_sim(base_setup, cfg, seed=5)
        out = []
        with ThreadPoolExecutor(max_workers=1) as pages:
            if prefetch:
                sim.prefetch_turbulence_with(pages)
            sim.set_speed(40.0)
            sim.start()
            out += run_blocks(sim, 60)
            sim.stop()
            out += run_blocks(sim, 60)
            sim.start()
            out += run_blocks(sim, 60)
        taken = sum(st.pages_taken_ahead for st in sim.gust._streams.values())
        return (np.concatenate([b.truth.q_modal for b in out]),
                np.concatenate([np.concatenate([s.volts for s in b.sensors]) for b in out]), taken)

    q_in_place, volts_in_place, none_taken = record(False)
    q_ahead, volts_ahead, taken = record(True)
    assert none_taken == 0 and taken > 0
    assert np.array_equal(q_in_place, q_ahead) and np.array_equal(volts_in_place, volts_ahead)


def test_protection_trips_on_divergence_and_keeps_stepping(base_setup, monkeypatch):
    sim = make_sim(base_setup, quiet_cfg())
    sim.set_speed(30.0)
    sim.start()
    run_blocks(sim, 3)
    real_advance = sim.stepper.advance
    calls = {"n": 0}

    def diverging(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 1:
            raise NewtonDivergence("Newton did not converge at t = 0.31 s (forced by the test)")
        return real_advance(*args, **kwargs)

    monkeypatch.setattr(sim.stepper, "advance", diverging)
    out = run_blocks(sim, 3)
    alarms = [e for b in out for e in b.events if e.kind == "alarm"]
    assert len(alarms) == 1 and "diverged" in alarms[0].text
    assert out[0].t0_s <= alarms[0].t_s < out[0].t0_s + sim.block_duration_s  # stamped when it happened
    assert sim.run_state == "alarm" and sim.speed_set_mps == 0.0
    assert all(np.all(np.isfinite(s.volts)) for b in out for s in b.sensors)
    # Held at rest until acknowledged; the fan spins down.
    assert np.all(out[-1].truth.q_modal == 0.0)
    assert out[-1].truth.speed_mps[-1] < out[0].truth.speed_mps[0]
    with pytest.raises(CommandRefused, match="alarm"):
        sim.start()
    sim.stop()
    sim.set_speed(20.0)
    sim.start()
    assert sim.run_state == "running"
    run_blocks(sim, 2)


def test_protection_trips_on_out_of_range_response(base_setup):
    cfg = quiet_cfg(protection=ProtectionConfig(max_tip_deflection_over_h=0.5))
    sim = make_sim(base_setup, cfg)
    sim.set_alpha(3.0)
    while sim.mount_moving:  # the mount turns with the tunnel off, then the fan starts
        sim.step_block()
    sim.set_speed(40.0)
    sim.start()
    events = []
    for _ in range(40):
        events += sim.step_block().events
        if sim.run_state == "alarm":
            break
    alarm = [e for e in events if e.kind == "alarm"]
    assert alarm and "exceeds the limit of 0.5 thicknesses" in alarm[0].text
    limit = 0.5 * cfg.material.thickness_m
    # Nothing beyond the limit was ever emitted on the truth channel.
    more = run_blocks(sim, 2)
    assert all(np.all(np.abs(b.truth.tip_deflection_m) <= limit) for b in more)


def test_added_mass_reorthonormalised_model(base_setup):
    model = base_setup.model("full")
    acc = AccelerometerConfig()
    phi = base_setup.structure.evaluate(np.array([[acc.x_m, acc.y_m]])).w[0]
    m = 0.005
    loaded, x = loaded_model(model, m, phi)
    mass = np.eye(phi.size) + m * np.outer(phi, phi)
    np.testing.assert_allclose(x.T @ mass @ x, np.eye(phi.size), atol=1e-10)
    np.testing.assert_allclose(x.T @ np.diag(model.structure.omega_rad_s**2) @ x,
                               np.diag(loaded.structure.omega_rad_s**2), rtol=1e-10, atol=1e-6)
    # A mass lowers every frequency; the Rayleigh quotient of the unloaded first mode is an upper bound of the
    # loaded first frequency, and close to it (the other modes add little to the first).
    assert np.all(loaded.structure.omega_rad_s <= model.structure.omega_rad_s * (1 + 1e-12))
    rayleigh = model.structure.omega_rad_s[0] / math.sqrt(1 + m * phi[0] ** 2)
    assert loaded.structure.omega_rad_s[0] <= rayleigh * (1 + 1e-12)
    assert loaded.structure.omega_rad_s[0] == pytest.approx(rayleigh, rel=0.01)
    # The cubic force transforms as a covector: X^T f(X p) == f'(p).
    p = np.linspace(-1, 1, phi.size) * 1e-3
    np.testing.assert_allclose(loaded.structure.nonlinear_force(p), x.T @ model.structure.nonlinear_force(x @ p),
                               rtol=1e-9, atol=1e-12)


def test_turbulence_response_peaks_at_lightly_damped_aeroelastic_modes(base_setup, tmp_path):
    """Below flutter (alpha0 = 0, 40 m/s) the plate's response to turbulence peaks at its lightly damped root.

    At 40 m/s the structural roots below 60 Hz are 11.9 Hz (zeta 0.36: bending, heavily damped by the air, a
    broad hump), 24.8 Hz (zeta 0.03: the branch that flutters) and 35.5 Hz (zeta 0.11, no clear peak).

    The intensity is 0.1 %: at 1 % the response reaches ~4 plate thicknesses rms and the von Karman hardening
    moves the peak ~1.6 Hz above the linear root, which is physics, not a defect, but not what this test checks.
    The spectrum is that of the accelerometer (noise and AC coupling off), i.e. the velocity at the sensor.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.signal import welch

    cfg = quiet_cfg(turbulence=0.001)
    cfg = cfg.replace(tunnel=dataclasses.replace(cfg.tunnel, fan_time_constant_s=0.0))
    sim = make_sim(base_setup, cfg, seed=5)
    u = 40.0
    sim.set_speed(u)
    sim.start()
    blocks = run_blocks(sim, 130)  # 13 s; the first second is the start-up transient
    volts = np.concatenate([b.sensors[0].volts for b in blocks[10:]]).astype(float)
    velocity = volts / cfg.instruments.accelerometer.sensitivity_v_per_mps
    nper = 2048
    f, psd = welch(velocity, fs=sim.fs_hz, nperseg=nper)
    resolution = sim.fs_hz / nper
    roots = roots_at_speed(sim.model, u)
    lam = roots.lam[roots.structural]
    f_ae = lam.imag / (2 * np.pi)
    zeta = -lam.real / np.abs(lam)
    band = (f_ae > 3.0) & (f_ae < 60.0)
    light = np.flatnonzero(band & (zeta < 0.05))
    assert light.size >= 1  # the flutter-prone branch of the delta plate at 40 m/s (zeta ~ 0.03)
    sel = (f > 3.0) & (f < 60.0)
    fb, pb = f[sel], psd[sel]
    is_peak = np.flatnonzero((pb[1:-1] > pb[:-2]) & (pb[1:-1] > pb[2:])) + 1
    peak_f = fb[is_peak]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(f, psd, label="velocity at the accelerometer")
    for fa, z in zip(f_ae[band], zeta[band]):
        ax.axvline(fa, color="r", ls="--", lw=0.8)
        ax.text(fa, psd[sel].max(), f" {z:.2f}", color="r", fontsize=7, va="top")
    ax.set(xlabel="frequency (Hz)", ylabel="PSD ((m/s)^2/Hz)", xlim=(0, 80),
           title=f"turbulence response, {u:g} m/s, alpha0 = 0\n(dashed: aeroelastic roots with damping ratio)")
    ax.legend()
    out = tmp_path / "turbulence_response.png"
    fig.savefig(out, dpi=100)
    plt.close(fig)
    assert out.stat().st_size > 1000
    # The lightly damped root has a spectral peak within 2 bins, and it is the largest peak of the response.
    for i in light:
        assert np.min(np.abs(peak_f - f_ae[i])) <= 2 * resolution, (f_ae[i], zeta[i], peak_f)
    top = fb[np.argmax(pb)]
    least = light[np.argmin(zeta[light])]
    assert abs(top - f_ae[least]) <= 1.5 * resolution, (top, f_ae[least])
