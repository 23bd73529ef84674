"""A validated scenario resolved once into the SI options the stages take.

:func:`resolve` reads the material file once, converts every millimetre and degree of the
scenario into SI, and builds the option objects of the layers below with the same field names as
the scenario (``simulation.step`` -> :attr:`ClosingOptions.step`, ``execution.sensor.lag`` ->
:attr:`SensorModel.lag`). The pipeline's stages (:mod:`orchestrator.run.pipeline`) take a
:class:`RunOptions` and never read the scenario again; the scenario object stays in it only for
what is written about the run (its hash, its copy in the result folder).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError
from ..model.interface import GRASP_BODY_PARAMETER, law_parameters, law_values
from ..model.material import Law, make_law
from ..sim.options import (CarryPath, ClosingOptions, DesignSpec, DriveModel, ExecutionOptions, QuasiStaticOptions,
                           SensorModel)
from .inputs import inputs_hash
from .scenario import Scenario, material_values

MM = 1e-3


@dataclass(frozen=True)
class ObjectOptions:
    """What to mesh and where it is: a primitive (``shape``, ``dims`` in m; cylinder ``axis``) or a
    surface file (``mesh_file``, ``mesh_scale`` m per file unit, ``union`` of its bodies); target ``nodes``; poses in the
    user's units as the robot controller takes them (mm, ZYZ deg); density kg/m^3; ``settle``: turn the mesh onto its
    resting pose on the table (:mod:`orchestrator.geometry.resting`)."""

    shape: str | None
    dims: dict
    mesh_file: Path | None
    mesh_scale: float
    nodes: int | None
    pose_xyz_mm: tuple
    pose_zyz_deg: tuple
    base_pose_xyz_mm: tuple
    base_pose_zyz_deg: tuple
    density: float
    table_z_mm: float | None
    union: bool = False
    settle: bool = True


@dataclass(frozen=True)
class SynthesisOptions:
    """Algorithm 1 and its constraints (SI: m, rad; None: no such constraint)."""

    q1_max: float
    criterion: str
    weights: dict
    max_normal_tilt: float | None
    above_table: float | None
    max_normal_deviation: float | None
    max_side: float | None
    min_holding: float | None
    hand_reach: bool
    mu: float
    rank_by: str = "geometry"        # geometry (Algorithm 1's best) or closing (orchestrator.run.ranking)
    candidates: int = 8              # rank_by closing: the candidates closed
    rank_workers: int = 2            # rank_by closing: worker processes (1: in the run's process)
    rank_executor: str = "local"     # rank_by closing: local or dask (orchestrator.run.batch.map_tasks)
    rank_robustness: bool = False    # rank_by closing: also close at E and mu -+20 %
    rank_fallback: bool = True       # rank_by closing: the dynamic fallback of a failed quasi-static closing
    fingertip_fits: bool = True      # only surface points a fingertip fits (grasp.liftable.fingertip_fits)


@dataclass(frozen=True)
class ExecutionPlan:
    """The ``execution`` section as the options of :func:`orchestrator.sim.execution.run_execution`."""

    plant_factors: dict
    scale: float
    robustness_cases: dict | bool
    margin_scales: tuple | None
    margin_cases: dict | None
    drive: DriveModel
    sensor: SensorModel
    spec: DesignSpec
    path: CarryPath
    options: ExecutionOptions

    def kwargs(self) -> dict:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


@dataclass(frozen=True)
class RunOptions:
    """One scenario, resolved: everything the stages need, in SI."""

    scenario: Scenario = dataclasses.field(repr=False)
    name: str
    source: str | None
    object: ObjectOptions
    synthesis: SynthesisOptions
    fingertip_radius: float          # m
    finger_model: str                # the pregrasp's finger model: breakaway, coupled or independent
    closing_clutch: str              # the TorqueSwitch along hand paths: torque or pregrasp (finger_paths.CLUTCH_MODES)
    q_start: tuple | None            # rad, initial arm joints (None: the ready pose)
    law: Law                         # the body law (structure and values; its values are in body_parameters)
    body_parameters: dict            # grasp-body FMU parameters (FMU names, SI)
    inputs_sha256: str               # the resolved inputs' hash (orchestrator.run.inputs)
    closing: ClosingOptions
    method: str                      # the closing path: "quasistatic" or "dynamic" (orchestrator.sim.closing.METHODS)
    quasistatic: QuasiStaticOptions  # the quasi-static path's numerics
    paths: str                       # "straight" or "hand"
    execution: ExecutionPlan | None
    formats: tuple
    plots: bool
    animation: bool
    stop_after: str
    out_dir: str                     # the results root of outputs.dir

    def error(self, message: str, field: str) -> InputError:
        """An input error naming this scenario's file and ``field``."""
        return InputError(message, source=self.source, field=field)


def law_of(scn: Scenario, material: dict | None = None) -> Law:
    """The scenario's body law (its structure and parameter values, after the material file)."""
    m = dict(material if material is not None else material_values(scn))
    return make_law(m.pop("law"), **m)


def body_parameters(scn: Scenario, material: dict | None = None) -> dict:
    """Grasp-body FMU parameters (SI) of the scenario: scenario field -> FMU parameter, once. The
    law's run-time parameters (E, nu and its continuous shape parameters) are FMU parameters; its
    exponents are in the generated model (:func:`law_of`)."""
    law = law_of(scn, material)
    values = law_values(law)
    values.update({"rho": scn.object.density, "mu": scn.material.mu,
                   "R": scn.fingertip.radius * MM, "E1": scn.fingertip.E, "nu1": scn.fingertip.nu,
                   "kt": scn.material.k_t, "ct": scn.material.c_t, "gamma": scn.material.gamma,
                   "massScale": scn.simulation.mass_scale})
    assert set(values) - {v.name for v in law_parameters(law)} <= set(GRASP_BODY_PARAMETER), \
        "a scenario field maps to no FMU parameter"
    return values


def closing_options(scn: Scenario) -> ClosingOptions:
    """ClosingOptions of the scenario: its fields over the closing's defaults (the others stay)."""
    s = scn.simulation
    return dataclasses.replace(
        ClosingOptions(), step=s.step, end_time=s.end_time, force_cap=s.force_cap, safety=s.safety,
        max_depth=s.max_depth * MM, window=s.window, force_tol=s.force_tol, energy_tol=s.energy_tol,
        band_tol=s.band_tol, lift_drop=s.lift_drop * MM, lift_time=s.lift_time, lift_hold=s.lift_hold,
        slip_tol=s.slip_tol * MM, creep_tol=s.creep_tol * MM, gamma=scn.material.gamma, c_t=scn.material.c_t)


def execution_plan(scn: Scenario) -> ExecutionPlan | None:
    """The ``execution`` section in SI (None when it is absent or disabled); the FMU numerics follow
    the scenario's material, as the closing's."""
    from ..sim.execution.robustness import perturbation_cases, worst_cases

    e = scn.execution
    if e is None or not e.enabled:
        return None
    c, se, ca, su, r = e.controller, e.sensor, e.carry, e.success, e.robustness
    options = dataclasses.replace(
        ExecutionOptions(), step=e.step, approach_time=e.approach_time, ramp_time=e.ramp_time,
        force_time=su.force_time, settle_band=su.settle_band, settle_window=su.settle_window,
        carry_band=su.carry_band, slip_tol=su.slip_tol * MM, drop_tol=su.drop_tol * MM, gamma=scn.material.gamma,
        c_t=scn.material.c_t)
    return ExecutionPlan(
        plant_factors={"E": e.plant.E, "mu": e.plant.mu, "rho": e.plant.mass}, scale=e.thresholds_scale,
        robustness_cases=perturbation_cases(r.E, r.mu, r.mass) if r.enabled else False,
        margin_scales=r.margin_scales, margin_cases=worst_cases(r.mu, r.mass) if r.margin_scales else None,
        drive=DriveModel(drive_tau=c.drive_tau, drive_filter=c.drive_filter),
        sensor=SensorModel(noise=se.noise, bias=se.bias, lag=se.lag, seed=se.seed),
        spec=DesignSpec(rate=c.rate, series=c.series, min_gain_margin=c.min_gain_margin,
                        min_phase_margin=c.min_phase_margin, bound_gain_margin=c.bound_gain_margin,
                        bound_phase_margin=c.bound_phase_margin, max_crossover=c.max_crossover),
        path=CarryPath(up=ca.up * MM, across=ca.across * MM, peak_acceleration=ca.peak_acceleration,
                       segment_time=ca.segment_time, hold=ca.hold, table_drop=ca.table_drop * MM),
        options=options)


def _radians(deg: float | None) -> float | None:
    return None if deg is None else math.radians(deg)


def _mm(value: float | None) -> float | None:
    return None if value is None else value * MM


def resolve(scn: Scenario) -> RunOptions:
    """The scenario in SI options (the material file read once)."""
    o, s, c = scn.object, scn.synthesis, scn.synthesis.constraints
    dims = {} if o.shape is None else {k: v * MM for k, v in o.dimensions.model_dump().items() if v is not None}
    if o.shape == "cylinder":
        dims["axis"] = o.axis
    obj = ObjectOptions(o.shape, dims, None if o.mesh is None else scn.resolve(o.mesh), o.mesh_scale, o.nodes,
                        tuple(o.pose.xyz_mm), tuple(o.pose.zyz_deg), tuple(scn.arm.base_pose.xyz_mm),
                        tuple(scn.arm.base_pose.zyz_deg), o.density, scn.table.z, union=o.union,
                        settle=o.settle)
    syn = SynthesisOptions(s.q1_max, s.criterion, s.weights.model_dump(), _radians(c.max_normal_tilt),
                           _mm(c.above_table), _radians(c.max_normal_deviation), _mm(c.max_side), c.min_holding,
                           c.hand_reach, scn.material.mu, s.rank_by, s.candidates, s.rank_workers, s.rank_executor,
                           s.rank_robustness, s.rank_fallback, fingertip_fits=c.fingertip_fits)
    q_start = None if scn.arm.q_start_deg is None else tuple(math.radians(v) for v in scn.arm.q_start_deg)
    return RunOptions(scenario=scn, name=scn.name, source=scn.source, object=obj, synthesis=syn,
                      fingertip_radius=scn.fingertip.radius * MM, finger_model=scn.hand.finger_model,
                      closing_clutch=scn.hand.closing_clutch, q_start=q_start,
                      law=law_of(scn), body_parameters=body_parameters(scn), inputs_sha256=inputs_hash(scn),
                      closing=closing_options(scn), method=scn.simulation.method,
                      quasistatic=QuasiStaticOptions(), paths=scn.simulation.paths,
                      execution=execution_plan(scn), formats=tuple(scn.outputs.formats), plots=scn.outputs.plots,
                      animation=scn.outputs.animation,
                      stop_after=scn.stop_after, out_dir=scn.outputs.dir)
