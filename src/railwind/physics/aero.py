"""Aerodynamic coefficient tables of the car body (spec §7.2, §7.3, §13, §14.7).

A table gives, for angles 0..90 deg, the coefficients in the paper's normalisation:

* ``C_D`` lateral force on H L: F_D = q C_D H L (towards where the wind blows, at the car CG);
* ``C_L`` vertical force on B L: F_L = q C_L B L (+z up);
* ``C_M`` rolling moment about the car CG on B^2 L: M_ov = q C_M B^2 L (overturning sense);

with q = ½ rho V^2 (V the wind or relative-wind speed), H, B, L the body height, width, length.
Above 90 deg the mirror rule C(theta) = C(180 deg - theta) applies (spec §14.7). The angle is the
wind angle theta_w (paper mode) or the yaw angle beta of the relative wind (relative-wind mode).

Shipped tables (all **assumed**, no digitised measurements could be retrieved, spec §7.3):

* ``"sin2"`` (default): cross-flow shape C_90 sin^2 theta, C_D,90 = 1.0, C_L,90 = 0.5,
  C_M,90 = 0.24;
* ``"bluff_box"``: EN 1991-1-4 prism proxy, C_D,90 = 1.60, C_L,90 = 0.51, C_M,90 = 0.52, sin^2;
* ``"low_yaw"``: the default 90 deg values with Baker's low-yaw shape sin^1.5 theta.

Measured coefficients in the EN 14067-6 / Bocciolone normalisation (A_ref = 10 m^2, h_ref = 3 m,
rolling moment about the lee rail) are converted by :func:`from_en14067`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np
from scipy.interpolate import PchipInterpolator

from railwind.errors import ParameterError, check_range

__all__ = [
    "COLUMNS",
    "TABLE_NAMES",
    "AeroTable",
    "en14067_factors",
    "from_en14067",
    "load_aero_table",
]

TABLE_NAMES: tuple[str, ...] = ("sin2", "bluff_box", "low_yaw")
COLUMNS: tuple[str, ...] = ("angle_deg", "C_D", "C_L", "C_M")

# EN 14067-6 / Bocciolone et al. (2008) reference area and height (spec §7.2).
A_REF_EN_M2 = 10.0
H_REF_EN_M = 3.0


def _coefficient_array(name: str, values: object, n: int | None = None) -> np.ndarray:
    try:
        a = np.array(values, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a sequence of numbers, got {values!r}") from None
    if n is not None and a.size != n:
        raise ParameterError(f"{name} has {a.size} values, angles_deg has {n}")
    if not np.all(np.isfinite(a)):
        bad = a[~np.isfinite(a)][0]
        raise ParameterError(f"{name} contains a non-finite value {bad!r}")
    a.flags.writeable = False  # frozen table: the arrays are shared with the kernel
    return a


@dataclass(frozen=True)
class AeroTable:
    """Aerodynamic coefficients versus angle, 0..90 deg, in the paper's normalisation.

    Attributes
    ----------
    name : str
        Table name (shipped name or file stem).
    angles_deg : ndarray
        Angles [deg], strictly increasing, first 0 and last 90.
    c_d : ndarray
        Lateral force coefficient on H L [-].
    c_l : ndarray
        Lift coefficient on B L [-].
    c_m : ndarray
        Rolling (overturning) moment coefficient about the car CG on B^2 L [-].
    source : str
        Provenance (the comment header of the file).

    Raises
    ------
    ParameterError
        If the angles are not strictly increasing from 0 to 90 deg, lengths differ or a value is
        not finite.
    """

    name: str
    angles_deg: np.ndarray
    c_d: np.ndarray
    c_l: np.ndarray
    c_m: np.ndarray
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        ang = _coefficient_array("angles_deg", self.angles_deg)
        if ang.size < 2:
            raise ParameterError(f"angles_deg needs at least 2 values, got {ang.size}")
        if np.any(np.diff(ang) <= 0.0):
            k = int(np.argmax(np.diff(ang) <= 0.0))
            raise ParameterError(
                f"angles_deg must be strictly increasing: {ang[k]!r} is followed by {ang[k + 1]!r}"
            )
        if ang[0] != 0.0 or ang[-1] != 90.0:
            raise ParameterError(
                f"angles_deg must cover exactly 0..90 deg (C(180 - theta) = C(theta) gives the "
                f"rest), got {ang[0]!r}..{ang[-1]!r}"
            )
        object.__setattr__(self, "angles_deg", ang)
        for attr in ("c_d", "c_l", "c_m"):
            object.__setattr__(self, attr, _coefficient_array(attr, getattr(self, attr), ang.size))

    def coefficients(
        self, angle_deg: float | np.ndarray
    ) -> tuple[float | np.ndarray, float | np.ndarray, float | np.ndarray]:
        """C_D, C_L, C_M at ``angle_deg`` by monotone cubic (PCHIP) interpolation, mirrored
        above 90 deg: the same interpolant the right-hand side evaluates (:meth:`kernel_table`).

        PCHIP keeps the table's monotonicity (no over- or undershoot) and, unlike linear
        interpolation, follows a smooth shape between nodes: linear interpolation of the sin^2
        table overestimates sin^2 by 6 % at 17 deg, the yaw angle of a 17 m/s cross-wind at
        200 km/h in relative-wind mode.

        Parameters
        ----------
        angle_deg : float or array_like
            Wind or relative-wind yaw angle [deg] in [0, 180].

        Returns
        -------
        c_d, c_l, c_m : float or ndarray
            Coefficients [-], the shape of ``angle_deg``.

        Raises
        ------
        ParameterError
            For an angle outside [0, 180] deg or not finite.
        """
        a = np.asarray(angle_deg, dtype=np.float64)
        ok = np.isfinite(a) & (a >= 0.0) & (a <= 180.0)
        if not np.all(ok):
            bad = a[~ok].ravel()[0]
            raise ParameterError(f"angle_deg={float(bad)!r} is outside the allowed range [0, 180] deg")
        m = np.where(a > 90.0, 180.0 - a, a)  # spec §14.7: C(theta) = C(180 - theta)
        m = np.clip(m, self.angles_deg[0], self.angles_deg[-1])
        out = tuple(PchipInterpolator(self.angles_deg, c)(m) for c in (self.c_d, self.c_l, self.c_m))
        if a.ndim == 0:
            return float(out[0]), float(out[1]), float(out[2])
        return out

    def kernel_table(self) -> np.ndarray:
        """(7, n) float64 table for the njit right-hand side: rows angle [deg], C_D, C_L, C_M and
        their PCHIP node slopes [1/deg] (cubic Hermite data of :meth:`coefficients`)."""
        rows = [self.angles_deg, self.c_d, self.c_l, self.c_m]
        slopes = [
            PchipInterpolator(self.angles_deg, c).derivative()(self.angles_deg)
            for c in (self.c_d, self.c_l, self.c_m)
        ]
        return np.ascontiguousarray(np.vstack(rows + slopes), dtype=np.float64)

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(angles_deg, c_d, c_l, c_m)`` as float64 C-contiguous read-only arrays on 0..90 deg,
        the form the njit right-hand side interpolates."""
        return self.angles_deg, self.c_d, self.c_l, self.c_m


def _parse_csv(text: str, origin: str) -> tuple[np.ndarray, str]:
    """Rows of ``angle_deg,C_D,C_L,C_M`` (any column order) and the ``#`` comment header."""
    comments: list[str] = []
    header: list[str] | None = None
    rows: list[list[float]] = []
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            comments.append(line.lstrip("#").strip())
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = cells
            if sorted(header) != sorted(COLUMNS):
                raise ParameterError(
                    f"{origin}: header {','.join(header)!r} must name exactly the columns {','.join(COLUMNS)}"
                )
            continue
        if len(cells) != len(header):
            raise ParameterError(f"{origin}, line {lineno}: expected {len(header)} values")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise ParameterError(f"{origin}, line {lineno}: {line!r} is not numeric") from None
    if header is None or not rows:
        raise ParameterError(f"{origin}: no header line and data rows found")
    data = np.array(rows)[:, [header.index(c) for c in COLUMNS]]
    return data, "\n".join(comments)


def load_aero_table(name_or_path: str | os.PathLike[str] = "sin2") -> AeroTable:
    """Load a shipped coefficient table by name, or a user table from a CSV file.

    Parameters
    ----------
    name_or_path : str or path-like
        ``"sin2"`` (default, spec §7.3), ``"bluff_box"``, ``"low_yaw"``, or a path to a CSV file
        with the header ``angle_deg,C_D,C_L,C_M``, ``#`` comment lines, angles 0..90 deg,
        coefficients normalised as in :class:`AeroTable` (convert EN 14067-6 data with
        :func:`from_en14067` first).

    Returns
    -------
    AeroTable

    Raises
    ------
    ParameterError
        For an unknown name, a missing file, or a malformed or invalid table.

    References
    ----------
    Spec model.md §7.3 (tables), §13 (tables are data, user-replaceable).
    """
    if isinstance(name_or_path, str) and name_or_path in TABLE_NAMES:
        name = name_or_path
        res = resources.files("railwind").joinpath("data", f"aero_{name}.csv")
        text, origin = res.read_text(encoding="utf-8"), f"aero_{name}.csv"
    else:
        path = Path(name_or_path)
        if path.suffix.lower() != ".csv":
            raise ParameterError(
                f"name_or_path={str(name_or_path)!r} is not allowed; choose one of "
                f"{', '.join(repr(n) for n in TABLE_NAMES)} or give a path to a .csv file"
            )
        if not path.is_file():
            raise ParameterError(f"name_or_path={str(name_or_path)!r}: file not found")
        name, origin = path.stem, str(path)
        text = path.read_text(encoding="utf-8")
    data, source = _parse_csv(text, origin)
    try:
        return AeroTable(name, data[:, 0], data[:, 1], data[:, 2], data[:, 3], source=source)
    except ParameterError as exc:
        raise ParameterError(f"{origin}: {exc}") from None


def en14067_factors(
    H_m: float,
    B_m: float,
    L_m: float,
    h_c_m: float,
    a_m: float,
    *,
    A_ref_m2: float = A_REF_EN_M2,
    h_ref_m: float = H_REF_EN_M,
) -> tuple[float, float, float, float, float]:
    """Factors converting EN 14067-6 coefficients to the paper's normalisation.

    ``C_D = k_d C_Fy``, ``C_L = k_l C_Fz``, ``C_M = k_mlee C_Mx,lee - k_mfy C_Fy - k_mfz C_Fz``
    with k_d = A_ref / (H L), k_l = A_ref / (B L), k_mlee = A_ref h_ref / (B^2 L),
    k_mfy = A_ref h_c / (B^2 L), k_mfz = A_ref a / (B^2 L): the lee-rail moment minus the
    moments of the side force (at h_c above the rail) and of the lift (at a from the lee rail)
    gives the moment about the CG (spec §7.2; no double counting of F_D h_c).

    Parameters
    ----------
    H_m, B_m, L_m : float
        Car-body height, width, length [m] (3.84, 3.38, 26.2 in spec §7.3).
    h_c_m : float
        Car-body CG height above the top of rail [m] (1.80).
    a_m : float
        Lateral distance of the lee contact point from the centre line [m] (0.7175).
    A_ref_m2, h_ref_m : float
        Reference area [m^2] and height [m] of the EN normalisation (10 m^2, 3 m).

    Returns
    -------
    k_d, k_l, k_mlee, k_mfy, k_mfz : float
        0.0994, 0.1129, 0.1002, 0.0601, 0.0240 for the car of spec §7.3.

    References
    ----------
    EN 14067-6:2010, §5 (coefficient definitions); Bocciolone et al., JWEIA 96 (2008) 584-610;
    spec model.md §7.2, §7.3.
    """
    H = check_range("H_m", H_m, 0.0, None, unit="m")
    B = check_range("B_m", B_m, 0.0, None, unit="m")
    L = check_range("L_m", L_m, 0.0, None, unit="m")
    h_c = check_range("h_c_m", h_c_m, 0.0, None, unit="m")
    a = check_range("a_m", a_m, 0.0, None, unit="m")
    A = check_range("A_ref_m2", A_ref_m2, 0.0, None, unit="m^2")
    h = check_range("h_ref_m", h_ref_m, 0.0, None, unit="m")
    b2l = B * B * L
    return A / (H * L), A / (B * L), A * h / b2l, A * h_c / b2l, A * a / b2l


def from_en14067(
    angles_deg: np.ndarray,
    c_fy: np.ndarray,
    c_fz: np.ndarray,
    c_mx_lee: np.ndarray,
    *,
    H_m: float,
    B_m: float,
    L_m: float,
    h_c_m: float,
    a_m: float,
    name: str = "en14067",
    A_ref_m2: float = A_REF_EN_M2,
    h_ref_m: float = H_REF_EN_M,
) -> AeroTable:
    """An :class:`AeroTable` from coefficients in the EN 14067-6 normalisation.

    Parameters
    ----------
    angles_deg : array_like
        Yaw angles [deg], strictly increasing from 0 to 90.
    c_fy, c_fz : array_like
        Side and lift force coefficients on A_ref [-].
    c_mx_lee : array_like
        Rolling moment coefficient about the lee rail on A_ref h_ref [-].
    H_m, B_m, L_m, h_c_m, a_m : float
        Car-body height, width, length, CG height, contact semi-distance [m]
        (see :func:`en14067_factors`).
    name : str
        Table name.
    A_ref_m2, h_ref_m : float
        Reference area [m^2] and height [m] (10 m^2, 3 m).

    Returns
    -------
    AeroTable

    References
    ----------
    Spec model.md §7.2 (conversion formula), §7.3 (factors for this car).
    """
    kd, kl, kmlee, kmfy, kmfz = en14067_factors(H_m, B_m, L_m, h_c_m, a_m, A_ref_m2=A_ref_m2, h_ref_m=h_ref_m)
    fy = _coefficient_array("c_fy", c_fy)
    fz = _coefficient_array("c_fz", c_fz, fy.size)
    mx = _coefficient_array("c_mx_lee", c_mx_lee, fy.size)
    return AeroTable(
        name,
        np.asarray(angles_deg, dtype=np.float64),
        kd * fy,
        kl * fz,
        kmlee * mx - kmfy * fy - kmfz * fz,
        source=(
            f"converted from EN 14067-6 normalisation (A_ref = {A_ref_m2} m^2, "
            f"h_ref = {h_ref_m} m, moment about the lee rail) with H = {H_m}, B = {B_m}, "
            f"L = {L_m}, h_c = {h_c_m}, a = {a_m} m"
        ),
    )
