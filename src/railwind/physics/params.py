"""Vehicle parameters and model switches.

Parameters are frozen dataclasses with units in every field name or comment, validated once at
construction; derived values are properties. :func:`pack` turns a ``(VehicleParams, ModelSwitches)``
pair into the flat ``float64`` array the numba kernels read, with the index constants ``P_*`` below
(a flat array is ~4x cheaper to pass into a jitted function than a namedtuple, ecosystem notes).

Presets
-------
``"appendix2"`` (default)
    The paper's Appendix II values (Table 2.1 of the spec) with the assumed values of spec §2.2.
``"loaded"``
    A loaded wagon whose static axle load is the paper's ``W_ext = 56 kN`` (spec §13): the payload
    sits on the car body, bogie centres 2 x 9.5 m apart, car-body inertias of a uniform box of
    26.2 m x 3.38 m x 3.84 m including the payload (derivation in ``docs/physics.md``).

References
----------
.. [1] Ho, Chen et al., "Derailment risk analysis for railway vehicles subjected to wind loads"
   (the seed paper), Appendix II.
.. [2] railwind physics specification ``shared/spec/model.md`` §2, §13, §14.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from railwind.errors import ParameterError, check_choice

G_MS2 = 9.81  # [m/s^2] gravitational acceleration (spec §2.3 uses 9.81: 13213.4 kg -> 129.62 kN)


def _positive(obj: object, *, allow_zero: tuple[str, ...] = ()) -> None:
    """Reject non-finite or non-positive numeric fields of a dataclass, naming the field."""
    for f in fields(obj):  # type: ignore[arg-type]
        v = getattr(obj, f.name)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        low_ok = v >= 0 if f.name in allow_zero else v > 0
        if not math.isfinite(v) or not low_ok:
            rng = "[0, inf)" if f.name in allow_zero else "(0, inf)"
            raise ParameterError(f"{type(obj).__name__}.{f.name}={v!r} is outside the allowed range {rng}")


@dataclass(frozen=True)
class WheelsetParams:
    """One wheelset (spec §2.1)."""

    mass_kg: float = 1117.9  # [kg] m_w
    I_x_kgm2: float = 608.1  # [kg m^2] roll inertia I_wx
    I_y_kgm2: float = 72.0  # [kg m^2] spin inertia I_wy (gyroscopic terms)
    I_z_kgm2: float = 608.1  # [kg m^2] yaw inertia I_wz
    r0_m: float = 0.43  # [m] nominal rolling radius
    a_m: float = 0.7175  # [m] half distance between the contact points
    conicity: float = 0.05  # [-] lambda = tan(delta_0) of the pure cone

    def __post_init__(self) -> None:
        _positive(self)


@dataclass(frozen=True)
class BogieParams:
    """One bogie frame (spec §2.1; I_y assumed, §2.2)."""

    mass_kg: float = 350.26  # [kg] m_t
    I_x_kgm2: float = 300.0  # [kg m^2]
    I_y_kgm2: float = 260.0  # [kg m^2] assumed, triangle bounds [194.8, 405.2]
    I_z_kgm2: float = 105.2  # [kg m^2]

    def __post_init__(self) -> None:
        _positive(self)


@dataclass(frozen=True)
class CarBodyParams:
    """The car body, including its aerodynamic reference dimensions (spec §2.1, §7.2)."""

    mass_kg: float = 8041.3  # [kg] m_c
    I_x_kgm2: float = 14270.0  # [kg m^2]
    I_y_kgm2: float = 123760.5  # [kg m^2] assumed = I_cz
    I_z_kgm2: float = 123760.5  # [kg m^2]
    length_m: float = 26.2  # [m] L, wind reference length
    width_m: float = 3.38  # [m] B
    height_m: float = 3.84  # [m] H

    def __post_init__(self) -> None:
        _positive(self)


@dataclass(frozen=True)
class GeometryParams:
    """Longitudinal, lateral and vertical arms (all assumed, spec §2.2)."""

    l_w_m: float = 0.90  # [m] half wheelbase of a bogie
    l_c_m: float = 4.50  # [m] half distance between the bogie centres
    d_p_m: float = 1.00  # [m] lateral semi-spacing of the primary units
    d_s_m: float = 1.00  # [m] lateral semi-spacing of the secondary units
    h_t_m: float = 0.60  # [m] bogie CG above top of rail
    h_s_m: float = 0.80  # [m] secondary spring plane above top of rail
    h_c_m: float = 1.80  # [m] car-body CG above top of rail

    def __post_init__(self) -> None:
        _positive(self)


@dataclass(frozen=True)
class SuspensionParams:
    """Primary (axle box) and secondary (bolster) units; values per unit, two units per wheelset
    and two per bogie (spec §2.1, 'per unit' reading)."""

    K_px_N_m: float = 9.0e5
    K_py_N_m: float = 3.9e5
    K_pz_N_m: float = 6.0e5
    C_px_Ns_m: float = 0.0
    C_py_Ns_m: float = 0.0
    C_pz_Ns_m: float = 4.0e4
    K_sx_N_m: float = 3.5e4
    K_sy_N_m: float = 3.5e4
    K_sz_N_m: float = 3.5e5
    C_sx_Ns_m: float = 3.2e4
    C_sy_Ns_m: float = 1.0e4
    C_sz_Ns_m: float = 4.0e4
    bump_stop_gap_m: float = 0.040  # [m] secondary lateral clearance (spec §3.5, assumed)
    bump_stop_K_N_m: float = 2.0e6  # [N/m] per bogie

    def __post_init__(self) -> None:
        _positive(self, allow_zero=("C_px_Ns_m", "C_py_Ns_m", "C_sx_Ns_m", "C_sy_Ns_m", "C_sz_Ns_m"))


@dataclass(frozen=True)
class ContactParams:
    """Wheel-rail contact: Kalker coefficients, friction, normal contact, flange (spec §5, §14.1)."""

    f11_N: float = 2.212e6  # [N] lateral creep coefficient
    f12_Nm: float = 3120.0  # [N m] lateral/spin (the paper prints N m^2: wrong unit)
    f22_Nm2: float = 16.0  # [N m^2] spin (the paper prints N)
    f33_N: float = 2.563e6  # [N] longitudinal creep coefficient
    friction: float = 0.30  # [-] mu, dry rail (assumed)
    K_rz_hertz_N_m: float = 7.3e8  # [N/m] Hertz-linearised normal stiffness at P_s (spec §2.3)
    C_rz_hertz_Ns_m: float = 2.6e5  # [N s/m]
    K_rz_stiff_N_m: float = 3.5e10  # [N/m] the paper's K_rz
    C_rz_stiff_Ns_m: float = 1.8e6  # [N s/m]
    flange_K_N_m: float = 1.46e7  # [N/m] Cooperrider (1972)
    flange_gap_m: float = 0.0091  # [m] Cooperrider (1972)
    flange_height_m: float = 0.028  # [m] lift beyond which the wheel is derailed (spec §14.3)

    def __post_init__(self) -> None:
        _positive(self)

    def hertz_G(self, r0_m: float) -> float:
        """Hertz coefficient G = 4.57e-8 r0^-0.149 [m/N^(2/3)] (Zhai, conical tread)."""
        return 4.57e-8 * r0_m**-0.149


@dataclass(frozen=True)
class EnvironmentParams:
    """Air and gravity."""

    air_density_kg_m3: float = 1.225  # [kg/m^3] ISA sea level
    g_ms2: float = G_MS2

    def __post_init__(self) -> None:
        _positive(self)


@dataclass(frozen=True)
class VehicleParams:
    """All physical parameters of the wagon. Build variants with :func:`dataclasses.replace`."""

    wheelset: WheelsetParams = field(default_factory=WheelsetParams)
    bogie: BogieParams = field(default_factory=BogieParams)
    car: CarBodyParams = field(default_factory=CarBodyParams)
    geometry: GeometryParams = field(default_factory=GeometryParams)
    suspension: SuspensionParams = field(default_factory=SuspensionParams)
    contact: ContactParams = field(default_factory=ContactParams)
    environment: EnvironmentParams = field(default_factory=EnvironmentParams)
    name: str = "appendix2"

    def __post_init__(self) -> None:
        g = self.geometry
        if not g.h_t_m > self.wheelset.r0_m:
            raise ParameterError(
                f"geometry.h_t_m={g.h_t_m!r} must exceed wheelset.r0_m={self.wheelset.r0_m!r}"
                " (the bogie CG sits above the axle)"
            )
        if not g.h_t_m < g.h_s_m < g.h_c_m:
            raise ParameterError(
                f"heights must satisfy h_t_m < h_s_m < h_c_m, got {g.h_t_m!r}, {g.h_s_m!r}, {g.h_c_m!r}"
            )
        for body in (self.bogie, self.car):
            ix, iy, iz = body.I_x_kgm2, body.I_y_kgm2, body.I_z_kgm2
            if ix > iy + iz or iy > ix + iz or iz > ix + iy:
                raise ParameterError(
                    f"{type(body).__name__} inertias (I_x, I_y, I_z) = ({ix}, {iy}, {iz}) kg m^2 "
                    "violate the triangle inequality of principal moments of inertia"
                )

    # Derived values (spec §2.3)
    @property
    def total_mass_kg(self) -> float:
        return self.car.mass_kg + 2 * self.bogie.mass_kg + 4 * self.wheelset.mass_kg

    @property
    def secondary_preload_N(self) -> float:
        """Static preload per secondary unit S0s = m_c g / 4 [N]."""
        return self.car.mass_kg * self.environment.g_ms2 / 4.0

    @property
    def primary_preload_N(self) -> float:
        """Static preload per primary unit S0p = (m_c/2 + m_t) g / 4 [N]."""
        return (self.car.mass_kg / 2.0 + self.bogie.mass_kg) * self.environment.g_ms2 / 4.0

    @property
    def static_wheel_load_N(self) -> float:
        """P_s = S0p + m_w g / 2 [N] (16 203 N for the default preset)."""
        return self.primary_preload_N + self.wheelset.mass_kg * self.environment.g_ms2 / 2.0

    @property
    def klingel_wavelength_m(self) -> float:
        """2 pi sqrt(r0 a / lambda) [m] (Klingel's kinematic wavelength of a free wheelset)."""
        w = self.wheelset
        return 2.0 * math.pi * math.sqrt(w.r0_m * w.a_m / w.conicity)

    def balance_speed_ms(self, radius_m: float, cant_rad: float) -> float:
        """Small-angle balance speed sqrt(g R phi_se) [m/s] (a_nc = 0, spec §1.1)."""
        return math.sqrt(self.environment.g_ms2 * radius_m * cant_rad)


CREEP_MODELS = ("nonlinear", "linear", "paper")
CONTACT_MODELS = ("linear_hertz", "linear_stiff", "hertz")
WIND_MODES = ("relative", "paper")
INITIAL_STATES = ("equilibrium", "zero")
IRREGULARITY_CHANNELS = ("default", "full")


@dataclass(frozen=True)
class ModelSwitches:
    """Model options (spec §0 and §14.9). Use :func:`switch_preset` for the two named sets."""

    creep: str = "nonlinear"  # per-wheel heuristic saturation; "linear": alpha = 1;
    # "paper": alpha common per wheelset, beta = (|F*_L| + |F*_R|) / (mu (N_L + N_R))
    contact: str = "linear_hertz"
    pdelta: bool = True  # preload geometric (P-Delta) terms, spec §3.1 (5)
    bump_stop: bool = True  # secondary lateral bump stop, spec §3.5
    flange: bool = True  # dead-band flange spring, spec §5.6
    gyroscopic: bool = True  # wheelset spin gyroscopic terms, spec §4
    creep_vertical: bool = True  # vertical components of the creep forces in P_k, spec §5.7
    wind_mode: str = "relative"
    wind_to: int = 1  # +1: wind blows towards +y (outer rail); -1 the other way (spec §14.7)
    initial_state: str = "equilibrium"
    irregularity_channels: str = "default"
    name: str = "physical"

    def __post_init__(self) -> None:
        check_choice("switches.creep", self.creep, CREEP_MODELS)
        check_choice("switches.contact", self.contact, CONTACT_MODELS)
        check_choice("switches.wind_mode", self.wind_mode, WIND_MODES)
        check_choice("switches.wind_to", self.wind_to, (1, -1))
        check_choice("switches.initial_state", self.initial_state, INITIAL_STATES)
        check_choice("switches.irregularity_channels", self.irregularity_channels, IRREGULARITY_CHANNELS)

    @property
    def default_dt_s(self) -> float:
        """The spec's step for the contact model: 5e-4 s (linear_hertz, hertz), 1e-4 s (stiff)."""
        return 1.0e-4 if self.contact == "linear_stiff" else 5.0e-4


SWITCH_PRESETS = ("physical", "paper")


def switch_preset(name: str = "physical", **overrides: object) -> ModelSwitches:
    """The ``physical`` defaults (spec §0) or the ``paper`` set (spec §14.9), with overrides."""
    check_choice("switches", name, SWITCH_PRESETS)
    base = ModelSwitches()
    if name == "paper":
        base = ModelSwitches(
            creep="paper",
            contact="linear_stiff",
            pdelta=False,
            bump_stop=False,
            wind_mode="paper",
            initial_state="zero",
            name="paper",
        )
    return _replace_checked(base, "switches", overrides)


def _replace_checked(obj, label: str, overrides: dict):
    valid = {f.name for f in fields(obj)}
    for k in overrides:
        if k not in valid:
            raise ParameterError(f"unknown {label} field {k!r}; valid fields are {', '.join(sorted(valid))}")
    return replace(obj, **overrides) if overrides else obj


def _loaded_wagon() -> VehicleParams:
    """Spec §13 loaded preset: static axle load W_ext = 56 kN from a payload on the car body.

    The wheelset carries (m_c + 2 m_t) g / 4 of sprung weight plus its own; setting the sprung part
    to 56 kN gives m_c = 4 * 56000 / g - 2 m_t. Inertias of a uniform box L x B x H:
    I_x = m (B^2 + H^2) / 12, I_y = m (L^2 + H^2) / 12, I_z = m (L^2 + B^2) / 12.
    """
    g = G_MS2
    m_t = BogieParams().mass_kg
    m_c = 4.0 * 56000.0 / g - 2.0 * m_t
    L, B, H = 26.2, 3.38, 3.84
    car = CarBodyParams(
        mass_kg=m_c,
        I_x_kgm2=m_c * (B**2 + H**2) / 12.0,
        I_y_kgm2=m_c * (L**2 + H**2) / 12.0,
        I_z_kgm2=m_c * (L**2 + B**2) / 12.0,
    )
    return VehicleParams(car=car, geometry=GeometryParams(l_c_m=9.5), name="loaded")


PRESETS = ("appendix2", "loaded")


def preset(name: str = "appendix2") -> VehicleParams:
    """A named parameter preset (see the module docstring)."""
    check_choice("preset", name, PRESETS)
    return VehicleParams() if name == "appendix2" else _loaded_wagon()


# ----------------------------------------------------------------------------------------------
# Flat parameter array for the kernels. One index per quantity; kernels import these names.
# ----------------------------------------------------------------------------------------------
(
    P_MW,
    P_IWX,
    P_IWY,
    P_IWZ,
    P_R0,
    P_A,
    P_LAM,
    P_MT,
    P_ITX,
    P_ITY,
    P_ITZ,
    P_MC,
    P_ICX,
    P_ICY,
    P_ICZ,
    P_LW,
    P_LC,
    P_DP,
    P_DS,
    P_HTP,
    P_HTS,
    P_HCS,
    P_HC,
    P_KPX,
    P_KPY,
    P_KPZ,
    P_CPX,
    P_CPY,
    P_CPZ,
    P_KSX,
    P_KSY,
    P_KSZ,
    P_CSX,
    P_CSY,
    P_CSZ,
    P_S0P,
    P_S0S,
    P_BS_GAP,
    P_BS_K,
    P_F11,
    P_F12,
    P_F22,
    P_F33,
    P_MU,
    P_KRZ,
    P_CRZ,
    P_CH,
    P_DELTA0,
    P_KF,
    P_DF,
    P_HF,
    P_PS,
    P_G,
    P_RHO,
    P_AREF_D,
    P_AREF_L,
    P_AREF_M,
    # switches, stored as floats
    S_CREEP,
    S_CONTACT,
    S_PDELTA,
    S_BUMP,
    S_FLANGE,
    S_GYRO,
    S_CREEPV,
    S_WINDMODE,
    S_WINDTO,
    N_PARAMS,
) = range(67)

CREEP_CODE = {"linear": 0, "nonlinear": 1, "paper": 2}
CONTACT_CODE = {"linear_hertz": 0, "linear_stiff": 0, "hertz": 1}
WIND_MODE_CODE = {"paper": 0, "relative": 1}


def pack(params: VehicleParams, switches: ModelSwitches) -> np.ndarray:
    """Flat float64 array of parameters and switches read by :mod:`railwind.physics.equations`."""
    w, t, c, g = params.wheelset, params.bogie, params.car, params.geometry
    s, k, env = params.suspension, params.contact, params.environment
    p = np.zeros(N_PARAMS)
    p[P_MW], p[P_IWX], p[P_IWY], p[P_IWZ] = w.mass_kg, w.I_x_kgm2, w.I_y_kgm2, w.I_z_kgm2
    p[P_R0], p[P_A], p[P_LAM] = w.r0_m, w.a_m, w.conicity
    p[P_MT], p[P_ITX], p[P_ITY], p[P_ITZ] = t.mass_kg, t.I_x_kgm2, t.I_y_kgm2, t.I_z_kgm2
    p[P_MC], p[P_ICX], p[P_ICY], p[P_ICZ] = c.mass_kg, c.I_x_kgm2, c.I_y_kgm2, c.I_z_kgm2
    p[P_LW], p[P_LC], p[P_DP], p[P_DS] = g.l_w_m, g.l_c_m, g.d_p_m, g.d_s_m
    p[P_HTP] = g.h_t_m - w.r0_m
    p[P_HTS] = g.h_s_m - g.h_t_m
    p[P_HCS] = g.h_c_m - g.h_s_m
    p[P_HC] = g.h_c_m
    p[P_KPX], p[P_KPY], p[P_KPZ] = s.K_px_N_m, s.K_py_N_m, s.K_pz_N_m
    p[P_CPX], p[P_CPY], p[P_CPZ] = s.C_px_Ns_m, s.C_py_Ns_m, s.C_pz_Ns_m
    p[P_KSX], p[P_KSY], p[P_KSZ] = s.K_sx_N_m, s.K_sy_N_m, s.K_sz_N_m
    p[P_CSX], p[P_CSY], p[P_CSZ] = s.C_sx_Ns_m, s.C_sy_Ns_m, s.C_sz_Ns_m
    p[P_S0P], p[P_S0S] = params.primary_preload_N, params.secondary_preload_N
    p[P_BS_GAP], p[P_BS_K] = s.bump_stop_gap_m, s.bump_stop_K_N_m
    p[P_F11], p[P_F12], p[P_F22], p[P_F33] = k.f11_N, k.f12_Nm, k.f22_Nm2, k.f33_N
    p[P_MU] = k.friction
    P_s = params.static_wheel_load_N
    if switches.contact == "linear_stiff":
        p[P_KRZ], p[P_CRZ] = k.K_rz_stiff_N_m, k.C_rz_stiff_Ns_m
    else:
        p[P_KRZ], p[P_CRZ] = k.K_rz_hertz_N_m, k.C_rz_hertz_Ns_m
    G = k.hertz_G(w.r0_m)
    p[P_CH] = G**-1.5  # N = C_H (delta0 + Delta)^(3/2)
    p[P_DELTA0] = G * P_s ** (2.0 / 3.0)  # static Hertz compression at P_s
    p[P_KF], p[P_DF], p[P_HF] = k.flange_K_N_m, k.flange_gap_m, k.flange_height_m
    p[P_PS] = P_s
    p[P_G], p[P_RHO] = env.g_ms2, env.air_density_kg_m3
    p[P_AREF_D] = c.height_m * c.length_m  # C_D on H L
    p[P_AREF_L] = c.width_m * c.length_m  # C_L on B L
    p[P_AREF_M] = c.width_m**2 * c.length_m  # C_M on B^2 L
    p[S_CREEP] = CREEP_CODE[switches.creep]
    p[S_CONTACT] = CONTACT_CODE[switches.contact]
    p[S_PDELTA] = float(switches.pdelta)
    p[S_BUMP] = float(switches.bump_stop)
    p[S_FLANGE] = float(switches.flange)
    p[S_GYRO] = float(switches.gyroscopic)
    p[S_CREEPV] = float(switches.creep_vertical)
    p[S_WINDMODE] = WIND_MODE_CODE[switches.wind_mode]
    p[S_WINDTO] = float(switches.wind_to)
    return p


def as_dict(params: VehicleParams) -> dict:
    """Nested plain dict of the parameters (for JSON reports)."""
    return dataclasses.asdict(params)
