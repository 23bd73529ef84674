"""The interfaces of the generated body models, declared once (in the spirit of fmpy's
``model_description.py``: variables named as in the FMI standard, with ``causality``, ``unit``,
``start``, ``min``, ``max`` and ``description``).

Everything that names a parameter or a port of a grasp-body FMU or of a compression-test FMU reads
it from here: the Modelica generator writes the declarations from these tables
(:mod:`orchestrator.model.modelgen`), the scenario schema takes its defaults from them
(:mod:`orchestrator.run.scenario`), the closing and the execution set and read the FMU through
:class:`orchestrator.sim.body.GraspBody` with these names, and the FMU post-processing takes the
descriptions and units.

The paper's materials are here too (:data:`PAPER_FOAM`, :data:`STEEL_TIP`): Zaidi et al. 2020 give
E = 4.928 MPa and nu = 0.39 for the foam; the density (50 kg/m^3, a typical polyurethane foam) and
the friction coefficient (0.5) are not in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

#: fingers of the Barrett hand, and the axes of the object frame
FINGERS = 3
AXES = "xyz"


@dataclass(frozen=True)
class Variable:
    """One scalar variable of a model's interface (SI; ``unit`` in Modelica/FMI syntax)."""

    name: str
    causality: str          # "parameter", "input" or "output"
    unit: str = "1"
    start: float | None = None
    min: float | None = None
    max: float | None = None
    description: str = ""
    group: str = ""         # a heading of the generated declarations ("material", "fingertips", ...)


@dataclass(frozen=True)
class Material:
    """Elastic constants of one body of a contact pair (Pa, 1)."""

    E: float
    nu: float


#: the paper's foam (Zaidi et al. 2020, Table 2) and the fingertips' steel
PAPER_FOAM = Material(E=4.928e6, nu=0.39)
STEEL_TIP = Material(E=210e9, nu=0.3)
#: not in the paper: a typical polyurethane foam's density, kg/m^3, and the fingertip friction
FOAM_DENSITY = 50.0
FRICTION = 0.5
#: the fingertip hemisphere radius, m (Barrett BH8-280 tips, about 10 mm)
TIP_RADIUS = 0.01


def _p(name, unit, start, description, *, min=None, max=None, group=""):
    return Variable(name, "parameter", unit, start, min, max, description, group)


#: Parameters of every generated grasp body besides the material law's (declared by the law itself,
#: :meth:`orchestrator.model.material.Law.parameter_table`), in the order the generator declares them.
#: The fingertips' initial centres ``c{f}{ax}0`` are written per body.
GRASP_BODY_PARAMETERS: tuple[Variable, ...] = (
    _p("rho", "kg/m3", FOAM_DENSITY, "Density of the object", min=0, group="material"),
    _p("zetaEdge", "1", 0.5, "Damping ratio of the edge dampers (numerical relaxation)", min=0, group="material"),
    _p("massScale", "1", 1000.0, "Inertia scaling for quasi-static relaxation (gravity keeps the true mass)", min=1,
       group="material"),
    _p("g", "m/s2", 9.81, "Gravity, along -z", group="material"),
    _p("E1", "Pa", STEEL_TIP.E, "Young's modulus of the fingertips", min=0, group="fingertips"),
    _p("nu1", "1", STEEL_TIP.nu, "Poisson's ratio of the fingertips", min=-1, max=0.5, group="fingertips"),
    _p("R", "m", TIP_RADIUS, "Fingertip hemisphere radius", min=0, group="fingertips"),
    _p("n", "1", 1.5, "Exponent of the normal law", min=1, group="fingertips"),
    _p("gamma", "N.s/m2", 10.0, "Damping constant of eq. 8", min=0, group="fingertips"),
    _p("mu", "1", FRICTION, "Fingertip-object friction coefficient", min=0, group="fingertips"),
    _p("kt", "N/m", 1e4, "Tangential stick stiffness (eq. 10)", min=0, group="fingertips"),
    _p("ct", "N.s/m", 1.0, "Tangential stick damping (eq. 10)", min=0, group="fingertips"),
    _p("tauRelax", "s", 1e-3, "Return of a slipping contact onto the slip limit", min=0, group="fingertips"),
    _p("tauReset", "s", 1e-3, "Reset of the tangential deformation out of contact", min=0, group="fingertips"),
    _p("deltaRamp", "m", 1e-4, "Scale of the facet weights (p/deltaRamp)^4 of the soft maximum", min=0,
       group="fingertips"),
    _p("fCrit", "Hz", 20.0, "Cut-off of the filter smoothing the fingertip motion", min=0, group="fingertips"),
    _p("vSlip", "m/s", 1e-6, "Sliding speed above which a contact at the friction limit counts as slipping", min=0,
       group="fingertips"),
    _p("kTable", "N/m", 2e4, "Table penalty stiffness per node", min=0, group="table"),
    _p("cTable", "N.s/m", 5.0, "Table damping per node", min=0, group="table"),
    _p("nTable", "1", 1.0, "Exponent of the table penalty law", min=1, group="table"),
    _p("muTable", "1", 0.5, "Table friction coefficient", min=0, group="table"),
    _p("vTable", "m/s", 1e-3, "Regularisation velocity of table friction", min=0, group="table"),
)
GRASP_BODY_PARAMETER = {v.name: v for v in GRASP_BODY_PARAMETERS}


def law_parameters(law) -> tuple[Variable, ...]:
    """The FMU parameters of a material law (its run-time parameters; structural exponents are
    literals of the generated code), with the law's values as defaults."""
    return tuple(Variable(p.name, "parameter", p.unit, float(getattr(law, p.name)), p.low, p.high, p.doc, "material")
                 for p in law.parameter_table() if not p.even_integer)


def law_values(law) -> dict[str, float]:
    """The FMU parameter values of a law (its run-time parameters; the exponents are in the model)."""
    return {v.name: float(getattr(law, v.name)) for v in law_parameters(law)}


#: The parameters of the compression-test specimens besides the law's, in declaration order. The
#: test is quasi-static: the node inertia is numerical, set by a wave speed so that the time scale
#: does not depend on E (node density E / cWave^2), and a mass-proportional damping of ratio
#: ``zeta`` on the first axial mode (omega1 = pi cWave / (2 h)).
COMPRESSION_PARAMETERS: tuple[Variable, ...] = (
    _p("cWave", "m/s", 4.0, "Numerical wave speed (node density E/cWave^2): the default lets an explicit "
       "integrator take 1 ms steps to 60 % strain; the first axial mode has omega1 = pi*cWave/(2*h)", min=0),
    _p("zeta", "1", 1.0, "Damping ratio of the first axial mode (mass-proportional damping)", min=0),
    _p("fCrit", "Hz", 20.0, "Cut-off of the filter smoothing the platen motion", min=0),
)
COMPRESSION_PARAMETER = {v.name: v for v in COMPRESSION_PARAMETERS}


def default(name: str) -> float:
    """The default of a grasp-body parameter (FMU name), SI; the material law's parameters are the
    paper foam's (E, nu) or the law's own defaults."""
    if name in GRASP_BODY_PARAMETER:
        return GRASP_BODY_PARAMETER[name].start
    from .material import LAWS

    for law in LAWS.values():
        for p in law.parameter_table():
            if p.name == name:
                return p.default
    raise KeyError(f"{name} is not a grasp-body parameter")


# ------------------------------------------------------------------------------------------ ports

#: the table height input of a grasp body
TABLE_HEIGHT = "zTable"


def fingertip_command(f: int, ax: str) -> str:
    """Input: the commanded centre of fingertip ``f`` (0-based) along ``ax``, m."""
    return f"c{f}{ax}Ref"


def fingertip_start(f: int, ax: str) -> str:
    """Parameter: the initial centre of fingertip ``f`` along ``ax``, m."""
    return f"c{f}{ax}0"


def fingertip_commands() -> list[str]:
    """Every fingertip command input, finger-major (c0xRef, c0yRef, ..., c2zRef)."""
    return [fingertip_command(f, ax) for f in range(FINGERS) for ax in AXES]


@dataclass(frozen=True)
class Port:
    """A family of outputs: per finger (``{stem}{f}``), per finger and axis (``{stem}{f}{ax}``) or per
    axis of the object (``{stem}{ax}``), or a single scalar (``stem``). ``description`` may hold
    ``{finger}`` (the finger's number, 1-based) and ``{ax}``."""

    stem: str
    per: str            # "finger", "finger-axis", "axis" or "scalar"
    unit: str | None
    description: str

    def members(self) -> list[tuple[str, int | None, str | None]]:
        """(name, finger, axis) of every output of the family, in the order of :meth:`names` (finger
        0-based; None where it does not apply)."""
        fingers: list[int | None] = list(range(FINGERS)) if self.per in ("finger", "finger-axis") else [None]
        axes: list[str | None] = list(AXES) if self.per in ("finger-axis", "axis") else [None]
        return [(self.name(f, ax), f, ax) for f in fingers for ax in axes]

    def names(self) -> list[str]:
        if self.per == "finger":
            return [f"{self.stem}{f}" for f in range(FINGERS)]
        if self.per == "finger-axis":
            return [f"{self.stem}{f}{ax}" for f in range(FINGERS) for ax in AXES]
        if self.per == "axis":
            return [f"{self.stem}{ax}" for ax in AXES]
        return [self.stem]

    def name(self, f: int | None = None, ax: str | None = None) -> str:
        return f"{self.stem}{'' if f is None else f}{'' if ax is None else ax}"

    def doc(self, f: int | None = None, ax: str | None = None) -> str:
        return self.description.format(finger="" if f is None else f + 1, ax=ax or "")


#: The outputs of a grasp body (what the closing, the execution and the traces read).
GRASP_BODY_OUTPUTS: dict[str, Port] = {p.stem: p for p in (
    Port("fn", "finger", "N", "normal force of finger {finger}"),
    Port("ft", "finger", "N", "magnitude of the tangential force of finger {finger}"),
    Port("ftTrial", "finger", "N", "magnitude of the stick force of finger {finger}"),
    Port("delta", "finger", "m", "penetration of fingertip {finger}"),
    Port("deltaDot", "finger", "m/s", ""),
    Port("slipping", "finger", "1", "1 while contact {finger} slides at the friction limit"),
    Port("nContact", "finger", "1", "number of facets in contact with fingertip {finger}"),
    Port("slipRate", "finger", "m/s", "slip rate of contact {finger}"),
    Port("c", "finger-axis", "m", "Centre of fingertip {finger}"),
    Port("f", "finger-axis", "N", "force of finger {finger} on the object"),
    Port("n", "finger-axis", "1", "contact normal {finger}, outward from the object"),
    Port("com", "axis", "m", "centre of mass"),
    Port("vcom", "axis", "m/s", "velocity of the centre of mass"),
    Port("fNet", "axis", "N", "net external force: fingers + table + gravity"),
    Port("tNet", "axis", "N.m", "net external torque about the centre of mass"),
    Port("fTable", "axis", "N", "force of the table on the object"),
    Port("kineticEnergy", "scalar", "J", "kinetic energy with the scaled inertia"),
    Port("mass", "scalar", "kg", "True mass of the object"),
)}


def out(stem: str, f: int | None = None, ax: str | None = None) -> str:
    """The name of one output of a grasp body (``out("fn", 0)`` is ``fn0``)."""
    return GRASP_BODY_OUTPUTS[stem].name(f, ax)


def outputs(*stems: str) -> list[str]:
    """The output names of the given port families, in the order given."""
    return [n for s in stems for n in GRASP_BODY_OUTPUTS[s].names()]
