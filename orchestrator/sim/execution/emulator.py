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
(``orchestrator.run.pipeline.run_execution_stage``, settings from the scenario's ``execution`` section).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ...grasp.liftable import GraspContacts
from ...fmu.cosim import FMUModel
from ...model.interface import out
from ..body import BodyFMU, GraspBody, per_axis, per_finger, per_finger_axis
from ..closing import G, finger_track
from ..options import QUINTIC_PEAK, CarryPath, DesignSpec, DriveModel, ExecutionOptions, SensorModel
from .design import PLANNING_DEFAULTS, ControllerDesign, design_controller

#: the outputs the execution logs every step
TRACE_OUTPUTS = (per_finger("fn", "ft", "delta", "slipping", "slipRate") + per_finger_axis("c", "f", "n")
                 + per_axis("com", "vcom", "fNet", "fTable") + [out("kineticEnergy"), out("mass")])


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
            spec: DesignSpec = DesignSpec(), path: CarryPath = CarryPath(), options: ExecutionOptions = ExecutionOptions(),
            paths=None) -> ExecutionResult:
    """Emulate the execution of a plan (module doc).

    ``paths``: the fingertip paths the closing took (None: straight lines along the inward normals;
    :class:`~orchestrator.sim.closing.HandPaths`: the motors' paths): the force controllers command
    each finger's advance along its inward contact normal, and the tip follows the same path as in the
    closing to that advance, so the execution presses where and how the thresholds were found.

    ``thresholds`` (3,) N: the planned per-finger forces (e.g. ``close_grasp(...).thresholds``);
    ``planning``: the material the plan and the controller were made with (FMU parameter names, SI;
    defaults :data:`~orchestrator.sim.execution.design.PLANNING_DEFAULTS`); ``plant``: the material
    of "reality" (defaults to ``planning``). ``contacts`` in the object frame (m). Returns the
    outcome, the checks with their numbers, the controller design and the closed-loop trace (FMU clock).
    """
    planning = {**PLANNING_DEFAULTS, **(planning or {})}
    plant = {**planning, **(plant or {})}
    thresholds = np.asarray(thresholds, float)
    design = design or design_controller(thresholds, planning, drive, sensor, spec)
    run = _Emulation(fmu, contacts, thresholds, plant, design, path, options, paths)
    trace = run.simulate()
    return _evaluate(run, trace)


class _Emulation:
    """The robot side of one execution, stepped against the body FMU: phases (approach, force,
    carry, release), the force controllers at their rate, the finger drives and the sensor."""

    def __init__(self, fmu: BodyFMU, contacts: GraspContacts, thresholds: np.ndarray, plant: dict,
                 design: ControllerDesign, path: CarryPath, o: ExecutionOptions, paths=None):
        self.fmu, self.thresholds, self.plant, self.design, self.path, self.o = fmu, thresholds, plant, design, path, o
        self.drive, self.sensor = design.drive, design.sensor
        R = float(plant["R"])
        # the closing's fingertip paths (table frame), the controlled coordinate is the advance along the
        # inward normal (FingerPaths.centre_at_penetration); the approach ends where each tip is expected
        # to meet the surface (the gap on straight paths)
        self.track = finger_track(contacts, fmu, R, o.approach_gap, paths)
        self.starts = self.track.starts
        self.touch = np.asarray(self.track.expected_touch, float)
        self.n_ctrl = max(1, int(round(1.0 / (design.rate * o.step))))
        self.Ts = self.n_ctrl * o.step
        self.a_drive = math.exp(-o.step / self.drive.drive_tau)
        self.a_sens = math.exp(-o.step / self.sensor.lag)
        self.mass = float(plant["rho"]) * fmu.mass_per_density
        self.weight = self.mass * G
        self.rng = np.random.default_rng(self.sensor.seed)
        # controller and drive state (m, N), phase bookkeeping (FMU clock, s)
        self.s, self.u, self.e_prev = np.zeros(3), np.zeros(3), np.zeros(3)
        self.meas_lag, self.meas, self.ref = np.zeros(3), np.zeros(3), np.zeros(3)
        self.phase = "approach"
        self.t_force = self.t_carry = self.t_release = None
        self.t_place = 0.0
        self.segs: list = []
        self.settled_since = None
        self.z_table = 0.0
        self.slip = np.zeros(3)
        self.settle_err = None
        self.max_u = float(self.touch.max()) + o.max_advance
        self.rows: list = []

    def simulate(self) -> pd.DataFrame:
        """Step the plant until the release is over (or the forces failed to settle); the trace of the
        FMU's outputs with the robot side's columns (reference, measured, command, drive, path)."""
        o = self.o
        model = FMUModel.load(self.fmu.path)
        fmu_params = {k: v for k, v in self.plant.items() if k in model.variables}
        self.massScale = float(fmu_params.get("massScale", model.variables["massScale"].start or 1000.0))
        # path: emulated lengths from the physical peak acceleration (module doc)
        self.a_fmu = self.path.peak_acceleration / self.massScale
        self.d_seg = self.a_fmu * self.path.segment_time ** 2 / QUINTIC_PEAK
        params = {"gamma": o.gamma, "ct": o.c_t, "cTable": o.cTable, **fmu_params, "fCrit": self.drive.drive_filter}
        with GraspBody(self.fmu, params, self.starts, list(TRACE_OUTPUTS), table_input=False, model=model) as body:
            vals = body.outputs()
            step = 0
            while True:
                t = body.time
                fn = body.fingers(vals, "fn")
                # sensor: lag at the FMU step, sampled with noise at the controller rate
                self.meas_lag = self.a_sens * self.meas_lag + (1 - self.a_sens) * fn
                if not self._phase(t, fn, vals):
                    break
                if step % self.n_ctrl == 0:
                    self._control(t)
                self.s = self.a_drive * self.s + (1 - self.a_drive) * self.u if self.phase != "approach" else self.u.copy()
                off = _path_offset(t, self.segs) if self.segs else np.zeros(3)
                centres = [self.track.centre_at_penetration(f, self.s[f]) + off for f in range(3)]
                vals = body.step(o.step, centres, self.z_table)
                step += 1
                if self.phase == "carry" and body.time <= self.t_place + 1e-12:
                    self.slip += o.step * body.fingers(vals, "slipRate")
                self.rows.append((t + o.step, self.phase, *self.ref, *self.meas, *self.u, *self.s, *off, self.z_table))
            fmu_trace = body.trace()
        cols = (["time", "phase"] + [f"ref{f}" for f in range(3)] + [f"meas{f}" for f in range(3)]
                + [f"u{f}" for f in range(3)] + [f"s{f}" for f in range(3)] + ["pathx", "pathy", "pathz", "zTableCmd"])
        orch = pd.DataFrame(self.rows, columns=cols)
        trace = fmu_trace.iloc[1:len(orch) + 1].reset_index(drop=True)
        return pd.concat([trace, orch.drop(columns=["time"])], axis=1)

    def _phase(self, t: float, fn: np.ndarray, vals: dict) -> bool:
        """Phase logic before the step at time t; False when the run is over."""
        o, path = self.o, self.path
        if self.phase == "approach":
            self.u = self.touch * _smoothstep(t / o.approach_time)
            if t >= o.approach_time:
                self.phase, self.t_force = "force", t
        elif self.phase == "force":
            tf = t - self.t_force
            true_err = np.abs(fn - self.thresholds) / self.thresholds
            if tf >= o.ramp_time and np.all(true_err < o.settle_band):
                self.settled_since = t if self.settled_since is None else self.settled_since
            else:
                self.settled_since = None
            if self.settled_since is not None and t - self.settled_since >= o.settle_window:
                self.settle_err = (fn - self.thresholds) / self.thresholds
                self.phase, self.t_carry = "carry", t
                self._plan_carry(t, vals)
            elif tf >= o.force_time:
                self.settle_err = (fn - self.thresholds) / self.thresholds
                self.phase = "failed"
        elif self.phase == "carry":
            T_seg, hold = path.segment_time, path.hold
            if t < self.segs[0][0] + T_seg:
                self.z_table = -path.table_drop * _smoothstep((t - self.segs[0][0]) / T_seg)
            elif t >= self.t_place:
                # the place table comes up under the object (its bottom sagged by the COM's drop)
                if self.z_place is None:
                    self.z_place = min(0.0, vals[out("com", None, "z")] - self.comz0)
                self.z_table = -path.table_drop + (path.table_drop + self.z_place) * _smoothstep((t - self.t_place) / hold)
            if t >= self.t_release:
                self.phase = "release"
                self.t_rel0, self.x = t, 0.0
                self.u_rel = self.u.copy()
        elif self.phase == "release":
            self.x = _smoothstep((t - self.t_rel0) / o.release_time)
            if self.x >= 1.0:
                return False
        return self.phase != "failed"

    def _plan_carry(self, t: float, vals: dict) -> None:
        """Up, across, down: quintic segments of the emulated length, with holds."""
        T_seg, hold = self.path.segment_time, self.path.hold
        p0 = np.zeros(3)
        p1 = p0 + [0, 0, self.d_seg]
        p2 = p1 + [self.d_seg, 0, 0]
        p3 = p2 - [0, 0, self.d_seg]
        t1 = t + T_seg + hold
        t2 = t1 + T_seg + hold
        self.segs = [(t, T_seg, p0, p1), (t1, T_seg, p1, p2), (t2, T_seg, p2, p3)]
        self.t_place = t2 + T_seg
        self.t_release = self.t_place + 2 * hold
        self.comz0, self.z_place = vals[out("com", None, "z")], None

    def _control(self, t: float) -> None:
        """One controller sample: measure (lag + bias + noise), then the PI in the force phases or
        the release ramp."""
        sensor, design = self.sensor, self.design
        self.meas = self.meas_lag + sensor.bias + sensor.noise * self.rng.standard_normal(3)
        if self.phase in ("force", "carry"):
            self.ref = self.thresholds * _smoothstep((t - self.t_force) / self.o.ramp_time)
            e = self.ref - self.meas
            self.u = self.u + design.kp * (e - self.e_prev) + design.ki * self.Ts * e
            self.u = np.clip(self.u, 0.0, self.max_u)
            self.e_prev = e
        elif self.phase == "release":
            self.ref = np.zeros(3)
            self.u = self.u_rel - 1e-3 * self.x


def _evaluate(run: _Emulation, trace: pd.DataFrame) -> ExecutionResult:
    """The checks of an execution from its trace: settling, carry force band, object and finger slip,
    drop, and the table left behind."""
    o, path, thresholds = run.o, run.path, run.thresholds
    tips = sum(trace[[out("c", f, "x"), out("c", f, "y"), out("c", f, "z")]].to_numpy() for f in range(3)) / 3
    com = trace[per_axis("com")].to_numpy()
    rel = com - tips
    carry = (trace.phase == "carry").to_numpy()
    if carry.any():
        i0 = int(np.flatnonzero(carry)[0])
        disp = np.linalg.norm(rel - rel[i0], axis=1)
    else:
        disp = np.zeros(len(trace))
    trace["object_slip"] = np.where(carry | (trace.phase == "release").to_numpy(), disp, 0.0)
    in_carry = carry & (trace.time.to_numpy() <= run.t_place + 1e-12)
    for f in range(3):
        trace[f"slip_accum{f}"] = np.cumsum(np.where(in_carry, trace[out("slipRate", f)], 0.0)) * o.step
    settle_err = run.settle_err
    checks = {"thresholds_N": thresholds.tolist(), "weight_N": run.weight, "mass_kg": run.mass,
              "settle_error_rel": None if settle_err is None else settle_err.tolist(),
              "settled": run.phase != "failed",
              "settle_time_s": None if run.t_carry is None else float(run.t_carry - run.t_force),
              "path": {"a_peak_physical_m_s2": path.peak_acceleration, "a_peak_fmu_m_s2": run.a_fmu,
                       "segment_time_fmu_s": path.segment_time, "emulated_segment_mm": run.d_seg * 1e3,
                       "physical_up_mm": path.up * 1e3, "physical_across_mm": path.across * 1e3,
                       **{f"physical_{k}": v for k, v in path.physical_times().items()}, "table_drop_mm": path.table_drop * 1e3}}
    if run.phase == "failed":
        err = np.abs(settle_err)
        worst = int(np.argmax(err))
        reason = (f"forces did not settle within {o.settle_band:.0%} of the thresholds in {o.force_time:g} s of force "
                  f"control: finger {worst + 1} off by {settle_err[worst]:+.1%}")
        fslip = np.array([trace[out("slipping", f)].to_numpy()[trace.phase == "force"].mean() for f in range(3)])
        if fslip.max() > 0.05:
            reason += f"; finger {int(np.argmax(fslip)) + 1} slipping {fslip.max():.0%} of the force-control time (object sliding)"
        checks.update({"carry_force_dev_rel": None, "finger_slip_mm": None, "object_slip_max_mm": None, "dropped": None})
        return ExecutionResult(False, reason, checks, run.design, run.plant, trace)
    # the checks run over the carry until the place table comes back (set-down excluded)
    held = in_carry
    fn_c = np.stack([trace[out("fn", f)].to_numpy()[held] for f in range(3)], axis=1)
    dev = np.max(np.abs(fn_c - thresholds) / thresholds, axis=0)
    obj_slip = float(trace.object_slip.to_numpy()[held].max())
    dropped = obj_slip > o.drop_tol
    time = trace.time.to_numpy()
    in_air = held & (time > run.segs[0][0] + path.segment_time) & (time < run.t_place)
    table_left = float(np.abs(trace[out("fTable", None, "z")].to_numpy()[in_air]).max())
    slip = run.slip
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
    if table_left > 0.05 * run.weight:
        problems.append(f"the object still touched the lowered table ({table_left:.3f} N)")
    if problems:
        return ExecutionResult(False, "; ".join(problems), checks, run.design, run.plant, trace)
    reason = (f"carried and set down: forces settled to {np.max(np.abs(settle_err)):.1%} of the thresholds in "
              f"{checks['settle_time_s']:.2f} s, stayed within {dev.max():.1%} during the carry; object slip "
              f"{obj_slip * 1e3:.3f} mm, largest finger slip {slip.max() * 1e3:.3f} mm")
    return ExecutionResult(True, reason, checks, run.design, run.plant, trace)
