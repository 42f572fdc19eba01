"""The linear quarter-car plant of Shao et al. (2019), eqs. (1)-(8), with named signals.

    x' = A x + B1 w + B2 u        w = xg' (road velocity, m/s), u = actuator force (N)
    z1 = C1 x + D1 u              body acceleration xs'' (m/s^2), the H-infinity output
    z2 = C2 x + D2 u              constrained outputs, |z2_i| <= z2_limits_i
    y  = Cy x                     measured outputs

State order (docs/model.md section 1; the order the paper's printed A encodes):
``x = [xs-xu, xs', xd-xu, xd', xu-xg, xu']`` with the DVA, ``[xs-xu, xs', xu-xg, xu']``
without it (IWM-EV: the motor rigid on the wheel, unsprung mass mu + md).
Displacements are measured upward from the static equilibrium; ``u > 0`` pushes
the sprung mass up and the wheel down.

z2 rows: suspension stroke ``xs-xu`` (limit zmax); ``kt (xu-xg)`` (limit: the static
tyre load (ms+mu+md) g, i.e. the wheel keeps contact); the motor-bearing dynamic force
``ks(xs-xu)+cs(xs'-xu')+kd(xd-xu)+cd(xd'-xu')+u`` (limit Fmax; without the DVA the
kd, cd terms are absent).

Bearing force (``bearing=``): ``"paper"`` (default) adds ``+u`` as the printed ``D2 = [0 0 1]^T``;
``"physical"`` adds ``-u``, the force the wheel actually carries from the suspension and the
motor mount (the actuator pushes the wheel down with ``-u``), i.e. ``mu xu'' - kt (xg-xu)``.
The two differ by ``2u``; the passive car is the same either way.

Measured outputs (``measured=``): ``"deflections"`` (default; the text of section 4:
suspension, motor and tyre deflections) or ``"paper"`` (the printed
``Cy = diag[0 1 1 0 1 0]``: body velocity, motor and tyre deflections).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from testbed.errors import InputError
from testbed.vehicle import Vehicle

MEASURED_CHOICES = {
    "deflections": ("susp_defl", "motor_defl", "tyre_defl"),
    "paper": ("body_vel", "motor_defl", "tyre_defl"),
}
#: every channel a plant can measure, in a fixed order (the sensor faults' channels, testbed.sim.sensors)
SENSOR_CHANNELS = tuple(dict.fromkeys(name for names in MEASURED_CHOICES.values() for name in names))

#: name -> (meaning, unit) of every state either variant can have.
#: bearing-force reading -> coefficient of u in z2 row 3.
BEARING_CHOICES = {"paper": 1.0, "physical": -1.0}

STATE_INFO = {
    "susp_defl": ("suspension deflection xs-xu", "m"),
    "body_vel": ("sprung mass velocity xs'", "m/s"),
    "motor_defl": ("motor deflection xd-xu", "m"),
    "motor_vel": ("motor velocity xd'", "m/s"),
    "tyre_defl": ("tyre deflection xu-xg", "m"),
    "wheel_vel": ("unsprung mass velocity xu'", "m/s"),
}


@dataclasses.dataclass(frozen=True)
class Signal:
    """A named linear output ``C x + Du u`` (shapes (n,), scalar) in ``unit``."""

    name: str
    C: np.ndarray
    Du: float
    unit: str
    meaning: str


@dataclasses.dataclass(frozen=True)
class LinearPlant:
    """A generic LTI plant for the designs: matrices, names and limits.

    Shapes: A (n, n), B1 (n, 1), B2 (n, 1), C1 (1, n), D1 (1, 1), C2 (p, n),
    D2 (p, 1), Cy (m, n), z2_limits (p,). ``signals`` holds named physical outputs
    (``"body_acc"``, ``"susp_defl"``, ...) for metrics and reports.
    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    D1: np.ndarray
    C2: np.ndarray
    D2: np.ndarray
    Cy: np.ndarray
    z2_limits: np.ndarray
    umax: float
    states: tuple[str, ...]
    z2_names: tuple[str, ...]
    y_names: tuple[str, ...]
    signals: dict[str, Signal]
    description: str = ""
    options: dict = dataclasses.field(default_factory=dict)  # how it was built: dva, measured, bearing
    vehicle: Vehicle | None = None  # the car it was built from (None for a hand-built plant)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def state_index(self, name: str) -> int:
        try:
            return self.states.index(name)
        except ValueError:
            raise InputError(f"unknown state {name!r}; this plant has {list(self.states)}", "state") from None

    def signal(self, name: str) -> Signal:
        try:
            return self.signals[name]
        except KeyError:
            raise InputError(f"unknown signal {name!r}; accepted: {', '.join(self.signals)}", "signal") from None

    def to_json_dict(self) -> dict:
        """The matrices as nested lists, with the names (``testbed model --json``)."""
        out: dict = {"description": self.description, "states": list(self.states)}
        for key in ("A", "B1", "B2", "C1", "D1", "C2", "D2", "Cy"):
            out[key] = getattr(self, key).tolist()
        out |= {
            "z2": list(self.z2_names),
            "z2_limits": self.z2_limits.tolist(),
            "y": list(self.y_names),
            "umax": self.umax,
            "units": {s: STATE_INFO[s][1] for s in self.states},
        }
        return out


def quarter_car(
    vehicle: Vehicle, dva: bool = True, measured: str = "deflections", bearing: str = "paper"
) -> LinearPlant:
    """Build the paper's plant for ``vehicle`` (DVA-EV, or IWM-EV with ``dva=False``)."""
    v = vehicle
    m, i, f_tyre = _matrices(v, dva, measured, bearing)
    y_names = tuple(s for s in MEASURED_CHOICES[measured] if s in i)
    return LinearPlant(
        **m,
        z2_limits=np.array([v.limits.zmax, v.static_tyre_load(dva), v.limits.Fmax]),
        umax=v.limits.umax,
        states=tuple(i),
        z2_names=("susp_defl", "dynamic_tyre_load", "bearing_force"),
        y_names=y_names,
        signals=_signals(i, m["C1"], m["D1"], m["C2"], m["D2"], f_tyre),
        description=f"{v.name} quarter car, {'DVA-EV' if dva else 'IWM-EV'}, measured={measured}, bearing={bearing}",
        options={"dva": dva, "measured": measured, "bearing": bearing},
        vehicle=v,
    )


def plant_matrices(
    vehicle: Vehicle, dva: bool = True, measured: str = "deflections", bearing: str = "paper"
) -> dict[str, np.ndarray]:
    """``{"A", "B1", "B2", "C1", "D1", "C2", "D2", "Cy"}`` of :func:`quarter_car` (same arguments, same
    arrays), without the rest of the plant: what a check that a plant was built for a car compares."""
    return _matrices(vehicle, dva, measured, bearing)[0]


def _matrices(v: Vehicle, dva: bool, measured: str, bearing: str):
    """(the matrices by name, state index by name, tyre force row) of the plant."""
    _check_choices(measured, bearing)
    states = STATES_DVA if dva else STATES_IWM
    i = {s: k for k, s in enumerate(states)}
    rows = _force_rows(v, dva, i)
    A, B1, B2 = _dynamics(v, dva, i, rows)
    C1 = (rows.susp / v.ms)[None, :]
    D1 = np.array([[1.0 / v.ms]])
    f_bearing = -rows.susp - rows.mount  # ks(xs-xu)+cs(xs'-xu')+kd(xd-xu)+cd(xd'-xu'), plus or minus u
    C2 = np.vstack([np.eye(len(states))[i["susp_defl"]], -rows.tyre, f_bearing]) + 0.0  # + 0.0: no "-0" in JSON
    D2 = np.array([[0.0], [0.0], [BEARING_CHOICES[bearing]]])
    Cy = np.eye(len(states))[[i[s] for s in MEASURED_CHOICES[measured] if s in i]]
    return {"A": A, "B1": B1, "B2": B2, "C1": C1, "D1": D1, "C2": C2, "D2": D2, "Cy": Cy}, i, rows.tyre


STATES_DVA = ("susp_defl", "body_vel", "motor_defl", "motor_vel", "tyre_defl", "wheel_vel")
STATES_IWM = ("susp_defl", "body_vel", "tyre_defl", "wheel_vel")


def _check_choices(measured: str, bearing: str) -> None:
    if bearing not in BEARING_CHOICES:
        raise InputError(
            f"unknown bearing-force reading {bearing!r}; accepted: {', '.join(BEARING_CHOICES)}", "bearing"
        )
    if measured not in MEASURED_CHOICES:
        raise InputError(
            f"unknown measured-output choice {measured!r}; accepted: {', '.join(MEASURED_CHOICES)}",
            "measured",
        )


@dataclasses.dataclass(frozen=True)
class _ForceRows:
    """Forces as row vectors on the state: suspension force on the body (without u), mount force
    on the motor, tyre force kt (xg - xu) on the wheel; and the wheel's and motor's masses."""

    susp: np.ndarray
    mount: np.ndarray
    tyre: np.ndarray
    mu: float
    md: float


def _force_rows(v: Vehicle, dva: bool, i: dict[str, int]) -> _ForceRows:
    n = len(i)
    zs, vs, zt, vu = i["susp_defl"], i["body_vel"], i["tyre_defl"], i["wheel_vel"]
    f_susp = np.zeros(n)
    f_susp[zs], f_susp[vs], f_susp[vu] = -v.ks, -v.cs, v.cs
    f_mount = np.zeros(n)
    if dva:
        zd, vd = i["motor_defl"], i["motor_vel"]
        f_mount[zd], f_mount[vd], f_mount[vu] = -v.kd, -v.cd, v.cd
    f_tyre = np.zeros(n)
    f_tyre[zt] = -v.kt
    # IWM-EV: the motor rides on the wheel, its mass in the unsprung mass
    mu, md = (v.mu, v.md) if dva else (v.mu + v.md, 0.0)
    return _ForceRows(f_susp, f_mount, f_tyre, mu, md)


def _dynamics(v: Vehicle, dva: bool, i: dict[str, int], f: _ForceRows):
    """A, B1 (road velocity), B2 (actuator force) in the state order ``i``."""
    n = len(i)
    zs, vs, zt, vu = i["susp_defl"], i["body_vel"], i["tyre_defl"], i["wheel_vel"]
    A = np.zeros((n, n))
    A[zs, vs], A[zs, vu] = 1.0, -1.0
    A[vs] = f.susp / v.ms
    A[zt, vu] = 1.0
    A[vu] = (f.tyre - f.susp - f.mount) / f.mu
    if dva:
        zd, vd = i["motor_defl"], i["motor_vel"]
        A[zd, vd], A[zd, vu] = 1.0, -1.0
        A[vd] = f.mount / f.md
    B1 = np.zeros((n, 1))
    B1[zt, 0] = -1.0
    B2 = np.zeros((n, 1))
    B2[vs, 0], B2[vu, 0] = 1.0 / v.ms, -1.0 / f.mu
    return A, B1, B2


def _signals(i, C1, D1, C2, D2, f_tyre) -> dict[str, Signal]:
    eye = np.eye(len(i))
    signals = {
        "body_acc": Signal("body_acc", C1[0], float(D1[0, 0]), "m/s^2", "body acceleration xs''"),
        "susp_defl": Signal("susp_defl", C2[0], 0.0, "m", "suspension stroke xs-xu"),
        "dynamic_tyre_load": Signal(
            "dynamic_tyre_load", f_tyre, 0.0, "N", "tyre force minus static load, + = compression"
        ),
        "bearing_force": Signal("bearing_force", C2[2], float(D2[2, 0]), "N", "motor-bearing dynamic force"),
        "tyre_defl": Signal("tyre_defl", eye[i["tyre_defl"]], 0.0, "m", "tyre deflection xu-xg"),
        "u_applied": Signal("u_applied", np.zeros(len(i)), 1.0, "N", "applied actuator force"),
    }
    if "motor_defl" in i:
        signals["motor_defl"] = Signal("motor_defl", eye[i["motor_defl"]], 0.0, "m", "motor deflection xd-xu")
    return signals
