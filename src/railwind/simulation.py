"""``railwind.simulate``: one constant-speed run of the paper's scenario, with its indices.

The run follows spec §6.2, §7.1 and §14.11: the vehicle starts in its quasi-static curving
equilibrium with the car CG at s = 0; the irregularities ramp in over 10-50 m of track; once the
rear wheelset is on fully developed track, mean wind and turbulence ramp in with a cosine of
``wind_ramp_s`` (1.5 s by default);
the statistics window then covers ``eval_length_m`` of track (1000 m by default) with the same
irregularity realisation at every speed.
"""

from __future__ import annotations

import copy
import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from railwind import criteria
from railwind.errors import ParameterError, SimulationDiverged, check_choice, check_range
from railwind.options import IRREGULARITY_LEVELS as IRREGULARITY_LEVELS  # re-exported
from railwind.options import RunOptions, with_option_keywords
from railwind.options import build as build_options
from railwind.physics import dofs
from railwind.physics.aero import load_aero_table
from railwind.physics.equations import W_FLANGE, W_N, W_P, W_Q
from railwind.physics.integrator import EV_FIRST_LIFT_T
from railwind.physics.irregularities import IrregularityProfile, generate_irregularities
from railwind.physics.params import ModelSwitches, VehicleParams, preset, switch_preset
from railwind.physics.simulator import Chunk, Simulator, WindInput
from railwind.physics.wind import cosine_ramp, generate_turbulence

RAMP_START_M = 10.0  # [m] irregularity taper starts here (front wheelset starts at 5.4 m)
RAMP_LENGTH_M = 40.0  # [m] taper length (spec §6.2: >= 40 m)
WIND_RAMP_S = 1.5  # [s] default cosine ramp of mean wind and turbulence (spec §14.13)
WIND_DT_S = 0.05  # [s] turbulence sample step (resolves the 10 Hz upper band edge)
TRACK_MARGIN_M = 100.0
_V_REF_MAX_MS = 100.0  # the track is generated long enough for any speed up to 360 km/h, so a
# seed gives the same rails at every speed (spec §14.11)


@dataclass
class SimulationResult:
    """Time histories and summary of one run.

    Attributes
    ----------
    t_s : ndarray (n,)
        Time [s].
    x : ndarray (n, 62)
        States; use :meth:`dof` / :meth:`rate` by name (``"c.phi"``).
    P_N, Q_N, flange_N, normal_N : ndarray (n, 8)
        Per-wheel vertical load P, lateral force Q (track frame, +y outer rail), flange force
        and tread normal force [N], wheels in :data:`railwind.physics.dofs.WHEEL_NAMES` order.
    aero : ndarray (n, 5)
        Drag F_D [N], lift F_L [N], overturning moment M_ov [N m], wind speed U + u [m/s],
        yaw angle [deg].
    summary : dict
        Maxima over the statistics window (see :func:`railwind.criteria.summarize`), the
        ``outcome`` and the run's settings.
    """

    t_s: np.ndarray
    x: np.ndarray
    P_N: np.ndarray
    Q_N: np.ndarray
    flange_N: np.ndarray
    normal_N: np.ndarray
    aero: np.ndarray
    summary: dict
    config: dict
    params: VehicleParams = field(repr=False)
    switches: ModelSwitches = field(repr=False)
    irregularities: IrregularityProfile | None = field(default=None, repr=False)
    # the summary's statistics-window record (load_record shares its derived quantities)
    _window: criteria.LoadRecord | None = field(default=None, init=False, repr=False, compare=False)

    @property
    def outcome(self) -> str:
        return self.summary["outcome"]

    @property
    def safe(self) -> bool:
        return bool(self.summary["safe"])

    def dof(self, name: str) -> np.ndarray:
        """Time history of DOF ``name`` [m or rad]."""
        return self.x[:, dofs.index(name)]

    def rate(self, name: str) -> np.ndarray:
        """Time history of the rate of DOF ``name`` [m/s or rad/s]."""
        return self.x[:, dofs.N_DOF + dofs.index(name)]

    @property
    def static_wheel_load_N(self) -> float:
        return self.params.static_wheel_load_N

    def derailment_quotient(self) -> np.ndarray:
        return criteria.derailment_quotient(self.P_N, self.Q_N, self.static_wheel_load_N)

    def offload_factor(self) -> np.ndarray:
        return criteria.offload_factor(self.P_N, self.static_wheel_load_N)

    def overturn_factor(self, level: str = "wheelset") -> np.ndarray:
        return criteria.overturn_factor(self.P_N, level=level)

    def load_record(self) -> criteria.LoadRecord:
        """The wheel loads cut to the statistics window, validated once, for
        :func:`railwind.criteria.evaluate_limits` (one record serves every limit set)."""
        s = self.summary
        w, speed_ms = self._window, float(s["speed_kmh"]) / 3.6
        if w is not None and w.dt_s == float(s["dt_s"]) and list(w.window_s) == list(s["window_s"]):
            # the same samples as below (the window starts at its first sample), validated once
            return w.with_inputs(speed_ms=np.full(w.t_s.size, speed_ms), flange_N=None)
        return criteria.LoadRecord.from_arrays(
            self.t_s,
            self.P_N,
            self.Q_N,
            self.static_wheel_load_N,
            window_start_s=float(s["window_s"][0]),
            dt_s=float(s["dt_s"]),
            speed_ms=speed_ms,
        )

    def to_dataframe(self):
        """A pandas DataFrame: ``t_s``, every DOF and rate by name, per wheel ``P_N.<wheel>``,
        ``Q_N.<wheel>``, ``QP.<wheel>``, ``offload.<wheel>``, per wheelset ``D.<wheelset>``,
        and the aerodynamic loads."""
        import pandas as pd

        cols: dict[str, np.ndarray] = {"t_s": self.t_s}
        for i, name in enumerate(dofs.DOF_NAMES):
            cols[name] = self.x[:, i]
        for i, name in enumerate(dofs.DOF_NAMES):
            cols[f"{name}_dot"] = self.x[:, dofs.N_DOF + i]
        qp, off = self.derailment_quotient(), self.offload_factor()
        for k, w in enumerate(dofs.WHEEL_NAMES):
            cols[f"P_N.{w}"] = self.P_N[:, k]
            cols[f"Q_N.{w}"] = self.Q_N[:, k]
            cols[f"QP.{w}"] = qp[:, k]
            cols[f"offload.{w}"] = off[:, k]
        d = self.overturn_factor("wheelset")
        for j, w in enumerate(dofs.WHEELSETS):
            cols[f"D.{w}"] = d[:, j]
        for j, name in enumerate(("F_D_N", "F_L_N", "M_ov_Nm", "wind_speed_ms", "yaw_deg")):
            cols[name] = self.aero[:, j]
        return pd.DataFrame(cols)

    def save(self, path: str) -> None:
        """Write the time histories to ``.parquet`` or ``.csv`` (atomically)."""
        from railwind._io import atomic_write_frame

        atomic_write_frame(self.to_dataframe(), path)

    def to_json(self) -> str:
        return json.dumps(self.summary, indent=2, sort_keys=True)


def schedule(
    speed_kmh: float,
    params: VehicleParams | None = None,
    *,
    preset_name: str = "appendix2",
    wind_ramp_s: float = WIND_RAMP_S,
) -> tuple[float, float]:
    """(start of the wind ramp, start of the statistics window) [s] of a run at ``speed_kmh``.

    The wind ramps in once the rear wheelset has left the irregularity taper (s = 50 m), and the
    statistics window opens when the ``wind_ramp_s`` ramp is over (spec §6.2, §14.11, §14.13).
    Useful for callers that pass their own ``wind_series`` and ``duration_s`` to :func:`simulate`.
    """
    params = params or preset(preset_name)
    l_front = params.geometry.l_c_m + params.geometry.l_w_m
    t_irr = (RAMP_START_M + RAMP_LENGTH_M + l_front) / (speed_kmh / 3.6)
    return t_irr, t_irr + wind_ramp_s


def simulate(
    speed_kmh: float | None = None,
    *,
    options: RunOptions | None = None,
    params: VehicleParams | None = None,
    wind_series: Callable[[np.ndarray, float, float], np.ndarray] | None = None,
    window_delay_s: float = 0.0,
    record_every: int = 1,
    on_divergence: str = "raise",
    check_dt: bool = True,
    record_state: bool = True,
    preset_name: str | None = None,
    **run_options: Any,
) -> SimulationResult:
    """Simulate the wagon at constant speed on a canted curve under irregularities and wind.

    Parameters
    ----------
    speed_kmh : float, optional
        Vehicle speed [km/h]; default ``options.speed_kmh`` (120 km/h).
    options : RunOptions, optional
        The run options; keyword arguments named like its fields override them.
    **run_options
        Any :class:`~railwind.options.RunOptions` field (listed below with units and ranges).
        An unknown name raises ``TypeError`` naming the closest valid one; a bad value
        :class:`~railwind.errors.ParameterError`.
    params : VehicleParams, optional
        Vehicle parameters; replace the ``preset``.
    wind_series : callable, optional
        ``wind_series(t_s, t_ramp_s, t_window_s) -> U(t)`` [m/s]: the horizontal wind at the
        sample times ``t_s`` (step :data:`WIND_DT_S`) before the ``wind_ramp_s`` ramp that
        starts at ``t_ramp_s``, replacing mean wind plus turbulence (vertical turbulence zero);
        used for deterministic gusts and slow ramps (:mod:`railwind.analysis`). See
        :func:`schedule`.
    window_delay_s : float
        Open the statistics window this much later [s] (after a longer ramp in ``wind_series``).
    record_every : int
        Keep every n-th step in the time histories.
    on_divergence : {"raise", "report"}
        Raise :class:`~railwind.errors.SimulationDiverged`, or return a result whose outcome
        is ``"diverged"``.
    check_dt : bool
        Check ``dt_s`` against the RK4 stability limit at the start state.
    record_state : bool
        Keep the 62 states at every recorded step; with False ``x`` holds only the final state
        (about 10 % faster; the wheel forces and loads are always kept).
    preset_name : str, optional
        Former name of the ``preset`` option (still accepted).

    Returns
    -------
    SimulationResult
        Its summary holds, beside each maximum over the statistics window, the settled value
        (``settled_*``: the mean over the last :data:`SETTLE_S` of the window, worst wheel).
    """
    return prepare_simulation(
        speed_kmh,
        options=options,
        params=params,
        wind_series=wind_series,
        window_delay_s=window_delay_s,
        record_every=record_every,
        on_divergence=on_divergence,
        check_dt=check_dt,
        record_state=record_state,
        preset_name=preset_name,
        **run_options,
    ).run()


@dataclass
class PreparedRun:
    """A :func:`simulate` run set up but not yet integrated (:func:`prepare_simulation`).

    ``run()`` is what :func:`simulate` does with it: ``finish(advance())``. The analyzer's
    batched runner instead steps the simulators of many prepared runs in one
    :class:`~railwind.physics.batched.BatchSimulator` call (same bits per lane) and hands each
    its chunk to ``finish``.

    Attributes
    ----------
    sim : Simulator
        The vehicle on its track in its initial state, with its wind input.
    n_steps : int
        RK4 steps of the run.
    speed_ms, kappa_1m, cant_rad : float
        Speed [m/s], curvature [1/m] and cant [rad], held for the run.
    record_every : int
        Keep every n-th step.
    record_state : bool
        Keep the 62 states at every recorded step.
    config : dict
        The settings as run (part of the summary).
    t_window_s : float
        Start of the statistics window [s].
    on_divergence : {"raise", "report"}
    options : RunOptions
        The run options as validated.
    t_wind_s, duration_s : float
        Start of the wind ramp and the run's duration [s].
    """

    sim: Simulator
    n_steps: int
    speed_ms: float
    kappa_1m: float
    cant_rad: float
    record_every: int
    record_state: bool
    config: dict
    t_window_s: float
    on_divergence: str
    options: RunOptions
    t_wind_s: float
    duration_s: float

    def with_wind_series(self, wind_series: Callable[[np.ndarray, float, float], np.ndarray]) -> PreparedRun:
        """The same run on the same rails from the same start, under another wind series.

        The copy shares the track and the parameters with this run and has its own state, events
        and wind, so many copies can be stepped side by side in one batched-kernel call (the
        stress search's gusts of one seed): each gives what :func:`simulate` with this
        ``wind_series`` gives, bit for bit.
        """
        sim = copy.copy(self.sim)
        sim.x, sim.events = self.sim.x.copy(), self.sim.events.copy()
        times = (self.duration_s, self.t_wind_s, self.t_window_s)
        sim.wind, turbulence = _wind_input(self.options, *times, None, wind_series)
        config = {**self.config, "turbulence": turbulence, "wind_series": True}
        return replace(self, sim=sim, config=config)

    def advance(self) -> Chunk:
        """Integrate the whole run with the scalar kernel (``Simulator.advance``)."""
        return self.sim.advance(
            self.n_steps,
            self.speed_ms,
            self.kappa_1m,
            self.cant_rad,
            record_every=self.record_every,
            record_state=self.record_state,
        )

    def finish(self, chunk: Chunk) -> SimulationResult:
        """The result of the run from the chunk of its one ``advance`` over ``n_steps``."""
        return _make_result(self.sim, chunk, self.config, self.t_window_s, self.n_steps, self.on_divergence)

    def run(self) -> SimulationResult:
        return self.finish(self.advance())


def prepare_simulation(
    speed_kmh: float | None = None,
    *,
    options: RunOptions | None = None,
    params: VehicleParams | None = None,
    wind_series: Callable[[np.ndarray, float, float], np.ndarray] | None = None,
    window_delay_s: float = 0.0,
    record_every: int = 1,
    on_divergence: str = "raise",
    check_dt: bool = True,
    record_state: bool = True,
    preset_name: str | None = None,
    **run_options: Any,
) -> PreparedRun:
    """:func:`simulate` up to the integration: validate, build the track, the initial state and
    the wind, and return them as a :class:`PreparedRun` (same parameters as :func:`simulate`).

    Returns
    -------
    PreparedRun
    """
    if speed_kmh is not None:
        run_options["speed_kmh"] = speed_kmh
    if preset_name is not None:
        run_options["preset"] = preset_name
    controls = ("options", "params", "wind_series", "window_delay_s", "record_every")
    controls += ("on_divergence", "check_dt", "record_state", "preset_name")
    opts = build_options(options, run_options, where="simulate", also_valid=controls)
    check_choice("on_divergence", on_divergence, ("raise", "report"))
    if not isinstance(record_every, (int, np.integer)) or record_every < 1:
        raise ParameterError(f"record_every={record_every!r} must be an integer >= 1")
    window_delay_s = check_range("window_delay_s", window_delay_s, 0.0, 3600.0, low_inclusive=True, unit="s")
    params = params if params is not None else preset(opts.preset)
    sw = _switches(opts)
    dt = sw.default_dt_s if opts.dt_s is None else opts.dt_s
    speed_ms = opts.speed_kmh / 3.6
    kappa = 0.0 if math.isinf(opts.radius_m) else 1.0 / opts.radius_m
    t_wind, t_window = schedule(opts.speed_kmh, params, wind_ramp_s=opts.wind_ramp_s)
    t_window += window_delay_s
    duration = opts.duration_s
    if duration is None:
        duration = t_window + opts.eval_length_m / speed_ms
    n_steps = int(round(duration / dt))
    if n_steps < 1:
        raise ParameterError(f"duration_s={opts.duration_s!r} is shorter than one step dt_s={dt}")

    sim = _start(opts, params, sw, dt, duration, speed_ms, kappa, check_dt)
    sim.wind, turbulence = _wind_input(opts, duration, t_wind, t_window, opts.seed, wind_series)
    # the settings as run: switch-set defaults resolved, the actual duration and step
    config = opts.to_dict()
    config.update(turbulence=turbulence, wind_mode=sw.wind_mode, wind_to=sw.wind_to, creep=sw.creep)
    config.update(contact=sw.contact, duration_s=n_steps * dt, dt_s=dt, preset=params.name)
    config.update(switches=sw.name, wind_series=wind_series is not None, window_delay_s=window_delay_s)
    return PreparedRun(
        sim,
        n_steps,
        speed_ms,
        kappa,
        opts.cant_rad,
        int(record_every),
        record_state,
        config,
        t_window,
        on_divergence,
        opts,
        t_wind,
        duration,
    )


with_option_keywords(simulate)
with_option_keywords(prepare_simulation)


def _switches(opts: RunOptions) -> ModelSwitches:
    """The switch set with the run's overrides of creep law, wind form and wind direction."""
    sw = switch_preset(opts.switches)
    names = ("creep", "wind_mode", "wind_to")
    overrides = {k: getattr(opts, k) for k in names if getattr(opts, k) is not None}
    return ModelSwitches(**{**sw.__dict__, **overrides}) if overrides else sw


def _start(
    opts: RunOptions,
    params: VehicleParams,
    sw: ModelSwitches,
    dt: float,
    duration: float,
    speed_ms: float,
    kappa: float,
    check_dt: bool,
) -> Simulator:
    """The simulator on its track, in the initial state (equilibrium, optional kick)."""
    l_front = params.geometry.l_c_m + params.geometry.l_w_m
    # The track is as long as for a 1.5 s ramp at the reference speed whatever the ramp, so a
    # seed gives the same rails at every speed and ramp unless the run itself is longer.
    track_len = (
        max(
            RAMP_START_M + RAMP_LENGTH_M + l_front + WIND_RAMP_S * _V_REF_MAX_MS + opts.eval_length_m,
            speed_ms * duration + l_front,
        )
        + TRACK_MARGIN_M
    )
    profile = _profile(opts.irregularities, opts.seed, track_len, sw.irregularity_channels)
    sim = Simulator(params, sw, dt, profile, load_aero_table(opts.aero_table))
    if sw.initial_state == "equilibrium":
        sim.x = sim.equilibrium(speed_ms, kappa, opts.cant_rad)
    if opts.kick_mm:
        lam, a = params.wheelset.conicity, params.wheelset.a_m
        for w in dofs.WHEELSETS:
            sim.x[dofs.index(f"{w}.y")] += opts.kick_mm * 1e-3
            sim.x[dofs.index(f"{w}.phi")] += lam * opts.kick_mm * 1e-3 / a
    if check_dt:
        sim.check_time_step(speed_ms, kappa, opts.cant_rad)
    return sim


def _rngs(seed: int) -> tuple[np.random.Generator, np.random.Generator]:
    """The generators of a run's irregularities and turbulence: ``SeedSequence(seed).spawn(2)``."""
    irr, wind = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(irr), np.random.default_rng(wind)


# The rails and the turbulence of a seed, kept for the next runs of the same seed: a Monte Carlo
# study runs every seed in both wind directions (common random numbers), one after the other,
# and the inverse FFTs are about 10 ms of a run's 20 ms set-up. The functions are pure (a fresh
# generator from the seed each time), so a kept result is the one a new draw would give; the
# arrays are read-only (shared by the runs).
@functools.lru_cache(maxsize=4)
def _profile(level: str, seed: int, track_len: float, channels: str) -> IrregularityProfile:
    """The rails of a run (:func:`~railwind.physics.irregularities.generate_irregularities`)."""
    return generate_irregularities(
        level,
        _rngs(seed)[0],
        track_len,
        ramp_start_m=RAMP_START_M,
        ramp_length_m=RAMP_LENGTH_M,
        channels=channels,
    )


@functools.lru_cache(maxsize=4)
def _turbulence(U: float, duration_s: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """u(t), w(t) of a run (:func:`~railwind.physics.wind.generate_turbulence`), read-only."""
    u, w = generate_turbulence(U, duration_s, WIND_DT_S, _rngs(seed)[1])
    u.flags.writeable = w.flags.writeable = False
    return u, w


def _wind_input(
    opts: RunOptions,
    duration: float,
    t_wind: float,
    t_window: float,
    seed: int | None,
    wind_series: Callable | None,
) -> tuple[WindInput, bool]:
    """The wind over the whole run and whether it carries turbulence."""
    nw = int(math.ceil(duration / WIND_DT_S)) + 2
    tw = np.arange(nw) * WIND_DT_S
    ramp = cosine_ramp(tw, t_wind, opts.wind_ramp_s)
    if wind_series is not None:
        along = np.asarray(wind_series(tw, t_wind, t_window), dtype=np.float64)
        if along.shape != tw.shape or not np.all(np.isfinite(along)):
            raise ParameterError(
                f"wind_series must return {tw.size} finite wind speeds for the sample times, "
                f"got shape {along.shape}"
            )
        return WindInput(0.0, WIND_DT_S, ramp * along, np.zeros(nw), opts.wind_angle_deg), False
    U = opts.wind_speed_ms
    if U == 0:
        return WindInput.calm(), opts.turbulence
    if opts.turbulence:
        u, w = _turbulence(U, float(tw[-1]), seed)
        u, w = u[:nw], w[:nw]
    else:
        u, w = np.zeros(nw), np.zeros(nw)
    return WindInput(0.0, WIND_DT_S, ramp * (U + u), ramp * w, opts.wind_angle_deg), opts.turbulence


#: Length of the end of the statistics window whose mean is the settled value [s].
SETTLE_S = 2.0


def settled_values(
    t_s: np.ndarray, P_N: np.ndarray, Q_N: np.ndarray, P_s_N: float, window_s: tuple[float, float]
) -> dict[str, Any]:
    """The settled value of each headline index over the end of the statistics window.

    Per wheel (per wheelset for the overturn factor D) the mean over the last :data:`SETTLE_S`
    of the window, then the worst wheel: ``settled_<index>`` and ``settled_<index>_wheel``, and
    ``settle_window_s``. Under steady wind this is the quasi-static response; the maxima also
    hold the ringing after the wind ramp, which the settled value leaves out.

    Parameters
    ----------
    t_s : ndarray (n,)
        Sample times [s].
    P_N, Q_N : ndarray (n, 8)
        Wheel loads and lateral forces [N].
    P_s_N : float
        Static wheel load [N].
    window_s : (float, float)
        Statistics window [s].
    """
    t_end = float(window_s[1])
    t0 = max(float(window_s[0]), t_end - SETTLE_S)
    sel = (t_s >= t0) & (t_s <= t_end)
    out: dict[str, Any] = {"settle_window_s": [t0, t_end]}
    # the indices are element-wise: those of the selected samples only (the same values)
    P, Q = np.asarray(P_N)[sel], np.asarray(Q_N)[sel]
    series = (
        ("derailment_quotient", criteria.derailment_quotient(P, Q, P_s_N), dofs.WHEEL_NAMES),
        ("offload_factor", criteria.offload_factor(P, P_s_N), dofs.WHEEL_NAMES),
        ("overturn_factor", np.abs(criteria.overturn_factor(P, level="wheelset")), dofs.WHEELSETS),
    )
    for name, y, names in series:
        ok = np.isfinite(y).any(axis=0)  # a wheel lifted throughout has no mean
        value, wheel = None, None
        if ok.any():
            mean = np.full(y.shape[1], -np.inf)
            mean[ok] = np.nanmean(y[:, ok], axis=0)
            k = int(np.argmax(mean))
            value, wheel = float(mean[k]), names[k]
        out[f"settled_{name}"], out[f"settled_{name}_wheel"] = value, wheel
    return out


def _make_result(
    sim: Simulator, chunk: Chunk, config: dict, t_window: float, n_steps: int, on_divergence: str
) -> SimulationResult:
    outcome = sim.status_name(chunk.status)
    if outcome == "diverged" and on_divergence == "raise":
        sim.raise_if_diverged(chunk)
    # contiguous copies of the (n, 5, 8) record's rows: every index, window and criterion then
    # runs over plain (n, 8) arrays (the same values; about 20 % less post-processing)
    P = np.ascontiguousarray(chunk.wheel[:, W_P, :])
    Q = np.ascontiguousarray(chunk.wheel[:, W_Q, :])
    F = np.ascontiguousarray(chunk.wheel[:, W_FLANGE, :])
    Ps = sim.params.static_wheel_load_N
    t = chunk.t_s
    dt_rec = t[1] - t[0] if t.size > 1 else sim.dt_s
    # statistics window: from the end of the ramps; if the run ended before (or too soon after
    # for one 0.05 s Q/P average), the whole record
    enough = t.size and t[-1] - t_window >= criteria.JNR_WINDOW_S + 2 * dt_rec
    t_start = t_window if enough else 0.0
    if outcome == "diverged":
        names = ("derailment_quotient", "offload_factor", "overturn_factor")
        summary = {f"{kind}_{k}": None for k in names for kind in ("max", "settled")}
        summary.update(safe=False, window_s=[t_start, float(t[-1]) if t.size else 0.0])
    else:
        # criteria.summarize on a record kept for load_record(): its Q/P and headline maxima are
        # then computed once for the summary and every limit set
        window = criteria.LoadRecord.from_arrays(t, P, Q, Ps, window_start_s=t_start, dt_s=dt_rec, flange_N=F)
        summary = criteria.summarize_record(window)
        summary.update(settled_values(t, P, Q, Ps, summary["window_s"]))
    lifted = bool(np.isfinite(sim.events[EV_FIRST_LIFT_T]))
    if outcome == "completed" and lifted:
        outcome = "wheel_lift"
    summary["outcome"] = outcome
    summary["outcome_time_s"] = None if math.isnan(chunk.status_time_s) else float(chunk.status_time_s)
    summary["first_wheel_lift_s"] = float(sim.events[EV_FIRST_LIFT_T]) if lifted else None
    summary["safe"] = bool(summary.get("safe")) and outcome == "completed"
    summary["dt_s"] = float(sim.dt_s)
    summary["steps"] = int(
        n_steps
        if outcome in ("completed", "wheel_lift")
        else round((t[-1] - t[0]) / sim.dt_s)
        if t.size
        else 0
    )
    summary.update({k: v for k, v in config.items() if k not in summary})
    result = SimulationResult(
        t_s=t,
        x=chunk.x,
        P_N=P,
        Q_N=Q,
        flange_N=F,
        normal_N=chunk.wheel[:, W_N, :],
        aero=chunk.aero,
        summary=summary,
        config=config,
        params=sim.params,
        switches=sim.switches,
        irregularities=sim.irregularities,
    )
    if outcome != "diverged":
        result._window = window
    return result


__all__ = ["PreparedRun", "SimulationResult", "prepare_simulation", "simulate", "SimulationDiverged"]
