"""The deforming plate in Rerun: the drawn mesh rebuilt from a run's RunInfo, and its frames from the truth.

The structural model is rebuilt from the RunInfo's configuration (:func:`plate_from_run_info`, the
physics: this module sits in the top layer with :mod:`viewer.replay.convert` and :mod:`viewer.monitor.live`); a frame is
``(x, y, exaggeration * w)`` with ``w = vertex_w @ q_modal`` and the vertex colour the TRUE deflection on a
diverging map (blue down, white 0, red up) saturating at a given scale (:func:`send_plate_frames`).

Frame: the project's (x streamwise from the root apex, y spanwise, z up), metres.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from viewer.replay.layout import PLATE_LATTICE, PLATE_MESH, PLATE_ROOT, PLATE_SENSORS, time_column

__all__ = ["DEFAULT_MESH_RATE_HZ", "mesh_decimation_stride", "plate_vertex_positions", "deflection_colors",
           "PlateView", "plate_from_run_info", "default_display_divisions", "display_mesh", "log_plate_static",
           "max_deflection_m", "send_plate_frames", "MESH_BATCH_FRAMES"]

DEFAULT_MESH_RATE_HZ = 100.0
"""Default rate of the drawn plate, Hz: the truth channel (200 Hz by default) is decimated by an integer
stride (every k-th sample, no averaging, so amplitudes are kept). 100 Hz gives 4 frames per cycle of the
LCO at 25 Hz (a rate near 25 Hz would show a 25.3 Hz LCO as a slow 0.3 Hz wave, one near 50 Hz as a
plate flipping between two poses with a 0.3 Hz beat) and about 3 per cycle
of the highest flutter mode (~35 Hz); with the default drawn mesh it costs ~0.02 MB per simulated second.
``--mesh-rate 200`` draws every truth sample."""

MESH_BATCH_FRAMES = 500
"""Frames per ``send_columns`` call of the plate."""

_SENSOR_LIFT_M = 0.002  # the instrument markers ride a hair above the drawn surface so that they show


def mesh_decimation_stride(truth_sample_period_s: float, mesh_rate_hz: float) -> int:
    """Integer stride k >= 1 so that every k-th truth sample gives about ``mesh_rate_hz`` frames/s."""
    return max(1, int(round(1.0 / (truth_sample_period_s * mesh_rate_hz))))


def plate_vertex_positions(mesh_points_m: np.ndarray, vertex_w: np.ndarray, q_modal: np.ndarray,
                           exaggeration: float) -> tuple[np.ndarray, np.ndarray]:
    """Drawn vertex positions of the plate, and the true deflection.

    Parameters
    ----------
    mesh_points_m : ndarray (v, 2)
        Vertex (x, y), m.
    vertex_w : ndarray (v, n_modes)
        Mode shapes at the vertices, m per unit modal coordinate.
    q_modal : ndarray (f, n_modes)
        Modal coordinates of f frames, m sqrt(kg).
    exaggeration : float
        Factor on the drawn deflection.

    Returns
    -------
    positions_m : ndarray (f, v, 3), float32
        ``(x, y, exaggeration * w)``.
    w_m : ndarray (f, v)
        True deflection ``q_modal @ vertex_w.T``, m.
    """
    w_m = np.asarray(q_modal, dtype=float) @ np.asarray(vertex_w, dtype=float).T
    f, v = w_m.shape
    pos = np.empty((f, v, 3), dtype=np.float32)
    pos[:, :, 0] = mesh_points_m[:, 0]
    pos[:, :, 1] = mesh_points_m[:, 1]
    pos[:, :, 2] = exaggeration * w_m
    return pos, w_m


_COOLWARM = np.array([[59, 76, 192], [221, 221, 221], [180, 4, 38]], dtype=float)
_COLOR_LEVELS = 16  # per side: 33 colours from -scale to +scale (a small palette compresses in the .rrd)


def _color_table() -> np.ndarray:
    s = np.arange(-_COLOR_LEVELS, _COLOR_LEVELS + 1) / _COLOR_LEVELS
    a = np.abs(s)[:, None]
    rgb = np.where((s < 0)[:, None], _COOLWARM[1] + a * (_COOLWARM[0] - _COOLWARM[1]),
                   _COOLWARM[1] + a * (_COOLWARM[2] - _COOLWARM[1]))
    out = np.full((s.size, 4), 255, dtype=np.uint8)
    out[:, :3] = np.round(rgb).astype(np.uint8)
    return out


_COLOR_TABLE = _color_table()


def deflection_colors(w_m: np.ndarray, w_scale_m: float) -> np.ndarray:
    """RGBA colours (uint8, shape ``w_m.shape + (4,)``) of deflections on a diverging blue-white-red map.

    ``-w_scale_m`` is blue (59, 76, 192), 0 light grey (221, 221, 221), ``+w_scale_m`` red (180, 4, 38),
    linear in between on 16 levels per side (a palette of 33 colours: steps of 1/16 of the scale); beyond the scale the colour saturates. A zero scale (a
    plate at rest) gives grey everywhere.
    """
    w = np.asarray(w_m, dtype=float)
    s = np.clip(w / w_scale_m, -1.0, 1.0) if w_scale_m > 0 else np.zeros(w.shape)
    return _COLOR_TABLE[np.rint((s + 1.0) * _COLOR_LEVELS).astype(np.intp)]


@dataclass
class PlateView:
    """The drawn plate of a run.

    Attributes
    ----------
    points_m : ndarray (v, 2)
        Vertex (x, y), m.
    triangles : ndarray (t, 3), uint32
        Vertex indices.
    vertex_w : ndarray (v, n_modes)
        Mode shapes at the vertices, m per unit modal coordinate.
    sensor_names : list of str
    sensor_xy_m : ndarray (s, 2)
        Instrument positions, m.
    sensor_w : ndarray (s, n_modes) or None
        Mode shapes of the drawn surface at the instruments (linear in the triangle), so the markers
        ride on the plate as drawn.
    config : tunnel_sim.config.SimConfig
        The configuration the model was rebuilt from.
    """

    points_m: np.ndarray
    triangles: np.ndarray
    vertex_w: np.ndarray
    sensor_names: list[str]
    sensor_xy_m: np.ndarray
    sensor_w: np.ndarray | None
    config: Any

    @property
    def bounds_m(self) -> tuple[float, float, float, float]:
        """x_min, x_max, y_min, y_max of the drawn mesh, m."""
        p = self.points_m
        return float(p[:, 0].min()), float(p[:, 0].max()), float(p[:, 1].min()), float(p[:, 1].max())

    @property
    def n_vertices(self) -> int:
        return int(self.points_m.shape[0])


def plate_from_run_info(info, truth_modes: int | None, notes: list[str], cache_dir: str | Path | None = None,
                        mesh_divisions: int | None = None) -> PlateView | None:
    """The drawn plate rebuilt from the RunInfo's configuration, or None (with a note in ``notes`` saying why).

    Parameters
    ----------
    info : wire.RunInfo or None
    truth_modes : int or None
        Modes of the truth channel (None: no truth channel, no plate and no note).
    notes : list of str
        Appended to when the plate cannot be drawn.
    cache_dir : path, optional
        Structural-model cache.
    mesh_divisions : int, optional
        Divisions along the root chord of the drawn mesh (see :func:`display_mesh`); ``None``:
        :func:`default_display_divisions`; 0: the structural mesh itself.
    """
    if truth_modes is None:
        return None
    if info is None or not info.config_toml:
        notes.append("the recording has no RunInfo with the configuration: the plate mesh cannot be "
                     "rebuilt (truth shown as the tip-deflection series only)")
        return None
    from tunnel_sim.config_toml import config_from_dict
    from tunnel_sim.structure import load_structural_model

    try:
        cfg = config_from_dict(tomllib.loads(info.config_toml))
    except (tomllib.TOMLDecodeError, ValueError) as exc:
        notes.append(f"the RunInfo configuration does not load ({exc}): no plate mesh")
        return None
    model = load_structural_model(cfg, cache_dir=cache_dir)
    if model.n_modes != truth_modes:
        notes.append(f"the truth channel has {truth_modes} modes but the structural model rebuilt from "
                     f"the RunInfo configuration has {model.n_modes}: no plate mesh")
        return None
    if mesh_divisions is None:
        mesh_divisions = default_display_divisions(cfg.mesh.divisions)
    points, triangles, vertex_w = display_mesh(model, cfg, mesh_divisions)
    names, sxy = _instrument_points(info, cfg)
    return PlateView(points_m=points, triangles=triangles, vertex_w=vertex_w, sensor_names=names, sensor_xy_m=sxy,
                     sensor_w=_on_drawn_surface(points, triangles, vertex_w, sxy) if names else None, config=cfg)


def default_display_divisions(structural_divisions: int) -> int:
    """Divisions of the default drawn mesh: half the structural mesh's (>= 3), so that on the default
    configuration (10 divisions) every drawn vertex is a structural vertex (21 vertices instead of 196).

    Why coarser: the drawn plate is sent per frame (vertex positions and colours), and with 196 vertices it
    is 3/4 of an .rrd (0.18 of 0.24 MB per simulated second at 100 frames/s); the flutter modes that move
    the plate (the first few, bending and torsion) are smooth on 5 divisions, and the deflection at each
    drawn vertex is exact (the mode shapes there), only the surface in between is linear.
    """
    return max(3, int(structural_divisions) // 2)


def display_mesh(model, cfg, divisions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The drawn mesh: points (v, 2) m, triangles (t, 3) uint32, and the mode shapes at its vertices (v, n).

    ``divisions`` > 0: the planform meshed uniformly with that many divisions along the root chord
    (:func:`tunnel_sim.structure.mesh.build_plate_mesh`); the mode shapes at vertices that are structural
    vertices are the model's own vertex values, at the others they are evaluated from the FE basis. 0: the
    structural mesh itself.
    """
    pts = np.asarray(model.mesh_points_m, dtype=float)
    vw = np.asarray(model.vertex_w, dtype=float)
    if divisions == 0:
        return pts, np.asarray(model.mesh_triangles, dtype=np.uint32), vw
    from tunnel_sim.structure import planform_from_config
    from tunnel_sim.structure.mesh import build_plate_mesh

    mesh = build_plate_mesh(planform_from_config(cfg.planform), int(divisions))
    points = np.ascontiguousarray(mesh.p.T, dtype=float)
    d2 = ((points[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
    nearest = np.argmin(d2, axis=1)
    shared = np.sqrt(d2[np.arange(points.shape[0]), nearest]) < 1e-9 * max(1.0, float(np.abs(pts).max()))
    w = np.empty((points.shape[0], vw.shape[1]))
    w[shared] = vw[nearest[shared]]
    if not shared.all():
        w[~shared] = model.evaluate(points[~shared]).w
    return points, np.ascontiguousarray(mesh.t.T, dtype=np.uint32), w


def _on_drawn_surface(points: np.ndarray, triangles: np.ndarray, vertex_w: np.ndarray,
                      xy: np.ndarray) -> np.ndarray:
    """Mode shapes (s, n) of the DRAWN (piecewise linear) surface at the points ``xy (s, 2)``, so that a
    marker rides on the plate as drawn; a point outside every triangle takes its nearest vertex."""
    out = np.empty((xy.shape[0], vertex_w.shape[1]))
    a, b, c = (points[triangles[:, k]] for k in range(3))
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (b[:, 1] - a[:, 1])
    for i, p in enumerate(xy):
        l1 = ((p[0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (c[:, 0] - a[:, 0]) * (p[1] - a[:, 1])) / det
        l2 = ((b[:, 0] - a[:, 0]) * (p[1] - a[:, 1]) - (p[0] - a[:, 0]) * (b[:, 1] - a[:, 1])) / det
        lam = np.stack([1.0 - l1 - l2, l1, l2], axis=1)
        inside = np.nonzero(lam.min(axis=1) >= -1e-9)[0]
        if inside.size:
            t = inside[0]
            out[i] = lam[t] @ vertex_w[triangles[t]]
        else:
            out[i] = vertex_w[int(np.argmin(((points - p) ** 2).sum(axis=1)))]
    return out


def _instrument_points(info, cfg) -> tuple[list[str], np.ndarray]:
    """Names and (x, y) in m of the instruments: the RunInfo's, else the configuration's."""
    names, xy = [], []
    if info is not None and len(info.instruments):
        for ins in info.instruments:
            names.append(ins.name)
            xy.append((ins.x_m, ins.y_m))
    else:
        names = ["accelerometer", "strain"]
        xy = [(cfg.instruments.accelerometer.x_m, cfg.instruments.accelerometer.y_m),
              (cfg.instruments.strain_gauge.x_m, cfg.instruments.strain_gauge.y_m)]
    return names, np.asarray(xy, dtype=float).reshape(-1, 2)


def log_plate_static(rec, plate: PlateView, lattice: bool = False) -> int:
    """The plate's static parts: view coordinates, triangles, instrument labels, optional lattice.

    Returns
    -------
    int
        Lattice panels drawn (0 without ``lattice``).
    """
    import rerun as rr

    rr.log(PLATE_ROOT, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True, recording=rec)
    rr.log(PLATE_MESH, rr.Mesh3D.from_fields(triangle_indices=plate.triangles), static=True, recording=rec)
    n = len(plate.sensor_names)
    if n:
        rr.log(PLATE_SENSORS, rr.Points3D.from_fields(labels=plate.sensor_names, radii=[0.006] * n,
                                                      colors=[[255, 200, 0, 255]] * n, show_labels=True),
               static=True, recording=rec)
    if not lattice:
        return 0
    from tunnel_sim.aero.lattice import build_lattice

    cfg = plate.config
    lat = build_lattice(cfg.planform, cfg.aero)
    corners = np.asarray(lat.panel_corners_m, dtype=float)  # (p, 4, 2)
    strips = [np.column_stack([np.r_[c[:, 0], c[0, 0]], np.r_[c[:, 1], c[0, 1]], np.zeros(5)]) for c in corners]
    rr.log(PLATE_LATTICE, rr.LineStrips3D(strips, radii=0.0006, colors=[[90, 90, 90, 255]]), static=True,
           recording=rec)
    return int(corners.shape[0])


def max_deflection_m(plate: PlateView, q_modal: np.ndarray) -> float:
    """The largest ``|w|`` over the drawn vertices of frames ``q_modal (f, n_modes)``, m (blockwise)."""
    w_max = 0.0
    for i0 in range(0, q_modal.shape[0], MESH_BATCH_FRAMES):
        w_max = max(w_max, float(np.abs(q_modal[i0:i0 + MESH_BATCH_FRAMES] @ plate.vertex_w.T).max(initial=0.0)))
    return w_max


def send_plate_frames(rec, plate: PlateView, t_s: np.ndarray, q_modal: np.ndarray, exaggeration: float,
                      w_scale_m: float) -> None:
    """Send frames of the drawn plate (vertex positions and colours) and the instrument markers.

    Parameters
    ----------
    t_s : ndarray (f,)
        Frame times, s.
    q_modal : ndarray (f, n_modes)
        Modal coordinates of the frames, m sqrt(kg).
    exaggeration : float
        Factor on the drawn deflection.
    w_scale_m : float
        Deflection at which the colour map saturates, m.
    """
    import rerun as rr

    v = plate.n_vertices
    names, sxy = plate.sensor_names, plate.sensor_xy_m
    for i0 in range(0, t_s.size, MESH_BATCH_FRAMES):
        qb, tb = q_modal[i0:i0 + MESH_BATCH_FRAMES], t_s[i0:i0 + MESH_BATCH_FRAMES]
        pos, w = plate_vertex_positions(plate.points_m, plate.vertex_w, qb, exaggeration)
        colors = deflection_colors(w, w_scale_m)
        idx = [time_column(tb)]
        rr.send_columns(PLATE_MESH, indexes=idx,
                        columns=rr.Mesh3D.columns(vertex_positions=pos.reshape(-1, 3),
                                                  vertex_colors=colors.reshape(-1, 4)).partition([v] * tb.size),
                        recording=rec)
        if plate.sensor_w is not None:
            sp = np.empty((tb.size, len(names), 3), dtype=np.float32)
            sp[:, :, 0], sp[:, :, 1] = sxy[:, 0], sxy[:, 1]
            sp[:, :, 2] = exaggeration * (qb @ plate.sensor_w.T) + _SENSOR_LIFT_M
            rr.send_columns(PLATE_SENSORS, indexes=idx,
                            columns=rr.Points3D.columns(positions=sp.reshape(-1, 3)).partition([len(names)] * tb.size),
                            recording=rec)
