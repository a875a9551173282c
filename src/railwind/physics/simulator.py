"""The Python face of the model: owns state, time and inputs, validates, raises on divergence.

:class:`Simulator` is what the environments and the analyzer drive (``advance`` once per control
step at the current speed); :func:`railwind.simulate` builds one for a classic constant-speed run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from railwind.errors import ParameterError, SimulationDiverged, check_range
from railwind.physics import dofs
from railwind.physics.aero import AeroTable, load_aero_table
from railwind.physics.equations import (
    N_AERO,
    N_WHEEL_ROWS,
    N_WORK,
    inverse_masses,
    rhs,
)
from railwind.physics.integrator import (
    EV_CHECKED_T,
    EV_FIRST_LIFT_T,
    EV_STATUS_T,
    EV_STATUS_WHEEL,
    N_EVENTS,
    STATUS_DIVERGED,
    STATUS_NAMES,
    STATUS_OK,
    rk4_integrate,
)
from railwind.physics.irregularities import IrregularityProfile, generate_irregularities
from railwind.physics.params import (
    P_BS_K,
    P_KF,
    S_BUMP,
    S_FLANGE,
    S_WINDTO,
    ModelSwitches,
    VehicleParams,
    pack,
)

V_MIN_MS = 1.0  # [m/s] below it RK4 meets the 1/V creep damping (spec §14.13)


def rk4_amplification(z: np.ndarray) -> np.ndarray:
    """|R(z)| of classical RK4, R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24."""
    return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)


def max_stable_dt(eigenvalues: np.ndarray) -> float:
    """Largest dt [s] with |R(lambda dt)| <= 1 for every damped eigenvalue (Re lambda < 0).

    Physically unstable modes (Re >= 0, e.g. hunting above the critical speed) are excluded: no
    step size makes them decay and they are the model's answer, not a numerical artefact.
    """
    lam = eigenvalues[eigenvalues.real < -1e-9]
    if lam.size == 0:
        return math.inf
    lo, hi = 0.0, 10.0 / np.abs(lam).max()
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if np.all(rk4_amplification(lam * mid) <= 1.0 + 1e-12):
            lo = mid
        else:
            hi = mid
    return lo


def _wind_series(w: WindInput) -> tuple:
    """The wind series as the kernels take them: t0 [s], dt [s], along and vertical [m/s]."""
    return w.t0_s, w.dt_s, w.along_ms, w.vertical_ms


@dataclass
class WindInput:
    """Wind samples at ``t0_s + k dt_s``: horizontal speed U + u [m/s] (ramp applied) and
    vertical w [m/s]; ``angle_deg`` between the direction of travel and where the wind blows to."""

    t0_s: float
    dt_s: float
    along_ms: np.ndarray
    vertical_ms: np.ndarray
    angle_deg: float = 90.0

    @classmethod
    def calm(cls) -> WindInput:
        z = np.zeros(2)
        return cls(0.0, 1.0, z, z.copy(), 90.0)

    @classmethod
    def steady(cls, speed_ms: float, angle_deg: float) -> WindInput:
        return cls(0.0, 1.0, np.full(2, float(speed_ms)), np.zeros(2), angle_deg)


@dataclass
class Chunk:
    """Samples recorded by one :meth:`Simulator.advance` call."""

    t_s: np.ndarray
    x: np.ndarray
    wheel: np.ndarray  # (n, 5, 8): P, Q, flange, N, lift
    aero: np.ndarray  # (n, 5): F_D, F_L, M_ov, wind speed, yaw angle
    status: int
    status_time_s: float


@dataclass
class Simulator:
    """A vehicle on a track with irregularities and wind; advance it step by step.

    Parameters
    ----------
    params, switches
        Vehicle parameters and model switches.
    dt_s : float
        RK4 step [s]; checked against the stability limit of the linearised model.
    irregularities : IrregularityProfile
        Rail profiles along the arc length.
    aero : AeroTable
        Aerodynamic coefficients.
    """

    params: VehicleParams
    switches: ModelSwitches
    dt_s: float
    irregularities: IrregularityProfile
    aero: AeroTable = field(default_factory=load_aero_table)
    t_s: float = 0.0
    s_m: float = 0.0
    x: np.ndarray = field(default_factory=lambda: np.zeros(dofs.N_STATE))

    def __post_init__(self) -> None:
        self.dt_s = check_range("dt_s", self.dt_s, 0.0, 0.01, unit="s")
        self._p = pack(self.params, self.switches)
        self._minv_full = inverse_masses(self._p)
        self._free = np.ones(dofs.N_DOF)
        self._minv = self._minv_full.copy()
        self._aero_tab = self.aero.kernel_table()
        self.events = np.zeros(N_EVENTS)
        self.events[EV_FIRST_LIFT_T] = np.nan
        self.events[EV_STATUS_WHEEL] = -1
        self.events[EV_CHECKED_T] = -np.inf
        self.wind = WindInput.calm()
        # Own writable copies: numba compiles one specialisation per array writability, and a
        # read-only profile that comes back writable from a pickle must take the same code path.
        self._irr = (
            float(self.irregularities.s0_m),
            float(self.irregularities.ds_m),
            np.array(self.irregularities.values, dtype=np.float64, order="C", copy=True),
            np.array(self.irregularities.slopes, dtype=np.float64, order="C", copy=True),
        )
        self._work = np.zeros(N_WORK)
        self._wheel = np.zeros((N_WHEEL_ROWS, 8))
        self._aero_out = np.zeros(N_AERO)

    @property
    def packed_params(self) -> np.ndarray:
        return self._p

    def override(self, **values: float) -> None:
        """Set entries of the packed parameter array by name, e.g. ``override(S0P=0.0)``
        (the ``P_*`` names of :mod:`railwind.physics.params` without the prefix). For test rigs
        such as a free wheelset (no preload, static load m_w g / 2); validated by name only."""
        from railwind.physics import params as _params

        for key, value in values.items():
            idx = getattr(_params, f"P_{key}", None)
            if not isinstance(idx, int):
                raise ParameterError(f"override: unknown packed parameter {key!r}")
            self._p[idx] = float(value)
        self._minv_full = inverse_masses(self._p)
        self._minv = self._minv_full * self._free

    @property
    def wind_to(self) -> int:
        """Wind direction sign: +1 blows towards +y (the outer rail), -1 the other way."""
        return int(self._p[S_WINDTO])

    @wind_to.setter
    def wind_to(self, sign: int) -> None:
        if sign not in (1, -1):
            raise ParameterError(f"wind_to={sign!r} is not allowed; choose one of 1, -1")
        self._p[S_WINDTO] = float(sign)

    def _dof_indices(self, names: tuple[str, ...], what: str) -> list[int]:
        out = []
        for name in names:
            hits = [i for i, n in enumerate(dofs.DOF_NAMES) if n == name or n.split(".")[0] == name]
            if not hits:
                raise ParameterError(f"{what}: unknown DOF or body {name!r}")
            out += hits
        return out

    def unlock(self, *names: str) -> None:
        """Undo :meth:`lock` for DOFs or bodies (all DOFs when called without names)."""
        idx = self._dof_indices(names, "unlock") if names else list(range(dofs.N_DOF))
        self._free[idx] = 1.0
        self._minv = self._minv_full * self._free

    def lock(self, *names: str) -> None:
        """Lock DOFs (by name, or a body prefix such as ``"t1"``) at their current value:
        their accelerations are zeroed, so with zero rate they stay put (spec §10.10 rigs)."""
        self._free[self._dof_indices(names, "lock")] = 0.0
        self._minv = self._minv_full * self._free

    # ------------------------------------------------------------------ right-hand side access
    def derivative(
        self,
        t_s: float,
        x: np.ndarray,
        speed_ms: float,
        kappa_1m: float,
        cant_rad: float,
        *,
        calm: bool = False,
        smooth: bool = False,
    ) -> np.ndarray:
        """dx/dt at (t, x); ``calm``/``smooth`` drop wind / irregularities (equilibrium, Jacobian)."""
        dx = np.empty(dofs.N_STATE)
        w = WindInput.calm() if calm else self.wind
        irr = _FLAT_TRACK if smooth else self._irr
        rhs(
            t_s,
            np.ascontiguousarray(x, dtype=np.float64),
            dx,
            self._p,
            self._minv,
            speed_ms,
            kappa_1m,
            cant_rad,
            self.s_m,
            self.t_s,
            *irr,
            *_wind_series(w),
            math.radians(w.angle_deg),
            self._aero_tab,
            self._wheel,
            self._work,
            self._aero_out,
        )
        return dx

    def wheel_forces(self) -> np.ndarray:
        """(5, 8) wheel quantities of the last :meth:`derivative` call (P, Q, flange, N, lift)."""
        return self._wheel.copy()

    def jacobian(self, x: np.ndarray, speed_ms: float, kappa_1m: float, cant_rad: float) -> np.ndarray:
        """(62, 62) Jacobian of the smooth, calm model at ``x`` by central differences."""
        n = dofs.N_STATE
        J = np.empty((n, n))
        for i in range(n):
            h = 1e-7 if i < dofs.N_DOF else 1e-6
            xp = x.copy()
            xm = x.copy()
            xp[i] += h
            xm[i] -= h
            fp = self.derivative(self.t_s, xp, speed_ms, kappa_1m, cant_rad, calm=True, smooth=True)
            fm = self.derivative(self.t_s, xm, speed_ms, kappa_1m, cant_rad, calm=True, smooth=True)
            J[:, i] = (fp - fm) / (2 * h)
        return J

    def equilibrium(
        self, speed_ms: float, kappa_1m: float, cant_rad: float, *, calm: bool = True
    ) -> np.ndarray:
        """Quasi-static curving equilibrium: solve q_ddot(q, q_dot = 0) = 0 (spec §9.2).

        Only free DOFs are solved for (locked ones keep their value in ``self.x``). With
        ``calm=False`` the current wind input at ``self.t_s`` is included (mean-wind checks).
        """
        n = dofs.N_DOF
        free = self._free != 0.0
        x0 = self.x.copy()
        x0[n:] = 0.0

        def resid(qf: np.ndarray) -> np.ndarray:
            x = x0.copy()
            x[:n][free] = qf
            f = self.derivative(self.t_s, x, speed_ms, kappa_1m, cant_rad, calm=calm, smooth=True)
            # residual in forces [N, N m]: accelerations times mass, so all rows are comparable
            return (f[n:] / np.where(free, self._minv_full, 1.0))[free]

        def solve(q_init: np.ndarray) -> tuple[np.ndarray, float, str]:
            sol = optimize.root(resid, q_init, method="hybr", options={"xtol": 1e-13})
            ok = np.all(np.isfinite(sol.x))
            return sol.x, (float(np.max(np.abs(resid(sol.x)))) if ok else np.inf), sol.message

        # hybr may stop "without progress" at round-off level; what counts is the force residual
        q, residual, message = solve(x0[:n][free])
        kinks = [(sw, k) for sw, k in ((S_BUMP, P_BS_K), (S_FLANGE, P_KF)) if self._p[sw] != 0.0]
        if residual > 1e-6 and kinks:
            # Dead bands (bump stop, flange) are kinks that Newton steps can straddle forever
            # (e.g. car y = -57 mm against the 40 mm bump-stop gap at 80 km/h on the paper's
            # curve). Continuation: solve the smooth model, then stiffen the stops in steps.
            saved = self._p.copy()
            try:
                for sw, _ in kinks:
                    self._p[sw] = 0.0
                q, residual, message = solve(x0[:n][free])
                for sw, _ in kinks:
                    self._p[sw] = 1.0
                for factor in (1e-3, 1e-2, 0.1, 0.3, 1.0):
                    for _, k in kinks:
                        self._p[k] = factor * saved[k]
                    q, residual, message = solve(q)
            finally:
                self._p[:] = saved
        if residual > 1e-6:
            raise SimulationDiverged(
                f"quasi-static equilibrium did not converge at speed {speed_ms:.3f} m/s, "
                f"curvature {kappa_1m:.3e} 1/m, cant {cant_rad:.4f} rad: residual {residual:.3g} "
                f"N; {message}"
            )
        x0[:n][free] = q
        return x0

    def check_time_step(self, speed_ms: float, kappa_1m: float, cant_rad: float) -> float:
        """Raise :class:`ParameterError` if ``dt_s`` exceeds the RK4 stability limit at this
        operating point (eigenvalues of the Jacobian at the current state); return the limit."""
        lam = np.linalg.eigvals(self.jacobian(self.x, speed_ms, kappa_1m, cant_rad))
        dt_max = max_stable_dt(lam)
        if self.dt_s > dt_max:
            raise ParameterError(
                f"dt_s={self.dt_s!r} exceeds the RK4 stability limit {dt_max:.3e} s of this model "
                f"at speed {speed_ms:.2f} m/s (contact model {self.switches.contact!r}); "
                f"allowed range (0, {dt_max:.3e}]"
            )
        return dt_max

    # ------------------------------------------------------------------ time stepping
    def advance(
        self,
        n_steps: int,
        speed_ms: float,
        kappa_1m: float,
        cant_rad: float,
        *,
        record_every: int = 1,
        record_state: bool = True,
    ) -> Chunk:
        """Integrate ``n_steps`` RK4 steps at constant speed; return the recorded samples.

        The speed, curvature and cant are held for the call (quasi-steady between control
        steps, spec §13). Raises nothing on an outcome: ``Chunk.status`` says what happened.
        """
        if not speed_ms >= V_MIN_MS or not math.isfinite(speed_ms):
            raise ParameterError(
                f"speed_ms={speed_ms!r} is below the minimum speed {V_MIN_MS} m/s at which the "
                "creep dynamics are integrated; allowed range [1, inf) m/s"
            )
        n_steps = int(n_steps)
        rows = n_steps // record_every + 1
        # without record_state only the wheel forces and loads are kept (the envs' case)
        out_x = np.empty((rows if record_state else 1, dofs.N_STATE))
        out_wheel = np.empty((rows, N_WHEEL_ROWS, 8))
        out_aero = np.empty((rows, N_AERO))
        w = self.wind
        status, steps, nrec = rk4_integrate(
            self.x,
            self.t_s,
            n_steps,
            self.dt_s,
            speed_ms,
            kappa_1m,
            cant_rad,
            self.s_m,
            self._irr,
            _wind_series(w),
            math.radians(w.angle_deg),
            self._aero_tab,
            self._p,
            self._minv,
            record_every,
            record_state,
            out_x,
            out_wheel,
            out_aero,
            self.events,
        )
        t = self.t_s + np.arange(nrec) * record_every * self.dt_s
        self.t_s += steps * self.dt_s
        self.s_m += steps * self.dt_s * speed_ms
        status_t = float(self.events[EV_STATUS_T]) if status != STATUS_OK else math.nan
        x_rec = out_x[:nrec] if record_state else self.x[None, :].copy()
        return Chunk(t, x_rec, out_wheel[:nrec], out_aero[:nrec], int(status), status_t)

    @staticmethod
    def status_name(status: int) -> str:
        return STATUS_NAMES[status]

    def raise_if_diverged(self, chunk: Chunk) -> None:
        if chunk.status == STATUS_DIVERGED:
            raise SimulationDiverged(
                f"simulation diverged at t = {chunk.status_time_s:.4f} s (non-finite or > 1 m / "
                f"1 rad state); dt_s = {self.dt_s}",
                chunk.status_time_s,
            )


_FLAT_TRACK = (0.0, 1.0, np.zeros((4, 2)), np.zeros((4, 2)))


def flat_profile() -> IrregularityProfile:
    """A perfect track (zero irregularities everywhere)."""
    return generate_irregularities("none", 0, 10.0)
