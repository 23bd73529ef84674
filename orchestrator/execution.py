"""Execution in simulation: force-controlled closing to the planned thresholds, lift, carry, set down.

The paper's execution side (Figure 1, right) on an emulated robot: the grasp-body FMU is the plant
("reality"), the orchestrator is the robot. Three parts:

1. **Force controller per finger** (:func:`design_controller`), designed with python-control on a
   model linearised around the threshold. Plant, per finger, from the commanded fingertip advance
   ``u`` along the inward contact normal to the measured normal force:

   ``P(s) = k / ((tau_d s + 1) (s / w_f + 1)^2 (tau_s s + 1))``

   - ``k`` the contact stiffness at the threshold T: eq. 4 with delta = (T/K)^(2/3) gives
     ``k_c = 1.5 K delta^0.5`` (K = 2 Psi sqrt(R), eq. 6-7), times ``series`` (default 0.5): the object
     is free between the fingers, so a finger pushes on its own contact in series with the opposing
     one (the object's own compliance, ~1e5 N/m locally, is neglected: it is about 7x stiffer);
   - the finger drive: a first-order position servo ``tau_d`` (orchestrator side, :class:`DriveModel`)
     followed by the FMU's critically damped fingertip filter of cut-off ``fCrit`` (``w_f = 2 pi fCrit``);
   - the force sensor's first-order lag ``tau_s`` (:class:`SensorModel`);
   - zero-order hold at the controller rate (``c2d`` 'zoh'); the controller is a discrete PI,
     ``u_k = u_{k-1} + Kp (e_k - e_{k-1}) + Ki Ts e_k``, exactly the ``C(z)`` used in the design.

   Gains: the largest normalised integral gain (and the proportional ratio of a small grid) whose
   loop keeps the gain margin >= ``min_gm_db`` and the phase margin >= ``min_pm_deg`` (checked again
   with the stiffness bounds ``k_c`` (no series compliance) and E +-20 %). Reported: gains, margins,
   crossover, closed-loop -3 dB bandwidth, 2 % settling time and overshoot of the step response.

2. **Emulated execution** (:func:`execute`): position control of the fingertips from the approach
   start (2 mm off the surface) to the initial contacts; force control with the reference ramped to
   the thresholds; after the forces have settled (within ``settle_band`` for ``settle_window``),
   lift, carry and set down along a smooth path with the force loop kept on; the table is lowered
   away during the lift (left behind) and raised back under the object at the end (the place table);
   then release. Sensor model: measured = lag(true normal force) + bias + white noise (seeded RNG).
   Success: the forces settled within ``settle_band`` of the thresholds (true forces), stayed within
   ``carry_band`` during the carry, the object did not drop (COM relative to the fingertip centroid
   moved less than ``drop_tol``) and no finger slipped more than ``slip_tol``.

3. **Robustness** (:func:`robustness`): the same plan (thresholds and controller from the planning
   model) against plants with E, mu and rho (mass) perturbed by +-20 %, and a threshold scale search
   (:func:`threshold_margin`).

**Clocks and rates.** Inertia in the FMU is scaled by ``massScale`` (1000) while gravity keeps the true
mass, so for the object's inertial dynamics the FMU clock runs ``sqrt(massScale)`` (31.6) times slower
than physical time. The robot side (controller at ``rate`` Hz, drive and sensor time constants) is
specified and run **on the FMU clock, 1:1**: every time in the traces and reports is FMU time. The
quasi-static design model neglects the object's inertia; on the FMU clock the object's rigid-body
mode between the fingers is ~5 Hz (~170 Hz physically), above the loop's crossover (~1 Hz), so the
emulation tests the loop against the contact statics and stiffness, with the object's dynamics 31.6
times closer to the loop than on a real hand (conservative). **Carry loads**: an FMU acceleration
``a`` loads the object with ``massScale * m * a``; each path segment is a quintic whose peak FMU
acceleration is ``a_peak / massScale`` (``a_peak`` the physical equivalent, default 2 m/s^2), so the
inertial loads equal those of the physical move (200 mm up in 0.77 s, 300 mm across in 0.95 s at
2 m/s^2). The emulated segment lasts ``segment_time`` on the FMU clock and is therefore shorter than
the physical one (a compressed load history, fractions of a millimetre): the stick/slip law (eqs.
9-10) is rate-independent apart from the damping c_t, so a slip under the physical peak load is a
slip in the emulation too. Physical path lengths and durations are reported alongside.

**Measured** (the cube of ``scenarios/cube_execute.yaml``: rho 50 kg/m3, mu 0.5, the closing's
thresholds 0.907/0.580/0.890 N): nominal plant carried (forces settled to within 1.8 % of the
thresholds after 0.60 s of force control, within 8.6 % during the carry, object slip 0.022 mm); E
+-20 %, mu +20 % and mass +-20 % (one at a time) carried, mu -20 % held but 28 % off the threshold
during the carry (outside the 25 % band); friction halved slides during the force control and never
settles. Scaling all thresholds against mu -20 %, mass +20 % and both: x0.5 and x0.75 drop the
object, x1.0 and x1.25 hold it but leave the band, x1.5 passes every criterion.

**In the scenario pipeline**: :func:`run_execution` is the ``execution`` stage of ``softgrasp run``
(``orchestrator.pipeline.run_execution_stage``, settings from the scenario's ``execution`` section).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from .closing import G, BodyFMU, GraspContacts
from .cosim import CoSimulation, FMUModel, write_trace
from .errors import InputError

QUINTIC_PEAK = 10.0 / math.sqrt(3.0)  # peak acceleration of a rest-to-rest quintic: 5.7735 d / T^2

DEFAULT_MATERIAL = {"E": 4.928e6, "nu": 0.39, "R": 0.01, "E1": 210e9, "nu1": 0.3, "rho": 50.0, "mu": 0.5}


# ----------------------------------------------------------------------------- models and options

def _outputs(model: FMUModel) -> list[str]:
    names = [f"{c}{f}" for f in range(3) for c in ("fn", "ft", "delta", "slipping", "slipRate")]
    names += [f"{c}{f}{ax}" for c in ("c", "f", "n") for f in range(3) for ax in "xyz"]
    names += [f"{c}{ax}" for c in ("com", "vcom", "fNet", "fTable") for ax in "xyz"] + ["kineticEnergy", "mass"]
    return [n for n in names if n in model.variables]


@dataclass(frozen=True)
class DriveModel:
    """Finger actuator along the closing direction (FMU clock)."""

    tau: float = 0.05          # s, first-order position servo of the fingertip advance (orchestrator side)
    f_filter: float = 50.0     # Hz, the FMU's critically damped fingertip filter (its fCrit parameter)


@dataclass(frozen=True)
class SensorModel:
    """Finger force sensor (strain gauges): measured = lag(fn) + bias + noise."""

    noise: float = 0.002       # N, standard deviation of white noise per controller sample
    bias: float = 0.003        # N, constant offset, same sign on every finger (fingers under-squeeze by it)
    tau: float = 0.01          # s, first-order lag
    seed: int = 0              # RNG seed of the noise


@dataclass(frozen=True)
class DesignSpec:
    rate: float = 200.0        # Hz, controller rate (FMU clock); the FMU is stepped at 1 kHz
    series: float = 0.5        # design stiffness = series * k_c (opposed finger in series)
    min_gm_db: float = 10.0    # minimum gain margin of the design
    min_pm_deg: float = 55.0   # minimum phase margin of the design
    bound_gm_db: float = 6.0   # minimum gain margin at the stiffness bounds (k_c with E + 20 %)
    bound_pm_deg: float = 40.0
    max_crossover_hz: float = 1.2  # keep the loop below the object's rigid-body mode in the FMU (~5 Hz)


@dataclass(frozen=True)
class CarryPath:
    """Pick and place: up, across (+x), down; physical lengths, emulated by their loads (module doc)."""

    up: float = 0.2            # m, physical
    across: float = 0.3        # m, physical
    a_peak: float = 2.0        # m/s^2, physical peak acceleration of every segment
    segment_time: float = 0.5  # s, FMU clock, per segment
    hold: float = 0.15         # s, FMU clock, pause after each segment
    table_drop: float = 0.01   # m, the table is lowered this much during the lift

    def physical_times(self) -> dict:
        return {"up_s": math.sqrt(QUINTIC_PEAK * self.up / self.a_peak),
                "across_s": math.sqrt(QUINTIC_PEAK * self.across / self.a_peak)}


@dataclass(frozen=True)
class ExecutionOptions:
    dt: float = 1e-3                 # s, FMU communication step
    approach_time: float = 0.12      # s, position-controlled move from the approach start to the contacts
    ramp_time: float = 0.25          # s, force reference ramp (smoothstep) from 0 to the thresholds
    force_time_max: float = 1.6      # s, give up settling after this (from the start of force control)
    settle_band: float = 0.05        # relative, true force vs threshold
    settle_window: float = 0.1       # s
    carry_band: float = 0.25         # relative, true force vs threshold during lift/carry/set-down
    slip_tol: float = 2e-3           # m, accumulated slip per finger during the carry
    drop_tol: float = 2e-3           # m, COM displacement relative to the fingertip centroid
    release_time: float = 0.1        # s, force reference to 0 and fingers back by 1 mm
    max_advance: float = 0.01        # m, anti-windup clamp of the commanded advance past the contact
    approach_gap: float = 2e-3       # m, clearance between fingertip and surface at the approach start
    # FMU numerics (relaxation damping, as the closing's; they shape transients only)
    gamma: float = 2000.0            # N s / m^2, contact damping constant of eq. 8
    ct: float = 300.0                # N s / m, tangential stick damping of eq. 10
    cTable: float = 300.0            # N s / m per node, table damping


# ----------------------------------------------------------------------------- controller design

def contact_stiffness(threshold, E: float, nu: float, R: float, E1: float = 210e9, nu1: float = 0.3) -> np.ndarray:
    """Tangent stiffness dF/ddelta (N/m) of eq. 4 at the normal force ``threshold`` (N)."""
    psi = 1.0 / ((1 - nu1 ** 2) / E1 + (1 - nu ** 2) / E)
    K = 2 * psi * math.sqrt(R)
    T = np.maximum(np.asarray(threshold, float), 1e-9)
    delta = (T / K) ** (2.0 / 3.0)
    return 1.5 * K * np.sqrt(delta)


def plant_tf(k: float, drive: DriveModel, sensor: SensorModel):
    """Continuous linear plant from advance command (m) to measured force (N)."""
    import control as ct

    wf = 2 * math.pi * drive.f_filter
    return (ct.tf([k], [drive.tau, 1]) * ct.tf([wf ** 2], [1, 2 * wf, wf ** 2]) * ct.tf([1], [sensor.tau, 1]))


def pi_tf(kp: float, ki: float, Ts: float):
    """The discrete PI of the loop: C(z) = Kp + Ki Ts z / (z - 1)."""
    import control as ct

    return ct.tf([kp + ki * Ts, -kp], [1, -1], Ts)


def _loop(k: float, kp: float, ki: float, drive: DriveModel, sensor: SensorModel, Ts: float):
    import control as ct

    Pd = ct.c2d(plant_tf(k, drive, sensor), Ts, "zoh")
    return pi_tf(kp, ki, Ts) * Pd


def _margins(L, Ts: float) -> tuple[float, float, float, float]:
    """Gain margin (ratio), phase margin (deg), phase-crossover and gain-crossover (rad/s) of the
    discrete loop ``L`` from its frequency response on a dense grid up to Nyquist (first crossings)."""
    w = np.geomspace(1e-3, 0.999 * math.pi / Ts, 4000)
    resp = L(np.exp(1j * w * Ts))
    resp = np.squeeze(resp)
    mag = np.abs(resp)
    ph = np.unwrap(np.angle(resp))
    wc = pm = float("nan")
    idx = np.flatnonzero((mag[:-1] >= 1) & (mag[1:] < 1))
    if idx.size:
        i = idx[0]
        x = (math.log(mag[i])) / (math.log(mag[i]) - math.log(mag[i + 1]))
        wc = float(w[i] * (w[i + 1] / w[i]) ** x)
        pm = float(np.degrees(ph[i] + x * (ph[i + 1] - ph[i])) + 180.0)
    wg = gm = float("inf")
    idx = np.flatnonzero((ph[:-1] > -math.pi) & (ph[1:] <= -math.pi))
    if idx.size:
        i = idx[0]
        x = (ph[i] + math.pi) / (ph[i] - ph[i + 1])
        wg = float(w[i] * (w[i + 1] / w[i]) ** x)
        gm = float(1.0 / math.exp(math.log(mag[i]) + x * (math.log(mag[i + 1]) - math.log(mag[i]))))
    return gm, pm, wg, wc


def loop_numbers(k: float, kp: float, ki: float, drive: DriveModel, sensor: SensorModel, Ts: float, *,
                 step: bool = True) -> dict:
    """Margins, crossover, bandwidth and 2 % step settling of the discrete loop."""
    import control as ct

    L = _loop(k, kp, ki, drive, sensor, Ts)
    gm, pm, wg, wc = _margins(L, Ts)
    T = ct.feedback(L, 1)
    poles = ct.poles(T)
    stable = bool(np.all(np.abs(poles) < 1.0))
    out = {"stable": stable, "gain_margin_db": float(20 * math.log10(gm)) if math.isfinite(gm) else float("inf"),
           "phase_margin_deg": pm, "phase_crossover_hz": wg / (2 * math.pi), "crossover_hz": wc / (2 * math.pi),
           "max_pole_radius": float(np.max(np.abs(poles)))}
    if step and stable:
        info = ct.step_info(T, T=np.arange(0, 40.0, Ts), SettlingTimeThreshold=0.02)
        # -3 dB bandwidth of the closed loop from its frequency response
        w = np.geomspace(1e-3, 0.999 * math.pi / Ts, 4000)
        m = np.abs(np.squeeze(T(np.exp(1j * w * Ts))))
        below = np.flatnonzero(m < m[0] / math.sqrt(2))
        out.update({"bandwidth_hz": float(w[below[0]] / (2 * math.pi)) if below.size else float("nan"),
                    "settling_time_s": float(info["SettlingTime"]), "overshoot_pct": float(info["Overshoot"]),
                    "rise_time_s": float(info["RiseTime"])})
    return out


@dataclass
class ControllerDesign:
    thresholds: np.ndarray       # (3,) N, the operating points
    k_contact: np.ndarray        # (3,) N/m, k_c at the thresholds (planning material)
    k_design: np.ndarray         # (3,) N/m, series * k_c
    kp: np.ndarray               # (3,) m/N
    ki: np.ndarray               # (3,) m/(N s)
    rate: float                  # Hz (FMU clock)
    drive: DriveModel
    sensor: SensorModel
    spec: DesignSpec
    nominal: dict                # loop numbers at k_design (identical for the 3 fingers: gains normalised by k)
    bounds: dict                 # loop numbers at the stiffness bounds
    normalised: dict             # kp*k (1), ki*k (1/s)

    @property
    def Ts(self) -> float:
        return 1.0 / self.rate

    def ok(self) -> bool:
        n = self.nominal
        return (n["stable"] and n["gain_margin_db"] >= self.spec.min_gm_db and n["phase_margin_deg"] >= self.spec.min_pm_deg
                and all(b["stable"] and b["gain_margin_db"] >= self.spec.bound_gm_db and b["phase_margin_deg"] >= self.spec.bound_pm_deg
                        for b in self.bounds.values()))

    def to_dict(self) -> dict:
        return {"thresholds_N": self.thresholds.tolist(), "k_contact_N_per_m": self.k_contact.tolist(),
                "k_design_N_per_m": self.k_design.tolist(), "kp_m_per_N": self.kp.tolist(), "ki_m_per_Ns": self.ki.tolist(),
                "normalised": self.normalised, "rate_hz": self.rate, "clock": "FMU clock (see execution module doc)",
                "drive": asdict(self.drive), "sensor": asdict(self.sensor), "spec": asdict(self.spec),
                "design_loop": self.nominal, "stiffness_bounds": self.bounds, "meets_minimums": self.ok(),
                "plant": "P(s) = k / ((tau_d s + 1)(s/w_f + 1)^2 (tau_s s + 1)), ZOH at the controller rate; "
                         "C(z) = Kp + Ki Ts z/(z - 1)"}


@lru_cache(maxsize=32)
def _gain_search(drive: DriveModel, sensor: SensorModel, spec: DesignSpec) -> tuple[float, float, dict]:
    """Normalised gains k*Kp (1) and k*Ki (1/s) of the fastest loop meeting the margins and the crossover
    limit, and its loop numbers. The loop normalised by the stiffness k does not depend on k, so the
    search depends on the drive, sensor and spec only (cached; a copy of the numbers is returned)."""
    best = None
    Ts = 1.0 / spec.rate
    for r in (0.0, 0.05, 0.1, 0.2, 0.3):
        for gi in np.geomspace(0.5, 200.0, 60):
            num = loop_numbers(1.0, r, gi, drive, sensor, Ts, step=False)
            if not (num["stable"] and num["gain_margin_db"] >= spec.min_gm_db and num["phase_margin_deg"] >= spec.min_pm_deg
                    and num["crossover_hz"] <= spec.max_crossover_hz):
                continue
            if best is None or num["crossover_hz"] > best[2]["crossover_hz"]:
                best = (r, gi, num)
    if best is None:
        raise InputError(f"no PI gains meet the margins (GM >= {spec.min_gm_db:g} dB, PM >= {spec.min_pm_deg:g} deg, "
                         f"crossover <= {spec.max_crossover_hz:g} Hz) for this drive, sensor and rate", field="execution.controller")
    r, gi, _ = best
    return float(r), float(gi), loop_numbers(1.0, r, gi, drive, sensor, Ts)


def design_controller(thresholds, material: dict | None = None, drive: DriveModel = DriveModel(),
                      sensor: SensorModel = SensorModel(), spec: DesignSpec = DesignSpec()) -> ControllerDesign:
    """Per-finger PI force controllers for the thresholds (module doc)."""
    m = {**DEFAULT_MATERIAL, **(material or {})}
    thresholds = np.asarray(thresholds, float)
    if thresholds.shape != (3,) or np.any(thresholds <= 0):
        raise InputError(f"three positive thresholds expected, got {thresholds.tolist()}", field="thresholds")
    kc = contact_stiffness(thresholds, m["E"], m["nu"], m["R"], m["E1"], m["nu1"])
    kd = spec.series * kc
    Ts = 1.0 / spec.rate
    r, gi, num = _gain_search(drive, sensor, spec)
    kp, ki = r / kd, gi / kd
    E_hi = m["E"] * 1.2
    k_hi = contact_stiffness(thresholds, E_hi, m["nu"], m["R"], m["E1"], m["nu1"]) / kc  # ratio, same for all
    E_lo = m["E"] * 0.8
    k_lo = contact_stiffness(thresholds, E_lo, m["nu"], m["R"], m["E1"], m["nu1"]) / kc
    bounds = {"k_c (no series compliance), E +20 %": loop_numbers(float(k_hi[0]) / spec.series, r, gi, drive, sensor, Ts),
              "series k, E -20 %": loop_numbers(float(k_lo[0]), r, gi, drive, sensor, Ts)}
    return ControllerDesign(thresholds, kc, kd, kp, ki, spec.rate, drive, sensor, spec, dict(num), bounds,
                            {"kp_times_k": float(r), "ki_times_k_per_s": float(gi)})


def design_step_response(design: ControllerDesign, t_end: float | None = None):
    """(time, response) of the discrete closed loop to a unit force-reference step (design stiffness)."""
    import control as ct

    L = _loop(1.0, design.normalised["kp_times_k"], design.normalised["ki_times_k_per_s"], design.drive, design.sensor, design.Ts)
    T = ct.feedback(L, 1)
    t_end = t_end or max(4 * design.nominal["settling_time_s"], 1.0)
    resp = ct.step_response(T, T=np.arange(0, t_end, design.Ts))
    return np.asarray(resp.time), np.squeeze(np.asarray(resp.outputs))


# ----------------------------------------------------------------------------- emulated execution

@dataclass
class ExecutionResult:
    success: bool
    reason: str
    checks: dict
    design: ControllerDesign
    plant: dict
    trace: pd.DataFrame = field(repr=False)

    def summary(self) -> dict:
        return {"success": self.success, "reason": self.reason, "plant": self.plant, "checks": self.checks}


def _smoothstep(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x ** 3 * (10 - 15 * x + 6 * x ** 2)


def _path_offset(t: float, segs: list[tuple[float, float, np.ndarray, np.ndarray]]) -> np.ndarray:
    """Offset of the hand at time t from the piecewise quintic segments (t0, T, start, end)."""
    off = segs[0][2].copy() if segs else np.zeros(3)
    for t0, T, a, b in segs:
        if t >= t0:
            off = a + (b - a) * _smoothstep((t - t0) / T)
    return off


def execute(fmu: BodyFMU, contacts: GraspContacts, thresholds, planning: dict | None = None, plant: dict | None = None, *,
            design: ControllerDesign | None = None, drive: DriveModel = DriveModel(), sensor: SensorModel = SensorModel(),
            spec: DesignSpec = DesignSpec(), path: CarryPath = CarryPath(), options: ExecutionOptions = ExecutionOptions()
            ) -> ExecutionResult:
    """Emulate the execution of a plan (module doc).

    ``thresholds`` (3,) N: the planned per-finger forces (e.g. ``close_grasp(...).thresholds``);
    ``planning``: the material the plan and the controller were made with (FMU parameter names, SI;
    defaults :data:`DEFAULT_MATERIAL`); ``plant``: the material of "reality" (defaults to ``planning``).
    ``contacts`` in the object frame (m). Returns the outcome, the checks with their numbers, the
    controller design and the closed-loop trace (FMU clock).
    """
    o = options
    planning = {**DEFAULT_MATERIAL, **(planning or {})}
    plant = {**planning, **(plant or {})}
    thresholds = np.asarray(thresholds, float)
    design = design or design_controller(thresholds, planning, drive, sensor, spec)
    drive, sensor = design.drive, design.sensor
    model = FMUModel.load(fmu.path)
    fmu_params = {k: v for k, v in plant.items() if k in model.variables}
    R = float(plant["R"])
    massScale = float(fmu_params.get("massScale", model.variables["massScale"].start or 1000.0))
    shift = np.array([0.0, 0.0, fmu.z_shift])
    normals = np.asarray(contacts.normals, float)
    starts = contacts.points + shift + (R + o.approach_gap) * normals
    params = {"gamma": o.gamma, "ct": o.ct, "cTable": o.cTable, **fmu_params, "fCrit": drive.f_filter}
    for f in range(3):
        for k, ax in enumerate("xyz"):
            params[f"c{f}{ax}0"] = float(starts[f][k])
    rng = np.random.default_rng(sensor.seed)
    n_ctrl = max(1, int(round(1.0 / (design.rate * o.dt))))
    Ts = n_ctrl * o.dt
    a_drive = math.exp(-o.dt / drive.tau)
    a_sens = math.exp(-o.dt / sensor.tau)
    gap = o.approach_gap
    mass = float(plant["rho"]) * fmu.mass_per_density
    weight = mass * G

    # path: emulated lengths from the physical peak acceleration (module doc)
    a_fmu = path.a_peak / massScale
    d_seg = a_fmu * path.segment_time ** 2 / QUINTIC_PEAK
    T_seg, hold = path.segment_time, path.hold

    s = np.zeros(3)          # drive position (advance from the approach start), m
    u = np.zeros(3)          # commanded advance (controller output), m
    e_prev = np.zeros(3)
    meas_lag = np.zeros(3)
    meas = np.zeros(3)
    ref = np.zeros(3)
    phase = "approach"
    t_force = None
    t_carry = None
    t_release = None
    t_place = 0.0
    segs: list = []
    settled_since = None
    z_table = 0.0
    rows = []
    slip = np.zeros(3)
    settle_err = None
    outputs = _outputs(model)
    max_u = gap + o.max_advance
    with CoSimulation(model, params, outputs=outputs, inputs={f"c{f}{ax}Ref": float(starts[f][k]) for f in range(3) for k, ax in enumerate("xyz")}) as sim:
        out = sim.outputs()
        step = 0
        ref0 = None
        while True:
            t = sim.time
            fn = np.array([out[f"fn{f}"] for f in range(3)])
            # sensor: lag at the FMU step, sampled with noise at the controller rate
            meas_lag = a_sens * meas_lag + (1 - a_sens) * fn
            # ---- phase logic
            if phase == "approach":
                u = np.full(3, gap * _smoothstep(t / o.approach_time))
                if t >= o.approach_time:
                    phase, t_force = "force", t
            elif phase == "force":
                tf = t - t_force
                true_err = np.abs(fn - thresholds) / thresholds
                if tf >= o.ramp_time and np.all(true_err < o.settle_band):
                    settled_since = t if settled_since is None else settled_since
                else:
                    settled_since = None
                if settled_since is not None and t - settled_since >= o.settle_window:
                    settle_err = (fn - thresholds) / thresholds
                    phase, t_carry = "carry", t
                    p0 = np.zeros(3)
                    p1 = p0 + [0, 0, d_seg]
                    p2 = p1 + [d_seg, 0, 0]
                    p3 = p2 - [0, 0, d_seg]
                    t1 = t + T_seg + hold
                    t2 = t1 + T_seg + hold
                    segs = [(t, T_seg, p0, p1), (t1, T_seg, p1, p2), (t2, T_seg, p2, p3)]
                    t_place = t2 + T_seg
                    t_release = t_place + 2 * hold
                    comz0, z_place = out["comz"], None
                elif tf >= o.force_time_max:
                    settle_err = (fn - thresholds) / thresholds
                    phase = "failed"
            elif phase == "carry":
                if t < segs[0][0] + T_seg:
                    z_table = -path.table_drop * _smoothstep((t - segs[0][0]) / T_seg)
                elif t >= t_place:
                    # the place table comes up under the object (its bottom sagged by the COM's drop)
                    if z_place is None:
                        z_place = min(0.0, out["comz"] - comz0)
                    z_table = -path.table_drop + (path.table_drop + z_place) * _smoothstep((t - t_place) / hold)
                if t >= t_release:
                    phase = "release"
                    t_rel0, x = t, 0.0
                    u_rel = u.copy()
            elif phase == "release":
                x = _smoothstep((t - t_rel0) / o.release_time)
                if x >= 1.0:
                    break
            if phase == "failed":
                break
            # ---- controller (force phases), at its rate
            if step % n_ctrl == 0:
                meas = meas_lag + sensor.bias + sensor.noise * rng.standard_normal(3)
                if phase in ("force", "carry"):
                    ref = thresholds * _smoothstep((t - t_force) / o.ramp_time)
                    e = ref - meas
                    u = u + design.kp * (e - e_prev) + design.ki * Ts * e
                    u = np.clip(u, 0.0, max_u)
                    e_prev = e
                elif phase == "release":
                    ref = np.zeros(3)
                    u = u_rel - 1e-3 * x
            s = a_drive * s + (1 - a_drive) * u if phase != "approach" else u.copy()
            off = _path_offset(t, segs) if segs else np.zeros(3)
            cmd = {}
            for f in range(3):
                c = starts[f] - s[f] * normals[f] + off
                for k, ax in enumerate("xyz"):
                    cmd[f"c{f}{ax}Ref"] = float(c[k])
            cmd["zTable"] = z_table
            out = sim.step(o.dt, cmd)
            step += 1
            if phase == "carry" and sim.time <= t_place + 1e-12:
                slip += o.dt * np.array([out[f"slipRate{f}"] for f in range(3)])
            rows.append((t + o.dt, phase, *ref, *meas, *u, *s, *off, z_table))
        fmu_trace = sim.trace()
    cols = (["time", "phase"] + [f"ref{f}" for f in range(3)] + [f"meas{f}" for f in range(3)] + [f"u{f}" for f in range(3)]
            + [f"s{f}" for f in range(3)] + ["pathx", "pathy", "pathz", "zTableCmd"])
    orch = pd.DataFrame(rows, columns=cols)
    trace = fmu_trace.iloc[1:len(orch) + 1].reset_index(drop=True)
    trace = pd.concat([trace, orch.drop(columns=["time"])], axis=1)
    tips = sum(trace[[f"c{f}x", f"c{f}y", f"c{f}z"]].to_numpy() for f in range(3)) / 3
    com = trace[["comx", "comy", "comz"]].to_numpy()
    rel = com - tips
    carry = (trace.phase == "carry").to_numpy()
    if carry.any():
        i0 = int(np.flatnonzero(carry)[0])
        disp = np.linalg.norm(rel - rel[i0], axis=1)
    else:
        disp = np.zeros(len(trace))
    trace["object_slip"] = np.where(carry | (trace.phase == "release").to_numpy(), disp, 0.0)
    trace["slip_accum0"], trace["slip_accum1"], trace["slip_accum2"] = [np.cumsum(np.where(carry & (trace.time.to_numpy() <= t_place + 1e-12), trace[f"slipRate{f}"], 0.0)) * o.dt for f in range(3)]

    checks = {"thresholds_N": thresholds.tolist(), "weight_N": weight, "mass_kg": mass,
              "settle_error_rel": None if settle_err is None else settle_err.tolist(),
              "settled": phase != "failed",
              "settle_time_s": None if t_carry is None else float(t_carry - t_force),
              "path": {"a_peak_physical_m_s2": path.a_peak, "a_peak_fmu_m_s2": a_fmu, "segment_time_fmu_s": T_seg,
                       "emulated_segment_mm": d_seg * 1e3, "physical_up_mm": path.up * 1e3, "physical_across_mm": path.across * 1e3,
                       **{f"physical_{k}": v for k, v in path.physical_times().items()}, "table_drop_mm": path.table_drop * 1e3}}
    if phase == "failed":
        err = np.abs(settle_err)
        worst = int(np.argmax(err))
        reason = (f"forces did not settle within {o.settle_band:.0%} of the thresholds in {o.force_time_max:g} s of force control: "
                  f"finger {worst + 1} off by {settle_err[worst]:+.1%}")
        fslip = np.array([trace[f"slipping{f}"].to_numpy()[trace.phase == "force"].mean() for f in range(3)])
        if fslip.max() > 0.05:
            reason += f"; finger {int(np.argmax(fslip)) + 1} slipping {fslip.max():.0%} of the force-control time (object sliding)"
        checks.update({"carry_force_dev_rel": None, "finger_slip_mm": None, "object_slip_max_mm": None, "dropped": None})
        return ExecutionResult(False, reason, checks, design, plant, trace)
    # the checks run over the carry until the place table comes back (set-down excluded)
    held = carry & (trace.time.to_numpy() <= t_place + 1e-12)
    fn_c = np.stack([trace[f"fn{f}"].to_numpy()[held] for f in range(3)], axis=1)
    dev = np.max(np.abs(fn_c - thresholds) / thresholds, axis=0)
    obj_slip = float(trace.object_slip.to_numpy()[held].max())
    dropped = obj_slip > o.drop_tol
    table_left = float(np.abs(trace.fTablez.to_numpy()[held & (trace.time.to_numpy() > segs[0][0] + T_seg) & (trace.time.to_numpy() < t_place)]).max())
    checks.update({"carry_force_dev_rel": dev.tolist(), "finger_slip_mm": (slip * 1e3).tolist(),
                   "object_slip_max_mm": obj_slip * 1e3, "dropped": bool(dropped), "table_force_in_air_N": table_left,
                   "slip_tol_mm": o.slip_tol * 1e3, "drop_tol_mm": o.drop_tol * 1e3, "carry_band_rel": o.carry_band,
                   "settle_band_rel": o.settle_band})
    problems = []
    if dropped:
        problems.append(f"object dropped/slid {obj_slip * 1e3:.2f} mm relative to the fingertips (tolerance {o.drop_tol * 1e3:g} mm)")
    if slip.max() > o.slip_tol:
        w = int(np.argmax(slip))
        problems.append(f"finger {w + 1} slipped {slip[w] * 1e3:.2f} mm during the carry (tolerance {o.slip_tol * 1e3:g} mm)")
    if dev.max() > o.carry_band:
        w = int(np.argmax(dev))
        problems.append(f"finger {w + 1} force left the band: {dev[w]:.1%} off its threshold (band {o.carry_band:.0%})")
    if table_left > 0.05 * weight:
        problems.append(f"the object still touched the lowered table ({table_left:.3f} N)")
    if problems:
        return ExecutionResult(False, "; ".join(problems), checks, design, plant, trace)
    reason = (f"carried and set down: forces settled to {np.max(np.abs(settle_err)):.1%} of the thresholds in "
              f"{checks['settle_time_s']:.2f} s, stayed within {dev.max():.1%} during the carry; object slip "
              f"{obj_slip * 1e3:.3f} mm, largest finger slip {slip.max() * 1e3:.3f} mm")
    return ExecutionResult(True, reason, checks, design, plant, trace)


# ----------------------------------------------------------------------------- robustness

PERTURBATIONS = {"nominal": {}, "E +20%": {"E": 1.2}, "E -20%": {"E": 0.8}, "mu +20%": {"mu": 1.2}, "mu -20%": {"mu": 0.8},
                 "mass +20%": {"rho": 1.2}, "mass -20%": {"rho": 0.8}}


def perturbed(planning: dict, factors: dict) -> dict:
    base = {**DEFAULT_MATERIAL, **planning}
    return {**base, **{k: base[k] * v for k, v in factors.items()}}


def outcome_row(name: str, res: ExecutionResult, **extra) -> dict:
    c = res.checks
    return {"case": name, **extra, "success": res.success,
            "settle_err_max_pct": None if c["settle_error_rel"] is None else 100 * float(np.max(np.abs(c["settle_error_rel"]))),
            "settle_time_s": c["settle_time_s"],
            "carry_dev_max_pct": None if c["carry_force_dev_rel"] is None else 100 * float(np.max(c["carry_force_dev_rel"])),
            "object_slip_mm": c["object_slip_max_mm"],
            "finger_slip_max_mm": None if c["finger_slip_mm"] is None else float(np.max(c["finger_slip_mm"])),
            "reason": res.reason}


def robustness(fmu: BodyFMU, contacts: GraspContacts, thresholds, planning: dict | None = None,
               cases: dict | None = None, scale: float = 1.0, **kwargs) -> tuple[pd.DataFrame, dict]:
    """Execute the same plan (thresholds x ``scale``, controller from the planning model) against
    perturbed plants; returns the outcome table and the results by case."""
    planning = {**DEFAULT_MATERIAL, **(planning or {})}
    th = np.asarray(thresholds, float) * scale
    design = kwargs.pop("design", None) or design_controller(th, planning, kwargs.get("drive", DriveModel()),
                                                             kwargs.get("sensor", SensorModel()), kwargs.get("spec", DesignSpec()))
    rows, results = [], {}
    for name, factors in (cases or PERTURBATIONS).items():
        res = execute(fmu, contacts, th, planning, perturbed(planning, factors), design=design, **kwargs)
        results[name] = res
        rows.append(outcome_row(name, res, scale=scale, **{k: planning[k] * v for k, v in factors.items()}))
    return pd.DataFrame(rows), results


WORST_CASES = {"mu -20%": {"mu": 0.8}, "mass +20%": {"rho": 1.2}, "mu -20% & mass +20%": {"mu": 0.8, "rho": 1.2}}


def threshold_margin(fmu: BodyFMU, contacts: GraspContacts, thresholds, planning: dict | None = None,
                     scales=(0.5, 0.75, 1.0, 1.25, 1.5), cases: dict | None = None, **kwargs) -> tuple[float | None, pd.DataFrame]:
    """Smallest threshold scale (from ``scales``, ascending) at which every case of ``cases`` (default
    the binding perturbations: friction down, mass up, both) succeeds; scales below it are run until a
    failure is found. Returns (scale or None, table of every run)."""
    cases = cases or WORST_CASES
    tables = []
    best = None
    for scale in sorted(scales):
        table, _ = robustness(fmu, contacts, thresholds, planning, cases=cases, scale=scale, **kwargs)
        tables.append(table)
        if table.success.all():
            best = scale
            break
    return best, pd.concat(tables, ignore_index=True)


def capacity_margin(thresholds, normals, mu: float, weight: float, load_factor: float) -> float:
    """Smallest threshold scale whose holding capacity (closing.holding_capacity, torques ignored)
    carries ``load_factor`` x ``weight``: a static estimate for the scale search."""
    from .closing import holding_capacity

    cap = holding_capacity(np.asarray(thresholds, float), np.asarray(normals, float), mu)
    return load_factor * weight / cap if cap > 0 else float("inf")


# ----------------------------------------------------------------------------- outputs

def plot_execution(res: ExecutionResult, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = res.trace
    fig, axes = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    ax = axes[0]
    for f in range(3):
        line, = ax.plot(tr.time, tr[f"fn{f}"], label=f"finger {f + 1} true")
        ax.plot(tr.time, tr[f"meas{f}"], color=line.get_color(), alpha=0.35, lw=0.7, label=f"finger {f + 1} measured")
        ax.plot(tr.time, tr[f"ref{f}"], color=line.get_color(), ls="--", lw=1, label=f"finger {f + 1} reference")
    for ph in ("force", "carry", "release"):
        t = tr.time[tr.phase == ph]
        if len(t):
            axes[0].axvline(t.iloc[0], color="k", lw=0.6, ls=":")
            axes[1].axvline(t.iloc[0], color="k", lw=0.6, ls=":")
            axes[0].text(t.iloc[0], ax.get_ylim()[1] * 0.95 if ax.get_ylim()[1] > 0 else 0, f" {ph}", fontsize=8, va="top")
    ax.set_ylabel("normal force [N]")
    ax.set_title(("SUCCESS: " if res.success else "FAILED: ") + res.reason[:110], fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6, ncol=3)
    ax = axes[1]
    ax.plot(tr.time, tr.object_slip * 1e3, "k", label="object slip (COM vs fingertips)")
    for f in range(3):
        ax.plot(tr.time, tr[f"slip_accum{f}"] * 1e3, label=f"finger {f + 1} accumulated slip")
    ax.plot(tr.time, (tr.pathz) * 1e3 * 10, color="0.6", ls="--", lw=0.8, label="hand height x10 [mm]")
    ax.set_xlabel("FMU time [s] (inertia scaled; see the execution module doc)")
    ax.set_ylabel("slip [mm]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_design(design: ControllerDesign, path: Path) -> None:
    import control as ct
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    L = _loop(1.0, design.normalised["kp_times_k"], design.normalised["ki_times_k_per_s"], design.drive, design.sensor, design.Ts)
    w = np.geomspace(0.05, 0.99 * math.pi / design.Ts, 400)
    mag, ph, w = ct.frequency_response(L, w).magnitude, ct.frequency_response(L, w).phase, w
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    axes[0].semilogx(w / (2 * math.pi), 20 * np.log10(np.squeeze(mag)), label="|L| [dB]")
    axes[0].semilogx(w / (2 * math.pi), np.degrees(np.unwrap(np.squeeze(ph))) , label="phase L [deg]")
    axes[0].axhline(0, color="k", lw=0.6)
    axes[0].axhline(-180, color="k", lw=0.6, ls=":")
    n = design.nominal
    axes[0].set_title(f"loop: GM {n['gain_margin_db']:.1f} dB, PM {n['phase_margin_deg']:.0f} deg, crossover {n['crossover_hz']:.2f} Hz", fontsize=9)
    axes[0].set_xlabel("frequency [Hz] (FMU clock)")
    axes[0].grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    t, y = design_step_response(design)
    axes[1].plot(t, y)
    axes[1].axhspan(0.98, 1.02, color="g", alpha=0.15)
    axes[1].axvline(n["settling_time_s"], color="k", ls=":", lw=0.8)
    axes[1].set_title(f"step: 2 % settling {n['settling_time_s']:.3f} s, overshoot {n['overshoot_pct']:.1f} %, "
                      f"bandwidth {n['bandwidth_hz']:.2f} Hz", fontsize=9)
    axes[1].set_xlabel("time [s] (FMU clock)")
    axes[1].set_ylabel("force / reference")
    axes[1].grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_execution_outputs(res: ExecutionResult, directory: Path, stem: str = "execution", *,
                            parquet: bool = True, csv: bool = True, plots: bool = True) -> list[Path]:
    """Trace (CSV and/or Parquet), report JSON (summary and controller), closed-loop plot, design plot."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    if csv:
        files = write_trace(res.trace, directory, f"{stem}_trace", parquet=parquet)
    else:
        files = [directory / f"{stem}_trace.parquet"]
        res.trace.to_parquet(files[0], index=False)
    report = {"summary": res.summary(), "controller": res.design.to_dict()}
    (directory / f"{stem}_report.json").write_text(json.dumps(report, indent=2, default=_json_default))
    files.append(directory / f"{stem}_report.json")
    if plots:
        plot_execution(res, directory / f"{stem}_forces.png")
        plot_design(res.design, directory / "controller_design.png")
        files += [directory / f"{stem}_forces.png", directory / "controller_design.png"]
    return files


def _json_default(x):
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return str(x)


def write_robustness(table: pd.DataFrame, directory: Path) -> list[Path]:
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    table.to_csv(directory / "robustness.csv", index=False)
    lines = ["| case | scale | success | settle err % | settle s | carry dev % | object slip mm | finger slip mm | reason |",
             "|---|---|---|---|---|---|---|---|---|"]

    def f(x, fmt):
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, fmt)

    for r in table.to_dict("records"):
        lines.append(f"| {r['case']} | {r.get('scale', 1.0):g} | {r['success']} | {f(r['settle_err_max_pct'], '.1f')} | "
                     f"{f(r['settle_time_s'], '.2f')} | {f(r['carry_dev_max_pct'], '.1f')} | {f(r['object_slip_mm'], '.3f')} | "
                     f"{f(r['finger_slip_max_mm'], '.3f')} | {r['reason']} |")
    (directory / "robustness.md").write_text("\n".join(lines) + "\n")
    return [directory / "robustness.csv", directory / "robustness.md"]


@dataclass
class ExecutionRun:
    """What :func:`run_execution` did: the execution against the plant, its controller, optionally the
    robustness table and the threshold-margin search, and the wall time of each part (s)."""

    result: ExecutionResult
    design: ControllerDesign
    plant_factors: dict
    scale: float
    options: ExecutionOptions = ExecutionOptions()
    robustness: pd.DataFrame | None = None
    margin: float | None = None
    margin_scales: tuple | None = None
    margin_cases: dict | None = None
    margin_table: pd.DataFrame | None = None
    timings: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """JSON-able numbers of the run (the scenario summary's ``execution`` section)."""
        r, c, n = self.result, self.result.checks, self.design.nominal
        out = {
            "status": "done", "success": bool(r.success), "reason": r.reason,
            "thresholds_scale": self.scale, "references_N": c["thresholds_N"],
            "plant_factors": self.plant_factors, "plant_SI": {k: r.plant[k] for k in ("E", "mu", "rho") if k in r.plant},
            "settled": c["settled"], "settle_error_rel": c["settle_error_rel"], "settle_time_s": c["settle_time_s"],
            "carry_force_dev_rel": c["carry_force_dev_rel"], "object_slip_max_mm": c["object_slip_max_mm"],
            "finger_slip_mm": c["finger_slip_mm"], "dropped": c["dropped"],
            "criteria": {"settle_band_rel": self.options.settle_band, "carry_band_rel": self.options.carry_band,
                         "slip_tol_mm": self.options.slip_tol * 1e3, "drop_tol_mm": self.options.drop_tol * 1e3},
            "controller": {"rate_hz": self.design.rate, "kp_m_per_N": self.design.kp.tolist(), "ki_m_per_Ns": self.design.ki.tolist(),
                           "gain_margin_db": n["gain_margin_db"], "phase_margin_deg": n["phase_margin_deg"],
                           "crossover_hz": n["crossover_hz"], "bandwidth_hz": n.get("bandwidth_hz"),
                           "settling_time_s": n.get("settling_time_s"), "overshoot_pct": n.get("overshoot_pct"),
                           "meets_minimums": self.design.ok(),
                           "minimums": {"gain_margin_db": self.design.spec.min_gm_db, "phase_margin_deg": self.design.spec.min_pm_deg}},
            "path": c["path"],
            "robustness": None, "threshold_margin": None,
        }
        if self.robustness is not None:
            t = self.robustness
            out["robustness"] = {"cases": int(len(t)), "passed": int(t.success.sum()),
                                 "failed": [str(x) for x in t.case[~t.success]],
                                 "rows": json.loads(t.to_json(orient="records"))}
        if self.margin_scales:
            out["threshold_margin"] = {"smallest_scale": self.margin, "scales_tried": sorted(self.margin_scales),
                                       "cases": list(self.margin_cases or WORST_CASES),
                                       "meaning": "smallest scale of the closing's thresholds (from scales_tried) at which "
                                                  "every case succeeds; null: none of them"}
        out["timings_s"] = dict(self.timings)
        return out

    def write(self, directory: Path, *, parquet: bool = True, csv: bool = True, plots: bool = True) -> list[Path]:
        """Traces, controller report, plots, robustness table and margin runs into ``directory``."""
        directory = Path(directory)
        files = write_execution_outputs(self.result, directory, parquet=parquet, csv=csv, plots=plots)
        if self.robustness is not None:
            files += write_robustness(self.robustness, directory)
        if self.margin_table is not None:
            self.margin_table.to_csv(directory / "threshold_margin.csv", index=False)
            files.append(directory / "threshold_margin.csv")
        return files


def perturbation_cases(E: float = 0.2, mu: float = 0.2, mass: float = 0.2, *, nominal: bool = True) -> dict:
    """Robustness cases: each of E, mu and the mass (density) up and down by its relative factor (0: none)."""
    cases = {"nominal": {}} if nominal else {}
    for name, key, x in (("E", "E", E), ("mu", "mu", mu), ("mass", "rho", mass)):
        if x:
            cases[f"{name} +{100 * x:g}%"] = {key: 1 + x}
            cases[f"{name} -{100 * x:g}%"] = {key: 1 - x}
    return cases


def worst_cases(mu: float = 0.2, mass: float = 0.2) -> dict:
    """The binding perturbations for the threshold margin: friction down, mass up, both."""
    out = {}
    if mu:
        out[f"mu -{100 * mu:g}%"] = {"mu": 1 - mu}
    if mass:
        out[f"mass +{100 * mass:g}%"] = {"rho": 1 + mass}
    if mu and mass:
        out[f"mu -{100 * mu:g}% & mass +{100 * mass:g}%"] = {"mu": 1 - mu, "rho": 1 + mass}
    return out


def run_execution(fmu: BodyFMU, contacts: GraspContacts, thresholds, planning: dict | None, directory: Path | None = None, *,
                  plant_factors: dict | None = None, scale: float = 1.0, robustness_cases: bool | dict = False,
                  margin_scales=None, margin_cases: dict | None = None, drive: DriveModel = DriveModel(),
                  sensor: SensorModel = SensorModel(), spec: DesignSpec = DesignSpec(), path: CarryPath = CarryPath(),
                  options: ExecutionOptions = ExecutionOptions(), progress=None) -> ExecutionRun:
    """Everything of an ``execution`` stage in one call (the scenario pipeline's): design the controller
    for the thresholds x ``scale`` on the planning model, execute against the plant (planning material x
    ``plant_factors``, keys E, mu, rho), optionally the robustness table (``True``: E, mu, mass +-20 %;
    or a dict of cases as :data:`PERTURBATIONS`) and the threshold-margin search over
    ``margin_scales`` (cases ``margin_cases``, default :data:`WORST_CASES`). Writes the outputs into
    ``directory`` when given. ``progress(stage)`` is called before each part."""
    import time

    say = progress or (lambda stage: None)
    planning = {**DEFAULT_MATERIAL, **(planning or {})}
    factors = {k: float(v) for k, v in (plant_factors or {}).items() if float(v) != 1.0}
    base = np.asarray(thresholds, float)
    th = base * scale
    timings = {}
    t0 = time.perf_counter()
    design = design_controller(th, planning, drive, sensor, spec)
    kw = dict(drive=drive, sensor=sensor, spec=spec, path=path, options=options)
    res = execute(fmu, contacts, th, planning, perturbed(planning, factors), design=design, **kw)
    timings["execution"] = round(time.perf_counter() - t0, 3)
    run = ExecutionRun(res, design, {"E": 1.0, "mu": 1.0, "rho": 1.0, **factors}, float(scale), options, timings=timings)
    if robustness_cases:
        say("robustness")
        t0 = time.perf_counter()
        cases = dict(PERTURBATIONS if robustness_cases is True else robustness_cases)
        reuse = not factors and cases.get("nominal", None) == {}
        if reuse:  # the nominal plant is the execution just run (same plan, controller and seed)
            cases.pop("nominal")
        table, _ = robustness(fmu, contacts, base, planning, cases=cases, scale=scale, design=design, **kw)
        if reuse:
            table = pd.concat([pd.DataFrame([outcome_row("nominal", res, scale=float(scale))]), table], ignore_index=True)
        run.robustness = table
        timings["robustness"] = round(time.perf_counter() - t0, 3)
    if margin_scales:
        say("threshold margin")
        t0 = time.perf_counter()
        run.margin_cases = dict(margin_cases or WORST_CASES)
        run.margin_scales = tuple(float(x) for x in margin_scales)
        run.margin, run.margin_table = threshold_margin(fmu, contacts, base, planning, scales=run.margin_scales,
                                                        cases=run.margin_cases, **kw)
        timings["threshold_margin"] = round(time.perf_counter() - t0, 3)
    if directory is not None:
        files = run.write(directory)
        (Path(directory) / "execution_summary.json").write_text(
            json.dumps({**run.summary(), "files": [f.name for f in files]}, indent=2, default=_json_default))
    return run
