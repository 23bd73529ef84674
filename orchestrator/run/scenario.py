"""Scenario files: what a user writes to run the whole pipeline (``softgrasp run`` / ``softgrasp batch``).

A scenario is a YAML mapping validated by the pydantic v2 model :class:`Scenario`. Every quantity has
a declared unit (in its description, and in ``json_schema_extra['unit']``); a bare number is taken
in that unit, a string with a unit is converted (``E: 4.928 MPa``, ``edge: 8 cm``). Unknown fields
are refused with the nearest valid name; every error is an :class:`~orchestrator.errors.InputError`
naming the file and the dotted field. Defaults come from the layers below: the body model's
interface (:mod:`orchestrator.model.interface`) and the simulation options
(:mod:`orchestrator.sim.options`), so validating a file loads neither scipy nor an FMU.

Sweeps are expanded by :mod:`orchestrator.run.sweeps`, the inputs hash is
:mod:`orchestrator.run.inputs`, the field reference (``scenarios/README.md``) is
:mod:`orchestrator.run.reference`, and :mod:`orchestrator.run.resolve` turns a validated scenario
into the SI options the stages take.
"""

from __future__ import annotations

import difflib
import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..errors import InputError
from ..grasp.defaults import ABOVE_TABLE_MM, MAX_NORMAL_DEVIATION_DEG, MAX_NORMAL_TILT_DEG, MIN_HOLDING
from ..model.interface import FOAM_DENSITY, FRICTION, PAPER_FOAM, STEEL_TIP, TIP_RADIUS, default
from ..model.material import DEFAULT_LAW, LAWS, Law, law_from_document, make_law, shape_parameters
from ..sim.options import CarryPath, ClosingOptions, DesignSpec, DriveModel, ExecutionOptions, SensorModel
from ..yaml_files import load_yaml

#: the closing's own defaults: the schema's simulation and damping defaults follow them
_CO = ClosingOptions()
#: the execution's defaults: the schema's execution section follows them
_DR, _SE, _DS, _CP, _EO = DriveModel(), SensorModel(), DesignSpec(), CarryPath(), ExecutionOptions()

__all__ = ["Scenario", "load_scenario", "load_scenarios", "validate", "material_values", "ScenarioError", "STAGES",
           "MAX_SWEEP_RUNS"]

#: Largest sweep expanded without an explicit larger limit (``softgrasp batch --max-runs``).
MAX_SWEEP_RUNS = 10_000

#: Pipeline stages in order; ``stop_after`` names one of them.
STAGES = ("synthesis", "pregrasp", "arm", "closing")


class ScenarioError(InputError):
    """A scenario that cannot be read or validated."""


# ----------------------------------------------------------------------------------------- units

def _quantity(unit: str):
    """Before-validator: a bare number in ``unit``, or a string/pair with its own unit converted to it."""

    def convert(v):
        if v is None or isinstance(v, bool):
            return v
        if isinstance(v, (int, float)):
            return float(v)
        if isinstance(v, str):
            try:  # PyYAML reads 4.928e6 (YAML 1.1 wants 4.928e+6) as a string
                return float(v)
            except ValueError:
                pass
        if isinstance(v, str) or (isinstance(v, (list, tuple)) and len(v) == 2 and isinstance(v[1], str)):
            from ..units import to_unit

            try:
                return to_unit(v, unit)
            except InputError as exc:
                raise ValueError(f"{exc.message} (expected a number in {unit} or a quantity with a unit)") from None
        return v

    return BeforeValidator(convert)


def Q(unit: str, default, description: str, **limits):
    """A float field in ``unit`` with a description that states the unit, the default and the range."""
    return Field(default, description=description, json_schema_extra={"unit": unit}, **limits)


Pa = Annotated[float, _quantity("Pa")]
mm = Annotated[float, _quantity("mm")]
OptMm = Annotated[Optional[float], _quantity("mm")]
Kgm3 = Annotated[float, _quantity("kg/m3")]
NsM2 = Annotated[float, _quantity("N.s/m2")]
NPerM = Annotated[float, _quantity("N/m")]
NsPerM = Annotated[float, _quantity("N.s/m")]
Sec = Annotated[float, _quantity("s")]
Newton = Annotated[float, _quantity("N")]
Deg = Annotated[float, _quantity("deg")]
OptDeg = Annotated[Optional[float], _quantity("deg")]


def _expects_number(annotation) -> bool:
    """A field annotation that takes numbers (float/int, optionally Optional or Annotated), not bool."""
    origin = getattr(annotation, "__origin__", None)
    if hasattr(annotation, "__metadata__"):  # Annotated[float, ...]
        return _expects_number(origin)
    if origin is Union:
        return any(_expects_number(a) for a in annotation.__args__ if a is not type(None))
    return annotation in (float, int)


def _number_items(annotation) -> bool:
    """A tuple/list annotation whose items are numbers."""
    origin = getattr(annotation, "__origin__", None)
    if origin is Union:
        return any(_number_items(a) for a in annotation.__args__ if a is not type(None))
    return origin in (tuple, list) and any(_expects_number(a) for a in getattr(annotation, "__args__", ()) if a is not Ellipsis)


_BOOL_MSG = ("expected a number, got the YAML boolean {!r} (yes/no/on/off/true/false are booleans in YAML; "
             "write the number)")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True, frozen=True)

    @field_validator("*", mode="before")
    @classmethod
    def _no_booleans_for_numbers(cls, value, info):
        """pydantic would read ``mu: yes`` as 1.0: refuse booleans where numbers are expected."""
        field = cls.model_fields.get(info.field_name)
        if field is None:
            return value
        if isinstance(value, bool) and _expects_number(field.annotation):
            raise ValueError(_BOOL_MSG.format(value))
        if isinstance(value, (list, tuple)) and _number_items(field.annotation) and any(isinstance(v, bool) for v in value):
            raise ValueError(_BOOL_MSG.format(next(v for v in value if isinstance(v, bool))))
        return value


# ---------------------------------------------------------------------------------------- object

class Pose(_Strict):
    """A frame given as a translation (mm) and ZYZ Euler angles (deg), as the robot controller takes it."""

    xyz_mm: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="translation, mm",
                                               json_schema_extra={"unit": "mm"})
    zyz_deg: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="ZYZ Euler angles A, B, C, deg",
                                                json_schema_extra={"unit": "deg"})


class Dimensions(_Strict):
    """Primitive dimensions (mm); which ones depend on the shape: sphere diameter (or radius); cube
    edge; box x, y, z; cylinder radius (or diameter) and length (its axis: ``object.axis``)."""

    diameter: OptMm = Q("mm", None, "sphere or cylinder diameter", gt=0, le=2000)
    radius: OptMm = Q("mm", None, "sphere or cylinder radius", gt=0, le=1000)
    edge: OptMm = Q("mm", None, "cube edge", gt=0, le=2000)
    x: OptMm = Q("mm", None, "box size along x", gt=0, le=2000)
    y: OptMm = Q("mm", None, "box size along y", gt=0, le=2000)
    z: OptMm = Q("mm", None, "box size along z", gt=0, le=2000)
    length: OptMm = Q("mm", None, "cylinder length", gt=0, le=2000)


_SHAPE_DIMS = {"sphere": ({"diameter", "radius"}, "diameter or radius"), "cube": ({"edge"}, "edge"),
               "box": ({"x", "y", "z"}, "x, y and z"), "cylinder": ({"radius", "diameter", "length"}, "radius (or diameter) and length")}


class ObjectSpec(_Strict):
    """The object to grasp: a primitive (``shape`` + ``dimensions``) or a closed surface file (``mesh``)."""

    shape: Optional[Literal["sphere", "cube", "box", "cylinder"]] = Field(
        None, description="primitive solid (give `dimensions`), or leave out and give `mesh`")
    dimensions: Optional[Dimensions] = Field(None, description="primitive dimensions, mm")
    axis: Literal["x", "y", "z"] = Field("x", description="cylinder axis in the object frame (x: lying on the table)")
    mesh: Optional[str] = Field(None, description="closed surface file (STL, OBJ, PLY...), path relative to the scenario file")
    mesh_scale: float = Field(1e-3, description="metres per mesh-file unit (1e-3: the file is in mm)", gt=0, le=10,
                              json_schema_extra={"unit": "m/unit"})
    union: bool = Field(False, description="mesh a `mesh` file of several bodies (e.g. a convex decomposition) as "
                        "their boolean union, which must be one body (default false: such a file is refused)")
    nodes: Optional[int] = Field(None, description="mesh resolution: target node count of the tetrahedral mesh "
                                 "(default: the paper's 182/162/226 for sphere/cube/cylinder, 200 otherwise)", ge=20, le=2000)
    pose: Pose = Field(Pose(xyz_mm=(700.0, 0.0, 40.0)), description="object frame WobjO (centre of mass, z up) in "
                       "the user frame WobjU; rotations about z only (the mesh frame's z stays up on the table)")
    density: Kgm3 = Q("kg/m3", FOAM_DENSITY, "density (the paper gives none; 50 kg/m^3 is a typical polyurethane foam)",
                      gt=0, le=20000)
    settle: bool = Field(True, description="turn the object onto the pose it comes to rest in on the table before the "
                         "synthesis (quasi-static toppling about its lowest mesh nodes; a body whose centre of mass lies "
                         "over its support, within the Hertz contact patch of its weight, stays as placed: the paper's "
                         "objects do). false: the mesh as given, on its lowest node")

    @model_validator(mode="after")
    def _one_geometry(self):
        if (self.shape is None) == (self.mesh is None):
            raise ValueError("give either `shape` (with `dimensions`) or `mesh`, not both or neither")
        if self.union and self.mesh is None:
            raise ValueError("`union` applies to a `mesh` file only")
        if self.shape is not None:
            names, what = _SHAPE_DIMS[self.shape]
            given = {k for k, v in (self.dimensions.model_dump() if self.dimensions else {}).items() if v is not None}
            extra = given - names
            if extra:
                raise ValueError(f"dimensions {sorted(extra)} do not apply to a {self.shape} (it takes {what})")
            need = {"sphere": [{"diameter"}, {"radius"}], "cube": [{"edge"}], "box": [{"x", "y", "z"}],
                    "cylinder": [{"radius", "length"}, {"diameter", "length"}]}[self.shape]
            if not any(n <= given for n in need):
                raise ValueError(f"a {self.shape} needs dimensions {what} (mm)")
        if abs(self.pose.zyz_deg[1]) > 1e-9:
            raise ValueError("object.pose.zyz_deg: B must be 0 (rotations about z only: the closing simulation "
                             "rests the object on the table in its mesh frame; rotate the mesh file instead)")
        return self


# -------------------------------------------------------------------------------------- material

_LAW_BASE = {p.name: p for p in Law.parameter_table()}
_LAW_SHAPE = shape_parameters()


def _law_field(name: str, default, note: str = ""):
    """A material-law field: unit, range and meaning from the law's own parameter table."""
    p = _LAW_BASE.get(name) or _LAW_SHAPE[name]
    laws = [law for law, cls in LAWS.items() if name in {q.name for q in cls.parameter_table()}]
    where = "" if name in _LAW_BASE else f" ({', '.join(laws)} only; default {p.default:g})"
    return Q(p.unit, default, p.doc + where + note, ge=p.low, le=p.high)


class Material(_Strict):
    """The object's material (the body law of every tetrahedron, orchestrator/model/material.py) and
    the finger-object contact (eqs. 4-10). Values from ``file`` (a material.yaml written by
    ``softgrasp identify``: law, E_Pa, nu and the law's shape parameters) are used unless the
    scenario sets the field itself."""

    file: Optional[str] = Field(None, description="material.yaml from `softgrasp identify`, relative to the scenario file")
    law: Literal[tuple(LAWS)] = Field(DEFAULT_LAW, description="body law: neo_hookean (E, nu), yeoh (+ c2, c3: rubbers "
                                      "and silicones), hyperfoam (+ alpha, alpha2, frac2: foams); see the README")
    E: Pa = _law_field("E", PAPER_FOAM.E, " (the paper's foam: 4.928 MPa)")
    nu: float = _law_field("nu", PAPER_FOAM.nu, " (the paper's foam: 0.39)")
    alpha: Optional[float] = _law_field("alpha", None)
    alpha2: Optional[float] = _law_field("alpha2", None)
    frac2: Optional[float] = _law_field("frac2", None)
    c2: Optional[float] = _law_field("c2", None)
    c3: Optional[float] = _law_field("c3", None)
    gamma: NsM2 = Q("N.s/m2", _CO.gamma, "contact damping constant of eq. 8 (the paper gives none; numerical)", ge=0, le=1e7)
    mu: float = Q("1", FRICTION, "fingertip-object friction coefficient", ge=0, le=5)
    k_t: NPerM = Q("N/m", default("kt"), "tangential stick stiffness (eq. 10)", gt=0, le=1e9)
    c_t: NsPerM = Q("N.s/m", _CO.c_t, "tangential stick damping (eq. 10)", ge=0, le=1e7)

    @model_validator(mode="after")
    def _law_parameters(self):
        if self.file is not None:  # checked with the file's values (material_values)
            return self
        _check_law(self.law, law_values(self), "material")
        return self


def law_values(m: Material) -> dict:
    """The law's parameters set in the section (E and nu always; shape parameters when given)."""
    out = {"E": m.E, "nu": m.nu}
    for name in _LAW_SHAPE:
        if getattr(m, name) is not None:
            out[name] = getattr(m, name)
    return out


def _check_law(name: str, values: dict, where: str, source: str | None = None):
    """The law ``name`` with ``values``; ValueError naming the field (``where.key``) otherwise."""
    known = {p.name for p in LAWS[name].parameter_table()}
    for key in values:
        if key not in known:
            raise ValueError(f"{where}.{key}: not a parameter of the {name} law (it has {', '.join(sorted(known))})"
                             + (f"; from {source}" if source else ""))
    try:
        return make_law(name, **values)
    except ValueError as exc:
        text = str(exc)
        hit = re.match(rf"{name}\.(\w+) (.*)", text)
        if hit:  # the law names its parameter: "hyperfoam.alpha must be ..."
            key, rest = hit.groups()
            text = f"{where}.{key}: {rest if rest.startswith('must') else key + ' ' + rest}"
        else:
            text = f"{where}: {text}"
        raise ValueError(text + (f" (from {source})" if source else "")) from None


class Fingertip(_Strict):
    """The hemispherical fingertips."""

    radius: mm = Q("mm", TIP_RADIUS * 1e3, "hemisphere radius", gt=0, lt=50)
    E: Pa = Q("Pa", STEEL_TIP.E, "Young's modulus (steel)", gt=0, le=1e13)
    nu: float = Q("1", STEEL_TIP.nu, "Poisson's ratio", gt=-1.0, lt=0.5)


class Hand(_Strict):
    """The Barrett hand."""

    model: Literal["BH8-280"] = Field("BH8-280", description="hand model (only the BH8-280 is modelled)")
    mount: Literal["flange"] = Field("flange", description="hand base bolted on the arm flange (FLANGE_T_HAND "
                                     "identity in orchestrator/kinematics/arm.py; no other mount is modelled)")
    finger_model: Literal["breakaway", "coupled", "independent"] = Field(
        "breakaway", description="the fingers of the pregrasp (and of the closing with closing_clutch: pregrasp): "
        "breakaway (default; the motor drives "
        "inner and outer 1:3 until the TorqueSwitch breaks away, then the outer alone: the coupled solution is "
        "preferred and the fingers that rely on a breakaway are reported), coupled (outer = inner/3 only; misses the "
        "2 deg tolerance on the paper's objects) or independent (inner and outer solved separately, not a motor state)")
    coupled: Optional[bool] = Field(None, description="older form of finger_model: true = coupled, false = "
                                    "independent; must agree with finger_model when both are given")
    closing_clutch: Literal["torque", "pregrasp"] = Field(
        "torque", description="the TorqueSwitch in the closing along hand paths: torque (default; it slips only "
        "under its breakaway torque, so from the open hand every motor closes its finger 1:3 and a finger whose "
        "pregrasp relies on a breakaway touches a few mm from its contact; the clutch torque at the thresholds "
        "is checked) or pregrasp (the fingers keep the pregrasp's breakaway state: a broken-away finger closes "
        "with its outer joint alone, 45-80 deg off its contact normal on the paper grasps)")

    @model_validator(mode="before")
    @classmethod
    def _finger_model(cls, data):
        if isinstance(data, dict) and isinstance(data.get("coupled"), bool):
            want = "coupled" if data["coupled"] else "independent"
            if "finger_model" in data and data["finger_model"] != want:
                raise ValueError(f"hand.coupled: {str(data['coupled']).lower()} contradicts hand.finger_model: "
                                 f"{data['finger_model']}")
            data = {**data, "finger_model": want}
        return data


class Arm(_Strict):
    """The arm carrying the hand."""

    model: Literal["Viper s1700D"] = Field("Viper s1700D", description="arm model (Adept Viper s1700D)")
    base_pose: Pose = Field(Pose(), description="user frame WobjU in the arm base frame (its z must stay vertical)")
    q_start_deg: Optional[tuple[float, float, float, float, float, float]] = Field(
        None, description="initial arm joints, deg (default the ready pose 90 -15 60 0 45 0)",
        json_schema_extra={"unit": "deg"})


class Table(_Strict):
    """The table the object rests on (its plane is parallel to the arm base's XY plane)."""

    z: OptMm = Q("mm", None, "table height in the user frame (default: the object's lowest point, resting on it)",
                 ge=-5000, le=5000)


class Constraints(_Strict):
    """Filters on candidate contact triangles (Algorithm 1). The defaults pick liftable grasps as
    ``orchestrator.grasp.liftable.liftable_grasp`` does (so the paper objects give the contacts of their
    committed body FMUs); set all four to null (and fingertip_fits to false) for the bare Algorithm 1 of
    the paper."""

    max_normal_tilt: OptDeg = Q("deg", MAX_NORMAL_TILT_DEG, "pre-selection of the point set: outward normals within this angle of "
                                "horizontal (a finger on a face looking up or down pushes the object into or off the "
                                "table); null: every surface point", ge=0, le=90)
    above_table: OptMm = Q("mm", ABOVE_TABLE_MM, "contacts at least this far above the table (a 10 mm fingertip must not reach "
                           "under it); null: no table constraint", ge=0, le=1000)
    max_normal_deviation: OptDeg = Q("deg", MAX_NORMAL_DEVIATION_DEG, "largest angle between a contact normal and the triangle plane; "
                                     "null: none", gt=0, le=90)
    max_side: OptMm = Q("mm", None, "longest triangle side; null: none", gt=0, le=2000)
    min_holding: Optional[float] = Field(MIN_HOLDING, ge=0, le=10, description=(
        "keep only triangles whose contacts can hold this much weight per newton of normal force (friction "
        "material.mu, forces and torques about the centre of mass balanced; a linear programme, "
        "orchestrator.grasp.quality.holding_capacity); Algorithm 1 alone can pick contacts at different heights "
        "that only the table keeps up; null: none"))
    hand_reach: bool = Field(False, description="keep only triangles the hand can reach (slower)")
    fingertip_fits: bool = Field(True, description="keep only surface points a fingertip (fingertip.radius) can "
                                 "touch: the sphere tangent there along the normal cuts the surface elsewhere by at "
                                 "most 1 % of its radius (a concave corner or groove narrower than the fingertip is "
                                 "touched on its sides first); always true on a convex body")


class Weights(_Strict):
    """Weights of the `weighted` criterion: w_q1*Q1 + w_q2*Q2/length - w_eps*epsilon."""

    w_q1: float = Q("1", 1.0, "weight of Q1", ge=0)
    w_q2: float = Q("1", 1.0, "weight of Q2 / object radius", ge=0)
    w_eps: float = Q("1", 0.0, "weight of the Ferrari-Canny epsilon", ge=0)


class Synthesis(_Strict):
    """Initial grasp synthesis (Algorithm 1)."""

    q1_max: float = Q("1", 0.3, "largest Q1 (triangle shape; 0 equilateral, 2 degenerate)", ge=0, le=2)
    criterion: Literal["paper", "weighted"] = Field("paper", description="paper: smallest Q2 among Q1 <= q1_max; "
                                                    "weighted: see `weights`")
    weights: Weights = Field(Weights(), description="weights of the weighted criterion")
    constraints: Constraints = Field(Constraints(), description="filters on candidate triangles")
    rank_by: Literal["geometry", "closing"] = Field(
        "geometry", description="geometry (default): the grasp is Algorithm 1's best triangle (the paper); closing: "
        "the `candidates` best triangles that pass the constraints and that the hand and the arm reach are each "
        "closed and lift-checked on one shared body FMU, and the grasp is the first by: stable in the lift check, "
        "(with rank_robustness) stable in the most perturbed cases, smallest total threshold force, largest holding "
        "margin, smallest peak penetration, Algorithm-1 rank (README, 'Ranking grasps by their closing'; "
        "candidates.csv and candidates.md in the result)")
    candidates: int = Field(8, ge=1, le=64, description="rank_by closing: how many Algorithm-1 candidates are closed",
                            json_schema_extra={"unit": "1"})
    rank_workers: int = Field(2, ge=1, le=64, description="rank_by closing: worker processes closing the candidates "
                              "in parallel (1: one after the other in the run's own process)",
                              json_schema_extra={"unit": "1"})
    rank_executor: Literal["local", "dask"] = Field("local", description="rank_by closing: the batch executor of the "
                                                    "closings (local processes, or a local dask.distributed cluster)")
    rank_fallback: bool = Field(True, description="rank_by closing: a candidate whose quasi-static closing finds no "
                                "static equilibrium by Newton falls back to the dynamic closing as a single run does "
                                "(true), or is rejected as not stable without it (false: faster, the dynamic closing of "
                                "such a grasp takes minutes; only with simulation.method quasistatic)")
    rank_robustness: bool = Field(False, description="rank_by closing: also close every candidate with E and mu "
                                  "perturbed by -+20 % (four more closings each, no new FMU build) and prefer the "
                                  "candidates stable in the most of them")


class Simulation(_Strict):
    """The closing co-simulation and the lift check (orchestrator.sim.closing)."""

    method: Literal["quasistatic", "dynamic"] = Field(
        "quasistatic", description="how each closing increment settles: quasistatic (default; static equilibria by "
        "Newton on the FMU's Model Exchange residual, no time; falls back to dynamic when Newton fails, and the "
        "summary says why) or dynamic (dynamic relaxation in co-simulation with the inertia scaled by mass_scale, "
        "in pseudo-time). Both give the same thresholds within 2 % (tests)")
    solver: Literal["CS"] = Field("CS", description="FMI interface of the dynamic path: CS (co-simulation, the FMU's "
                                  "own RK45). The quasi-static path evaluates the FMU through Model Exchange")
    step: Sec = Q("s", _CO.step, "dynamic path: communication step (pseudo-time)", gt=0, le=0.01)
    end_time: Sec = Q("s", _CO.end_time, "dynamic path: give up the closing (no equilibrium) after this pseudo-time",
                      gt=0, le=100)
    paths: Literal["hand", "straight"] = Field("hand", description="fingertip paths: hand (default; the three motors "
                                               "close the fingers through the TorqueSwitch model, hand.closing_clutch; "
                                               "the increments are motor counts, the tips move obliquely to the "
                                               "contact normals, a finger whose motor stalls stops there) or straight "
                                               "(lines along the inward contact normals)")
    force_cap: Newton = Q("N", _CO.force_cap, "per finger: the closing speed falls to zero at this force", gt=0, le=1000)
    safety: float = Q("1", _CO.safety, "closing ends at the first equilibrium whose holding capacity is >= safety x weight", ge=1, le=100)
    max_depth: mm = Q("mm", _CO.max_depth * 1e3, "largest advance of a finger past its touching point", gt=0, le=50)
    window: Sec = Q("s", _CO.window, "dynamic path: static-equilibrium window (pseudo-time)", gt=0, le=5)
    force_tol: float = Q("1", _CO.force_tol, "dynamic path's equilibrium: net force below this fraction of the weight", gt=0, le=1)
    energy_tol: float = Q("1", _CO.energy_tol, "dynamic path's equilibrium: kinetic energy below this fraction of weight x radius", gt=0, le=1)
    band_tol: float = Q("1", _CO.band_tol, "dynamic path's equilibrium: largest relative change of a normal force over the window", gt=0, le=1)
    lift_drop: mm = Q("mm", _CO.lift_drop * 1e3, "lift check: how far the table is lowered", gt=0, le=100)
    lift_time: Sec = Q("s", _CO.lift_time, "lift check, dynamic path: lowering time (pseudo-time)", gt=0, le=10)
    lift_hold: Sec = Q("s", _CO.lift_hold, "lift check, dynamic path: hold after lowering (pseudo-time)", ge=0, le=10)
    slip_tol: mm = Q("mm", _CO.slip_tol * 1e3, "lift check: largest slip of a finger or drop of the COM for a stable grasp", gt=0, le=50)
    creep_tol: Annotated[float, _quantity("mm/s")] = Q("mm/s", _CO.creep_tol * 1e3,
                                                        "lift check, dynamic path: largest sliding speed of the object "
                                                        "at the end of the hold (per second of pseudo-time)", gt=0, le=100)
    mass_scale: float = Q("1", default("massScale"), "dynamic path: inertia scaling of the dynamic relaxation (gravity keeps the true mass; its times are pseudo-times). The quasi-static path does not depend on it",
                          ge=1, le=1e6)

    @model_validator(mode="after")
    def _window(self):
        if self.window < 2 * self.step:
            raise ValueError("simulation.window must be at least two communication steps")
        return self


# ------------------------------------------------------------------------------------- execution

Hz = Annotated[float, _quantity("Hz")]
MPerS2 = Annotated[float, _quantity("m/s2")]


class PlantFactors(_Strict):
    """The plant ("reality": the body FMU the execution runs against) relative to the planning model
    (the scenario's material and density, with which the thresholds and the controller were made)."""

    E: float = Q("1", 1.0, "plant Young's modulus / planning E", gt=0, le=10)
    mu: float = Q("1", 1.0, "plant friction coefficient / planning mu", gt=0, le=10)
    mass: float = Q("1", 1.0, "plant density (mass) / planning density", gt=0, le=10)


class Controller(_Strict):
    """Per-finger PI force controller, designed with python-control on the loop linearised at the
    thresholds (orchestrator.sim.execution.emulator.design_controller). Times on the FMU clock (see README)."""

    rate: Hz = Q("Hz", _DS.rate, "controller rate (the FMU is stepped at execution.step)", gt=0, le=10000)
    drive_tau: Sec = Q("s", _DR.drive_tau, "finger drive: time constant of the first-order position servo of the fingertip "
                       "advance", gt=0, le=10)
    drive_filter: Hz = Q("Hz", _DR.drive_filter, "finger drive: cut-off of the FMU's critically damped fingertip filter "
                         "(its fCrit parameter)", gt=0, le=10000)
    series: float = Q("1", _DS.series, "design stiffness = series x the contact stiffness at the threshold (the "
                      "opposing contact in series)", gt=0, le=1)
    min_gain_margin: float = Q("dB", _DS.min_gain_margin, "smallest gain margin of the design loop", ge=0, le=60)
    min_phase_margin: Deg = Q("deg", _DS.min_phase_margin, "smallest phase margin of the design loop", ge=0, lt=90)
    bound_gain_margin: float = Q("dB", _DS.bound_gain_margin, "smallest gain margin at the stiffness bounds (no series "
                                 "compliance and E +20 %; E -20 %)", ge=0, le=60)
    bound_phase_margin: Deg = Q("deg", _DS.bound_phase_margin, "smallest phase margin at the stiffness bounds", ge=0, lt=90)
    max_crossover: Hz = Q("Hz", _DS.max_crossover, "largest gain crossover (below the object's rigid-body mode "
                          "between the fingers in the FMU, ~5 Hz)", gt=0, le=1000)


class Sensor(_Strict):
    """Finger force sensor (strain gauges): measured = lag(true normal force) + bias + white noise."""

    noise: Newton = Q("N", _SE.noise, "standard deviation of the white noise per controller sample", ge=0, le=10)
    bias: Newton = Q("N", _SE.bias, "constant offset (every finger; the fingers under-squeeze by it)", ge=-10, le=10)
    lag: Sec = Q("s", _SE.lag, "first-order lag time constant", gt=0, le=10)
    seed: int = Field(_SE.seed, description="seed of the noise generator", ge=0)


class Carry(_Strict):
    """Pick and place after the forces settled: up, across (+x), down. Physical lengths; the FMU runs
    the physical move's inertial loads in a compressed segment (README, execution)."""

    up: mm = Q("mm", _CP.up * 1e3, "lift height (physical)", gt=0, le=5000)
    across: mm = Q("mm", _CP.across * 1e3, "horizontal carry (physical)", gt=0, le=5000)
    peak_acceleration: MPerS2 = Q("m/s2", _CP.peak_acceleration, "physical peak acceleration of every segment (quintic)", gt=0,
                                  le=100)
    segment_time: Sec = Q("s", _CP.segment_time, "duration of each emulated segment (FMU clock)", gt=0, le=10)
    hold: Sec = Q("s", _CP.hold, "pause after each segment (FMU clock)", ge=0, le=10)
    table_drop: mm = Q("mm", _CP.table_drop * 1e3, "the table is lowered this much during the lift (left behind)",
                       gt=0, le=100)


class Success(_Strict):
    """What counts as a successful execution."""

    settle_band: float = Q("1", _EO.settle_band, "settled: true forces within this fraction of the "
                           "thresholds (then the lift starts)", gt=0, lt=1)
    settle_window: Sec = Q("s", _EO.settle_window, "the forces stay in settle_band this long before the lift",
                           gt=0, le=10)
    force_time: Sec = Q("s", _EO.force_time, "give up settling after this much force control", gt=0, le=100)
    carry_band: float = Q("1", _EO.carry_band, "true forces within this fraction of the thresholds during the carry",
                          gt=0, le=10)
    slip_tol: mm = Q("mm", _EO.slip_tol * 1e3, "largest accumulated slip of a finger during the carry", gt=0, le=100)
    drop_tol: mm = Q("mm", _EO.drop_tol * 1e3, "largest motion of the object relative to the fingertips (a drop)",
                     gt=0, le=100)


class Robustness(_Strict):
    """Reruns of the same plan (thresholds and controller from the planning model) against plants with
    E, mu and the mass perturbed by -+ each factor, one parameter at a time; optionally the search
    for the smallest threshold scale surviving the binding cases (mu down, mass up, both)."""

    enabled: bool = Field(False, description="run the robustness table (one execution per case, ~15 s each on the "
                          "cube)")
    E: float = Q("1", 0.2, "relative perturbation of E (cases E + and E -); 0: none", ge=0, lt=1)
    mu: float = Q("1", 0.2, "relative perturbation of mu (cases mu + and mu -); 0: none", ge=0, lt=1)
    mass: float = Q("1", 0.2, "relative perturbation of the mass (cases mass + and mass -); 0: none", ge=0, lt=1)
    margin_scales: Optional[tuple[float, ...]] = Field(
        None, description="threshold scales tried (ascending) for the smallest one that survives mu -, mass + and "
        "both (three executions per scale); null: no search", json_schema_extra={"unit": "1"})

    @field_validator("margin_scales")
    @classmethod
    def _scales(cls, v):
        if v is not None and (not v or any(not (0 < x <= 20) for x in v)):
            raise ValueError("margin_scales: a non-empty list of scales in (0, 20]")
        return v

    @model_validator(mode="after")
    def _margin_cases(self):
        if self.margin_scales is not None and not (self.mu or self.mass):
            raise ValueError("margin_scales: the margin search runs the mu - and mass + cases; mu and mass are both 0")
        return self


class Execution(_Strict):
    """Emulated execution after the closing (orchestrator.sim.execution.emulator): fingers to the initial contacts
    by position control, force control to the thresholds against the body FMU as the plant, lift,
    carry and set down; optionally the robustness table. Leave the section out to skip it."""

    enabled: bool = Field(True, description="run the execution (false: keep the section, skip the stage)")
    thresholds_scale: float = Q("1", 1.0, "force references = the closing's thresholds x this margin", gt=0, le=20)
    plant: PlantFactors = Field(PlantFactors(), description="the plant relative to the planning model")
    controller: Controller = Field(Controller(), description="force controller and finger drive")
    sensor: Sensor = Field(Sensor(), description="force sensor model")
    carry: Carry = Field(Carry(), description="lift, carry and set down")
    success: Success = Field(Success(), description="success criteria")
    robustness: Robustness = Field(Robustness(), description="perturbed plants and threshold margin")
    step: Sec = Q("s", _EO.step, "FMU communication step of the execution", gt=0, le=0.01)
    approach_time: Sec = Q("s", _EO.approach_time, "position-controlled move from the approach start to the contacts",
                           gt=0, le=10)
    ramp_time: Sec = Q("s", _EO.ramp_time, "force reference ramp from 0 to the thresholds", gt=0, le=10)

    @model_validator(mode="after")
    def _rates(self):
        steps = 1.0 / (self.controller.rate * self.step)
        if steps < 1 - 1e-9 or abs(steps - round(steps)) > 1e-6:
            raise ValueError(f"execution.controller.rate ({self.controller.rate:g} Hz) must be the FMU step rate "
                             f"1/execution.step ({1 / self.step:g} Hz) divided by a whole number")
        return self


class Outputs(_Strict):
    """What a run writes."""

    formats: tuple[Literal["csv", "parquet"], ...] = Field(("csv", "parquet"), description="trace formats", min_length=1)
    plots: bool = Field(True, description="write the PNG plots of each stage")
    animation: bool = Field(False, description="write the paper's Figure 9 as PNG frames (animation/frame_*.png; "
                            "animation.mp4 too when ffmpeg is on PATH): arm approach, hand pregrasp, finger closing "
                            "on the deforming object, lift check")
    dir: str = Field("results", description="results root (the run writes <dir>/<name>/), relative to the "
                     "current directory; the command line's --out overrides it")


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+=-]*$")


class Scenario(_Strict):
    """One softgrasp scenario: object, material, hand and arm, synthesis and simulation options."""

    name: str = Field(..., description="scenario name: results go to <outputs.dir>/<name>/ (letters, digits, _ . + = -)",
                      max_length=120)
    description: str = Field("", description="free text")
    object: ObjectSpec = Field(..., description="the object")
    material: Material = Field(Material(), description="object material and contact")
    fingertip: Fingertip = Field(Fingertip(), description="fingertips")
    hand: Hand = Field(Hand(), description="hand")
    arm: Arm = Field(Arm(), description="arm")
    table: Table = Field(Table(), description="table")
    synthesis: Synthesis = Field(Synthesis(), description="grasp synthesis")
    simulation: Simulation = Field(Simulation(), description="closing co-simulation and lift check")
    execution: Optional[Execution] = Field(None, description="emulated execution after the closing (leave out to skip)")
    outputs: Outputs = Field(Outputs(), description="outputs")
    stop_after: Literal["synthesis", "pregrasp", "arm", "closing"] = Field(
        "closing", description="last stage to run (synthesis, pregrasp, arm, closing = everything incl. the lift check)")
    sweep: Optional[dict[str, list[Any]]] = Field(None, description="dotted field -> list of values; expanded into "
                                                  "runs named <name>--<leaf>=<value> (see scenarios/README.md)")

    @field_validator("name")
    @classmethod
    def _name(cls, v: str) -> str:
        if not _NAME.match(v):
            raise ValueError(f"{v!r} is not a valid name: letters, digits and _ . + = - only, not starting with a symbol")
        return v

    # set by load_scenario (not fields): where the file is, for relative paths; the material file's values
    _source: Optional[str] = None
    _base_dir: Optional[str] = None
    _material: Optional[dict] = None

    @property
    def source(self) -> str | None:
        return self._source

    @property
    def base_dir(self) -> Path:
        return Path(self._base_dir) if self._base_dir else Path.cwd()

    def resolve(self, relative: str) -> Path:
        p = Path(relative)
        return p if p.is_absolute() else self.base_dir / p


# ------------------------------------------------------------------------------------ validation

def _model_at(loc: tuple) -> type[BaseModel] | None:
    """The pydantic model class holding the field at ``loc`` (for nearest-name suggestions)."""
    model: Any = Scenario
    for part in loc:
        if not (isinstance(model, type) and issubclass(model, BaseModel)) or part not in model.model_fields:
            return model if isinstance(model, type) and issubclass(model, BaseModel) else None
        ann = model.model_fields[part].annotation
        nxt = None
        for cand in (ann, *getattr(ann, "__args__", ())):
            if isinstance(cand, type) and issubclass(cand, BaseModel):
                nxt = cand
        model = nxt
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def _message(err: dict) -> tuple[str, str]:
    loc = tuple(err["loc"])
    field = ".".join(str(p) for p in loc)
    typ = err["type"]
    if typ == "extra_forbidden":
        parent = _model_at(loc[:-1])
        names = list(parent.model_fields) if parent else []
        near = difflib.get_close_matches(str(loc[-1]), names, n=1, cutoff=0.5)
        hint = f"; did you mean {'.'.join([*map(str, loc[:-1]), near[0]])!r}?" if near else ""
        return field, f"unknown field{hint} (valid here: {', '.join(names)})"
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
        head, sep, rest = msg.partition(": ")
        if sep and re.fullmatch(r"[A-Za-z_][\w.]*", head) and (not field or head.startswith(field + ".")):
            field, msg = head, rest  # a model validator naming the field below its section
    inp = err.get("input")
    if typ != "missing" and isinstance(inp, (int, float, str, bool)) and "got" not in msg:
        msg += f", got {inp!r}"
    if typ == "missing":
        msg = "required field missing"
    return field, msg


def validate(doc: Any, *, source: str | None = None, base_dir: str | Path | None = None) -> Scenario:
    """Validate a scenario mapping; raises ScenarioError naming the file and the first bad field."""
    if not isinstance(doc, dict):
        raise ScenarioError(f"a scenario is a YAML mapping (name: ..., object: ...), got {type(doc).__name__}",
                            source=source)
    try:
        scn = Scenario.model_validate(doc)
    except ValidationError as exc:
        errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
        field, msg = _message(errors[0])
        more = f" (and {len(errors) - 1} more error{'s' if len(errors) > 2 else ''})" if len(errors) > 1 else ""
        raise ScenarioError(msg + more, source=source, field=field or None) from None
    scn._source = source
    base = Path(base_dir) if base_dir is not None else (Path(source).parent if source else None)
    scn._base_dir = str(base.resolve()) if base is not None else None
    _check_files(scn)
    return scn


def _check_files(scn: Scenario) -> None:
    if scn.object.mesh is not None:
        p = scn.resolve(scn.object.mesh)
        if not p.is_file():
            raise ScenarioError(f"mesh file not found: {p}", source=scn.source, field="object.mesh")
    if scn.material.file is not None:
        p = scn.resolve(scn.material.file)
        if not p.is_file():
            raise ScenarioError(f"material file not found: {p}", source=scn.source, field="material.file")
        material_values(scn)  # reads and checks it


def material_values(scn: Scenario) -> dict:
    """The body law after merging the material file (the scenario's own fields win): ``law`` (its
    name) and its parameters (SI: E in Pa, nu, shape parameters), every one of the law's. The file is
    read once, when the scenario is validated."""
    if scn._material is None:
        scn._material = _merge_material_file(scn)
    return dict(scn._material)


def _merge_material_file(scn: Scenario) -> dict:
    m = scn.material
    name, values = m.law, law_values(m)
    source = None
    if m.file is not None:
        p = scn.resolve(m.file)
        source = str(p)
        try:
            doc = load_yaml(p, what="material file", error=ScenarioError)
        except ScenarioError as exc:
            raise ScenarioError(f"{exc} (the file of material.file)", source=scn.source, field="material.file") from None
        if not isinstance(doc, dict):
            raise ScenarioError(f"material file {p} is not a mapping (write it with softgrasp identify)",
                                source=scn.source, field="material.file")
        try:
            file_law = law_from_document(doc)
        except ValueError as exc:
            raise ScenarioError(f"material file {p}: {exc}", source=scn.source, field="material.file") from None
        set_here = m.model_fields_set
        if "law" not in set_here:
            name = file_law.name
        shape_here = {k: v for k, v in values.items() if k in set_here}
        values = {k: v for k, v in file_law.parameters().items()
                  if k not in set_here and (k in _LAW_BASE or name == file_law.name)}
        values.update(shape_here)
        for k in ("E", "nu"):
            if k in set_here:
                values[k] = getattr(m, k)
    try:
        law = _check_law(name, values, "material", source)
    except ValueError as exc:
        field, _, text = str(exc).partition(": ")
        raise ScenarioError(text, source=scn.source, field=field) from None
    return {"law": law.name, **{k: float(v) for k, v in law.parameters().items()}}


def _read_yaml(path: Path) -> Any:
    return load_yaml(path, what="scenario file", error=ScenarioError)


def load_scenarios(path: str | Path, *, max_runs: int = MAX_SWEEP_RUNS) -> list[Scenario]:
    """All runs of one scenario file (several with a sweep), validated."""
    from .sweeps import expand

    path = Path(path)
    doc = _read_yaml(path)
    out = []
    for run, values in expand(doc, source=str(path), max_runs=max_runs):
        try:
            out.append(validate(run, source=str(path)))
        except ScenarioError as exc:
            if values and exc.field and any(exc.field == k or exc.field.startswith(k + ".") for k in values):
                raise exc.with_context(message=f"{exc.message} (sweep value {values})") from None
            raise
    return out


def load_scenario(path: str | Path) -> Scenario:
    """One scenario file without a sweep (a sweep: use load_scenarios or softgrasp batch)."""
    from .sweeps import sweep_size

    path = Path(path)
    n_runs = sweep_size(_read_yaml(path), source=str(path))
    if n_runs != 1:
        raise ScenarioError(f"declares a sweep of {n_runs:,} runs: use softgrasp batch", source=str(path), field="sweep")
    return load_scenarios(path)[0]


