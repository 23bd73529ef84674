"""The FMUs as other tools take them (issue 17): metadata, identities, schema, the FMU's own checks and
messages, CMake and glibc, ME at the importer's default tolerance against CS.

They run on the FMUs this checkout's build step makes (the post-processor included): the committed
fmus/*.fmu whose build record names this post-processor, and, while fmus/ still holds builds from before it,
SingleContact, CompressionTestCube and a small new grasp body built by the session fixture
``current_fmu`` (tests/conftest.py; about 70 s the first time). The C host against fmpy is
tests/test_c_host.py.

Checked on every FMU: a DefaultExperiment equal to the model's ``experiment`` annotation; a BaseUnit on
every unit and a unit on every variable (K excepted: N/m^n); nominals on the states, in the XML and
returned by ``fmi3GetNominalsOfContinuousStates``; descriptions on every parameter, input, output and
state; the grasp body's and the compression tests' parameters and ports as declared in
orchestrator/model/interface.py; a distinct modelIdentifier and instantiationToken, named the same in the
XML, the binary, the C source, CMakeLists.txt and buildDescription.xml; validity against the FMI 3.0 XSDs;
internals hidden and the declared dependencies complete; parameters out of range refused by the FMU
itself, with a message through the logger.
"""

from __future__ import annotations

import ctypes
import json
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.model.material import NeoHookean
from orchestrator.fmu.build import PLATFORM
from orchestrator.fmu.cosim import FMUModel, simulate_cs, simulate_me
from orchestrator.fmu.library import LIBRARY_MODELS, flatten_library
from orchestrator.fmu.models import experiment_annotation, model_identifier_for, output_description
from orchestrator.fmu.postprocess import derivative_unit, parse_unit, short_literal
from orchestrator.model import interface, modelgen

from orchestrator.run.committed import SCENARIO_BODIES
from orchestrator.sim.body import PAPER_FMU_NAMES

from conftest import CURRENT_FMUS, committed_is_current

FMUS = Path(__file__).resolve().parent.parent / "fmus"
COMMITTED = sorted(p.stem for p in FMUS.glob("*.fmu"))
#: the FMUs checked: the test builds and every committed FMU built with this post-processor
ALL = sorted(set(CURRENT_FMUS) | {n for n in COMMITTED if committed_is_current(FMUS / f"{n}.fmu")})
#: the committed grasp bodies: the paper objects' and the bundled scenarios' (orchestrator/run/committed.py)
PAPER_BODIES = sorted(PAPER_FMU_NAMES.values())
COMMITTED_BODIES = sorted(PAPER_BODIES + list(SCENARIO_BODIES))
XSD = Path(__import__("fmpy").__file__).resolve().parent / "schema" / "fmi3"
_EXP = {"StartTime": "startTime", "StopTime": "stopTime", "Tolerance": "tolerance", "Interval": "stepSize"}


@pytest.fixture(scope="module")
def extracted(tmp_path_factory, current_fmu):
    """extracted(name) -> folder of the FMU ``current_fmu(name)`` unzipped (once per module)."""
    root = tmp_path_factory.mktemp("fmus")
    done: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name not in done:
            with zipfile.ZipFile(current_fmu(name)) as zf:
                zf.extractall(root / name)
            done[name] = root / name
        return done[name]

    return get


def md_root(folder: Path) -> ET.Element:
    return ET.parse(folder / "modelDescription.xml").getroot()


def variables(root: ET.Element) -> list[dict]:
    return [dict(el.attrib) for el in root.find("ModelVariables")]


def build_record(folder: Path) -> dict:
    return json.loads((folder / "extra" / "org.softgrasp" / "build.json").read_text())


def test_every_library_model_and_paper_body_is_committed():
    assert set(LIBRARY_MODELS) <= set(COMMITTED) and len(PAPER_BODIES) == 3 and set(COMMITTED_BODIES) <= set(COMMITTED)
    assert {n for n in COMMITTED if n.startswith("GraspBody")} == set(COMMITTED_BODIES)  # none unaccounted for


# ------------------------------------------------------------------------------------------------
# metadata
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ALL)
def test_default_experiment_is_the_models_annotation(extracted, name):
    folder = extracted(name)
    model = build_record(folder)["model"]
    if name in LIBRARY_MODELS:
        annotation = experiment_annotation(flatten_library(), model)
    else:  # the generator's annotation, the same for every body
        annotation = experiment_annotation(f"model GraspBody annotation(experiment({modelgen.GRASP_BODY_EXPERIMENT})); "
                                           "end GraspBody;", "GraspBody")
    exp = md_root(folder).find("DefaultExperiment")
    assert exp is not None, f"{name}: no DefaultExperiment"
    assert {k: float(v) for k, v in exp.attrib.items()} == {_EXP[k]: v for k, v in annotation.items()}
    assert float(exp.get("stepSize")) == 1e-3 and float(exp.get("stopTime")) > 0


@pytest.mark.parametrize("name", ALL)
def test_units_have_base_units_and_variables_have_units(extracted, name):
    root = md_root(extracted(name))
    units = {u.get("name"): u for u in root.find("UnitDefinitions")}
    for uname, unit in units.items():
        base = unit.find("BaseUnit")
        assert base is not None, f"{name}: unit {uname} has no BaseUnit"
        exps, factor = parse_unit(uname)
        assert {k: int(v) for k, v in base.attrib.items() if k != "factor"} == exps, uname
        assert float(base.get("factor", "1")) == pytest.approx(factor)
        for du in unit.findall("DisplayUnit"):
            # value_display = factor * value_unit: 1 m shows as 1000 mm, 1 Pa as 1e-6 MPa
            assert float(du.get("factor")) == pytest.approx(factor / parse_unit(du.get("name"))[1])
    assert {"mm"} <= {d.get("name") for d in units["m"].findall("DisplayUnit")}
    assert {"kPa", "MPa"} <= {d.get("name") for d in units["Pa"].findall("DisplayUnit")}
    vs = variables(root)
    for v in vs:
        if v["causality"] == "independent" or v["name"] == "K":  # K: N/m^n has no integer base-unit exponents
            continue
        assert v.get("unit") in units, f"{name}: {v['name']} has no declared unit"
        if v.get("displayUnit"):
            assert v["displayUnit"] in {d.get("name") for d in units[v["unit"]].findall("DisplayUnit")}
        if v["name"].startswith("der("):
            state = next(w for w in vs if w["valueReference"] == v["derivative"])
            assert v["unit"] == derivative_unit(state["unit"])


@pytest.mark.parametrize("name", ALL)
def test_states_have_nominals_and_the_interface_has_descriptions(extracted, name):
    vs = variables(md_root(extracted(name)))
    by_vr = {v["valueReference"]: v for v in vs}
    states = [by_vr[v["derivative"]] for v in vs if "derivative" in v]
    assert states
    for s in states:
        assert "nominal" in s, f"{name}: state {s['name']} has no nominal"
        assert 0 < float(s["nominal"]) < 1.0, s  # physical scales: mm, mm/s, 0.1 mm (rumoca wrote 1.0)
    for v in vs:
        if v["causality"] in ("parameter", "input", "output") or v in states or "derivative" in v:
            assert v.get("description"), f"{name}: {v['causality']} {v['name']} has no description"


def _interface_entries(name: str) -> dict[str, tuple[str, str, float | None, float | None]]:
    """name -> (unit, description, min, max) as orchestrator.model.interface declares them."""
    from orchestrator.fmu.library import LIBRARY_SPECIMENS

    out = {}
    if name.startswith("GraspBody"):  # the committed and test-built bodies have the default law
        for v in interface.law_parameters(NeoHookean()) + interface.GRASP_BODY_PARAMETERS:
            out[v.name] = (v.unit, v.description, v.min, v.max)
        for port in interface.GRASP_BODY_OUTPUTS.values():
            for n, f, ax in port.members():
                doc = output_description(port, f, ax)  # the interface's text, told apart per axis
                assert port.doc(f, ax).lower() in doc.lower() and (ax is None or ax in doc), (n, doc)
                out[n] = (port.unit, doc, None, None)
    elif name.startswith("CompressionTest"):
        for v in interface.law_parameters(LIBRARY_SPECIMENS[name][3]) + interface.COMPRESSION_PARAMETERS:
            out[v.name] = (v.unit, v.description, v.min, v.max)
    return out


@pytest.mark.parametrize("name", ALL)
def test_parameters_and_ports_are_those_of_the_interface(extracted, name):
    expected = _interface_entries(name)
    if not expected:
        pytest.skip("SingleContact is hand-written Modelica (tests/test_structure.py checks its defaults)")
    vs = {v["name"]: v for v in variables(md_root(extracted(name)))}
    assert len({doc for _u, doc, _lo, _hi in expected.values()}) == len(expected)  # no two alike
    for n, (unit, doc, lo, hi) in expected.items():
        v = vs[n]
        assert (v["unit"], v["description"]) == (unit, doc), n
        assert (float(v["min"]) if "min" in v else None, float(v["max"]) if "max" in v else None) == (lo, hi), n
    if name.startswith("GraspBody"):
        outputs = {n for n, v in vs.items() if v["causality"] == "output"}
        assert outputs == {n for p in interface.GRASP_BODY_OUTPUTS.values() for n in p.names()}
        inputs = {n for n, v in vs.items() if v["causality"] == "input"}
        assert inputs == {interface.TABLE_HEIGHT, *interface.fingertip_commands()}
        starts = {interface.fingertip_start(f, ax) for f in range(3) for ax in interface.AXES}
        assert {n for n, v in vs.items() if v["causality"] == "parameter"} == {
            v.name for v in interface.law_parameters(NeoHookean()) + interface.GRASP_BODY_PARAMETERS} | starts


@pytest.mark.parametrize("name", ALL)
def test_start_values_are_short_round_trip_literals(extracted, name):
    folder = extracted(name)
    root = md_root(folder)
    ident = root.find("CoSimulation").get("modelIdentifier")
    c = (folder / "sources" / f"{ident}.c").read_text()
    for v in variables(root):
        if "start" in v:
            assert v["start"] == repr(float(v["start"])) == short_literal(float(v["start"])), v
    if name == "GraspBodyCube":
        vs = {v["name"]: v for v in variables(root)}
        assert vs["c0x0"]["start"] == "-0.052" and "-0.052000000000000005" not in c  # not -0.052000000000000005


# ------------------------------------------------------------------------------------------------
# identities, schema, structure
# ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ALL)
def test_identifier_names_every_file(extracted, name):
    folder = extracted(name)
    root = md_root(folder)
    idents = {el.get("modelIdentifier") for el in root if el.tag in ("ModelExchange", "CoSimulation")}
    assert len(idents) == 1
    ident = idents.pop()
    assert sorted(p.name for p in (folder / "binaries" / PLATFORM).iterdir()) == [f"{ident}.so"]
    assert sorted(p.name for p in (folder / "sources").glob("*.c")) == [f"{ident}.c"]
    bd = (folder / "sources" / "buildDescription.xml").read_text()
    assert f'modelIdentifier="{ident}"' in bd and f'<SourceFile name="{ident}.c"/>' in bd
    cmake = (folder / "sources" / "CMakeLists.txt").read_text()
    assert f"add_library({ident} SHARED {ident}.c)" in cmake and 'PREFIX ""' in cmake and "PRIVATE m)" in cmake
    token = root.get("instantiationToken")
    assert re.fullmatch(r"\{[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}\}", token)
    assert f'#define MODEL_INSTANTIATION_TOKEN "{token}"' in (folder / "sources" / f"{ident}.c").read_text()
    if name.startswith("GraspBody"):
        assert ident == f"SoftGrasp_GraspBody_{build_record(folder)['source_sha256'][:10]}"
    else:
        assert ident == build_record(folder)["model"].replace(".", "_")


def test_identifiers_and_tokens_are_distinct(extracted):
    roots = [md_root(extracted(n)) for n in ALL]
    assert len({r.find("CoSimulation").get("modelIdentifier") for r in roots}) == len(ALL)
    assert len({r.get("instantiationToken") for r in roots}) == len(ALL)
    # the committed bodies, all of class GraspBody, have one identifier each (their source hashes; those
    # built before the post-processor get them at their next build), none equal to the small test body's
    from orchestrator.fmu.build import build_info

    bodies = {model_identifier_for("SoftGrasp.GraspBody", digest=build_info(FMUS / f"{n}.fmu")["source_sha256"])
              for n in COMMITTED_BODIES}
    assert len(bodies) == len(COMMITTED_BODIES) == 7
    assert md_root(extracted("GraspBodySmall")).find("CoSimulation").get("modelIdentifier") not in bodies


@pytest.mark.parametrize("name", ALL)
def test_validates_against_the_fmi3_xsds(extracted, name):
    from lxml import etree

    folder = extracted(name)
    schema = etree.XMLSchema(etree.parse(str(XSD / "fmi3ModelDescription.xsd")))
    assert schema.validate(etree.parse(str(folder / "modelDescription.xml"))), f"{name}: {schema.error_log}"
    build_schema = etree.XMLSchema(etree.parse(str(XSD / "fmi3BuildDescription.xsd")))
    assert build_schema.validate(etree.parse(str(folder / "sources" / "buildDescription.xml"))), build_schema.error_log


@pytest.mark.parametrize("name", ALL)
def test_internals_are_hidden_and_the_structure_is_consistent(extracted, name):
    root = md_root(extracted(name))
    vs = variables(root)
    names = {v["name"] for v in vs}
    # per-edge, per-facet and per-node internals of the generated models are not in the description
    assert not [n for n in names if re.fullmatch(r"(L|t|k|L0_)\d+|fe[xyz]\d+|f\dt\d+\w+|tp\d+|tpr\d+|tn\d+", n)]
    by_vr = {int(v["valueReference"]): v for v in vs}
    n_states = sum(1 for v in vs if "derivative" in v)
    for v in vs:  # every local left is a state, a derivative, a named quantity or a node's elastic force fs{ax}{i}
        if v["causality"] == "local" and "derivative" not in v and int(v["valueReference"]) >= n_states:
            assert re.fullmatch(r"fs[xyz]\d+", v["name"]) or not re.search(r"\d{2,}", v["name"]), v["name"]
    declared = 0
    for el in root.find("ModelStructure"):
        assert int(el.get("valueReference")) in by_vr
        deps = {int(d) for d in (el.get("dependencies") or "").split()}
        declared += el.tag in ("Output", "ContinuousStateDerivative") and "dependencies" in el.attrib
        for dep in deps:  # knowns of outputs and derivatives: continuous states (0..N-1) and inputs
            assert dep < n_states or by_vr[dep]["causality"] == "input", (el.tag, by_vr[dep]["name"])
    assert declared == sum(1 for el in root.find("ModelStructure") if el.tag in ("Output", "ContinuousStateDerivative"))


# ------------------------------------------------------------------------------------------------
# the binaries: the FMU's own checks and messages, the solver's nominals, dependencies
# ------------------------------------------------------------------------------------------------

def _instance(fmu: Path, kind: str, messages: list):
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Model, FMU3Slave

    md = read_model_description(str(fmu))

    def log(_env, status, category, message):
        messages.append((int(status), category.decode(), message.decode()))

    cls = FMU3Slave if kind == "cs" else FMU3Model
    ident = (md.coSimulation if kind == "cs" else md.modelExchange).modelIdentifier
    inst = cls(guid=md.guid, unzipDirectory=extract(str(fmu)), modelIdentifier=ident, instanceName="test")
    inst.instantiate(logMessage=log)
    return md, inst


@pytest.mark.parametrize("kind", ["cs", "me"])
@pytest.mark.parametrize("name, param, value, expected", [
    ("SingleContact", "nu2", 0.7, "fmi3SetFloat64: nu2 = 0.7 refused: must be in [-1, 0.5)"),
    ("SingleContact", "E2", -1.0, "fmi3SetFloat64: E2 = -1 Pa refused: must be > 0 Pa"),
    ("SingleContact", "R", 0.0, "fmi3SetFloat64: R = 0 m refused: must be > 0 m"),
    ("SingleContact", "nu2", 0.5, "fmi3SetFloat64: nu2 = 0.5 refused: must be in [-1, 0.5)"),
    ("SingleContact", "E1", float("nan"), "fmi3SetFloat64: E1 = nan Pa refused: must be > 0 Pa"),
    ("GraspBodySmall", "nu", 0.5, "fmi3SetFloat64: nu = 0.5 refused: must be in [0, 0.495]"),
    ("GraspBodySmall", "massScale", 0.5, "fmi3SetFloat64: massScale = 0.5 refused: must be >= 1"),
    ("CompressionTestCube", "E", 0.0, "fmi3SetFloat64: E = 0 Pa refused: must be in [1, 100000000000] Pa"),
])
def test_the_fmu_refuses_out_of_range_parameters_with_a_message(current_fmu, kind, name, param, value, expected):
    messages: list = []
    md, inst = _instance(current_fmu(name), kind, messages)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    try:
        inst.enterInitializationMode()
        before = inst.getFloat64([vr[param]])[0]
        with pytest.raises(Exception, match="status 3"):
            inst.setFloat64([vr[param]], [value])
        assert messages == [(3, "logError", expected)]
        assert inst.getFloat64([vr[param]])[0] == before  # the value was not taken
    finally:
        inst.freeInstance()


def test_in_range_values_and_the_bounds_the_convention_allows_are_accepted(current_fmu):
    messages: list = []
    md, inst = _instance(current_fmu("SingleContact"), "cs", messages)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    try:
        inst.enterInitializationMode()
        inst.setFloat64([vr["nu2"], vr["mu"], vr["nu1"], vr["n"]], [0.49, 0.0, -1.0, 1.0])
        assert messages == []
        assert inst.getFloat64([vr["nu2"]])[0] == 0.49
    finally:
        inst.freeInstance()


def test_fmu_errors_carry_messages(current_fmu):
    messages: list = []
    md, inst = _instance(current_fmu("SingleContact"), "cs", messages)
    try:
        with pytest.raises(Exception):
            inst.doStep(0.0, 1e-3)  # before initialisation
        assert messages[-1][2] == "fmi3DoStep: not allowed in state Instantiated (only in StepMode)"
        with pytest.raises(Exception):
            inst.getFloat64([999999])
        assert messages[-1][2] == "fmi3GetFloat64: value reference 999999 is not a Float64 variable of this FMU"
        with pytest.raises(Exception):
            inst.getInt32([0])
        assert messages[-1][2] == "fmi3GetInt32: not supported by this FMU"
        inst.enterInitializationMode()
        inst.exitInitializationMode()
        with pytest.raises(Exception):
            inst.doStep(0.5, 1e-3)
        assert messages[-1][2].startswith("fmi3DoStep: currentCommunicationPoint = 0.5 differs from the FMU's time 0")
        # a non-finite input makes a derivative non-finite: the message names it
        inst.setFloat64([next(v.valueReference for v in md.modelVariables if v.name == "deltaRef")], [float("nan")])
        with pytest.raises(Exception):
            inst.doStep(0.0, 1e-3)
        assert [m[2] for m in messages[-2:]] == ["fmi3DoStep: der(penRate) = nan is not finite at t = 0",
                                                 "fmi3DoStep: integration stopped; the state was restored to t = 0"]
        assert all(status == 3 and cat == "logError" for status, cat, _m in messages)
    finally:
        inst.freeInstance()
    # a wrong token is reported through the callback given to fmi3Instantiate*
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    got: list = []
    bad = FMU3Slave(guid="{not-this-one}", unzipDirectory=extract(str(current_fmu("SingleContact"))),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bad")
    with pytest.raises(Exception, match="instantiate"):
        bad.instantiate(logMessage=lambda env, st, cat, msg: got.append(msg.decode()))
    assert got == [f'fmi3InstantiateCoSimulation: instantiationToken "{{not-this-one}}" does not match this FMU\'s '
                   f'"{md.guid}" (modelDescription.xml and binary differ)']


@pytest.mark.parametrize("name", ["SingleContact", "CompressionTestCube", "GraspBodySmall"])
def test_nominals_reach_the_solver(current_fmu, name):
    """fmi3GetNominalsOfContinuousStates returns the XML's nominals (importers scale their absolute
    tolerances with them; rumoca returned 1.0 for every state)."""
    messages: list = []
    md, inst = _instance(current_fmu(name), "me", messages)
    try:
        inst.enterInitializationMode()
        inst.exitInitializationMode()
        inst.enterContinuousTimeMode()
        nx = len(md.derivatives)
        nominals = (ctypes.c_double * nx)()
        assert inst.fmi3GetNominalsOfContinuousStates(inst.component, nominals, nx) == 0
        assert list(nominals) == [float(d.variable.derivative.nominal) for d in md.derivatives]
        assert max(nominals) < 1.0
    finally:
        inst.freeInstance()


def test_declared_dependencies_are_complete(current_fmu):
    """Perturbing any state or input of SingleContact changes only outputs and derivatives that declare
    a dependency on it (no dependency is missing from ModelStructure)."""
    messages: list = []
    md, inst = _instance(current_fmu("SingleContact"), "me", messages)
    try:
        inst.enterInitializationMode()
        inst.exitInitializationMode()
        inst.enterContinuousTimeMode()
        nx = len(md.derivatives)
        states = [d.variable.derivative for d in md.derivatives]
        vr = {v.name: v.valueReference for v in md.modelVariables}
        base_x = [3e-4, 2e-3, 1e-3, 5e-3, 0.9e-3]
        base_u = {"deltaRef": 4e-4, "uRef": 1.2e-3}
        out_vrs = [o.variable.valueReference for o in md.outputs]

        def evaluate(x, u):
            inst.setContinuousStates((ctypes.c_double * nx)(*x), nx)
            inst.setFloat64([vr[k] for k in u], list(u.values()))
            dx = (ctypes.c_double * nx)()
            inst.fmi3GetContinuousStateDerivatives(inst.component, dx, nx)
            return np.array(list(dx) + inst.getFloat64(out_vrs))

        ref = evaluate(base_x, base_u)
        unknowns = [*md.derivatives, *md.outputs]
        declared = [{v.valueReference for v in (d.dependencies or [])} for d in unknowns]
        changed_any = 0
        for key, known_vr in [(i, s.valueReference) for i, s in enumerate(states)] + [(k, vr[k]) for k in base_u]:
            x, u = list(base_x), dict(base_u)
            if isinstance(key, int):
                x[key] *= 1.37
            else:
                u[key] *= 1.37
            changed = np.flatnonzero(evaluate(x, u) != ref)
            changed_any += len(changed)
            for j in changed:
                assert known_vr in declared[j], f"{unknowns[j].variable.name} depends on vr {known_vr}"
        assert changed_any > 10
    finally:
        inst.freeInstance()


# ------------------------------------------------------------------------------------------------
# Model Exchange at the importer's default tolerance
# ------------------------------------------------------------------------------------------------

def press_and_slide(t):
    """SingleContact: 0.5 mm press over 100 ms, hold, 2 mm slide over 150 ms from t = 150 ms."""
    return {"deltaRef": 0.5e-3 * min(t / 0.1, 1.0), "uRef": 2e-3 * max(0.0, min((t - 0.15) / 0.15, 1.0))}


def test_single_contact_friction_keeps_its_sign_in_me_at_the_default_tolerance(current_fmu):
    """fmpy's default (no tolerance in the DefaultExperiment): relative tolerance 1e-5, absolute
    tolerance rtol * nominal per state. With rumoca's nominals (all 1.0) importers integrated 10 um
    steps of a 0.5 mm press and fmusim's ME ended the slide at +6.498 N against CS's -6.496 N."""
    model = FMUModel.load(current_fmu("SingleContact"))
    assert model.description.defaultExperiment.tolerance is None
    outputs = model.names("output")
    cs = simulate_cs(model, {}, press_and_slide, 0.35, 1e-3, outputs=outputs)
    me = simulate_me(model, {}, press_and_slide, 0.35, 1e-3, outputs=outputs, relative_tolerance=None)
    assert cs["ft"].iloc[-1] < -6.0
    assert me["ft"].iloc[-1] == pytest.approx(cs["ft"].iloc[-1], rel=2e-3)
    assert me["fn"].iloc[-1] == pytest.approx(cs["fn"].iloc[-1], rel=1e-4)


# ------------------------------------------------------------------------------------------------
# CMake and glibc
# ------------------------------------------------------------------------------------------------

def test_cmakelists_builds_a_loadable_binary(extracted, tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake is not installed")
    folder = extracted("SingleContact")
    ident = md_root(folder).find("CoSimulation").get("modelIdentifier")
    src = tmp_path / "src"
    shutil.copytree(folder / "sources", src)
    build = tmp_path / "build"
    for cmd in (["cmake", "-S", str(src), "-B", str(build), "-DCMAKE_BUILD_TYPE=Release"],
                ["cmake", "--build", str(build)], ["cmake", "--install", str(build), "--prefix", str(tmp_path / "fmu")]):
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stdout + proc.stderr
    lib = tmp_path / "fmu" / "binaries" / PLATFORM / f"{ident}.so"
    assert lib.exists(), sorted(p.name for p in (tmp_path / "fmu").rglob("*"))
    ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL | getattr(ctypes, "RTLD_NOW", 2))  # every symbol resolves (libm linked)


@pytest.mark.parametrize("name", ALL)
def test_binary_runs_on_old_glibc(extracted, name):
    """No symbol of a glibc newer than 2.14 (memcpy): pow@GLIBC_2.29 is bound to pow@GLIBC_2.2.5."""
    if shutil.which("objdump") is None:
        pytest.skip("objdump is not installed")
    lib = next((extracted(name) / "binaries" / PLATFORM).glob("*.so"))
    out = subprocess.run(["objdump", "-T", str(lib)], capture_output=True, text=True, check=True).stdout
    versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+\.\d+(?:\.\d+)?)", out)}
    assert versions and max(versions) <= (2, 14), sorted(versions)
