"""Scenario files: schema, bundled scenarios, sweeps, and every user error of `softgrasp run` before any
closing runs (each error: exit code 2, one line naming the file and the field, no result directory)."""

from pathlib import Path

import numpy as np
import pytest

from orchestrator.cli import main
from orchestrator.errors import InputError
from orchestrator.run.scenario import ScenarioError, load_scenario, load_scenarios, validate
from orchestrator.run.sweeps import expand
from orchestrator.run.inputs import inputs_hash
from orchestrator.run.reference import reference_markdown

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = REPO / "scenarios"

CUBE = """\
name: cube-test
object:
  shape: cube
  dimensions: {edge: 80 mm}
  nodes: 162
"""


def test_bundled_scenarios_validate():
    names = {s.name for f in sorted(SCENARIOS.glob("*.yaml")) for s in load_scenarios(f)}
    assert {"cube", "sphere", "cylinder", "peanut", "trilobe"} <= names
    assert sum(n.startswith("cube-sweep--") for n in names) == 4
    peanut = load_scenario(SCENARIOS / "peanut.yaml")
    assert peanut.resolve(peanut.object.mesh).is_file() and peanut.object.shape is None
    trilobe = load_scenario(SCENARIOS / "trilobe.yaml")
    assert trilobe.resolve(trilobe.object.mesh).is_file()


def test_cube_scenario_is_the_paper_cube_with_the_paper_foam():
    from orchestrator.grasp.liftable import paper_grasp
    from orchestrator.run.pipeline import prepare_object, synthesize_grasp

    scn = load_scenario(SCENARIOS / "cube.yaml")
    assert scn.material.E == pytest.approx(4.928e6) and scn.material.nu == 0.39
    obj = prepare_object(scn)
    grasp = synthesize_grasp(scn, obj)
    mesh, contacts = paper_grasp("cube")
    assert np.array_equal(obj.mesh.nodes, mesh.nodes)
    assert np.array_equal(grasp.points, contacts.points)  # so the committed GraspBodyCube.fmu is reused


def test_units_are_converted():
    scn = validate({"name": "u", "object": {"shape": "cube", "dimensions": {"edge": "8 cm"}},
                    "material": {"E": "4928 kPa"}, "fingertip": {"radius": 0.01 * 1000}, "simulation": {"step": "1 ms"}})
    assert scn.object.dimensions.edge == pytest.approx(80.0)
    assert scn.material.E == pytest.approx(4.928e6)
    assert scn.simulation.step == pytest.approx(1e-3)


def test_sweep_expands_to_named_runs():
    doc = {"name": "s", "object": {"shape": "cube", "dimensions": {"edge": 80}},
           "sweep": {"material.E": ["3 MPa", "5 MPa"], "object.nodes": [100, 162], "material.mu": [0.5]}}
    runs = expand(doc)
    assert [d["name"] for d, _ in runs] == ["s--E=3_MPa--nodes=100--mu=0.5", "s--E=3_MPa--nodes=162--mu=0.5",
                                            "s--E=5_MPa--nodes=100--mu=0.5", "s--E=5_MPa--nodes=162--mu=0.5"]
    scns = [validate(d) for d, _ in runs]
    assert scns[3].material.E == pytest.approx(5e6) and scns[3].object.nodes == 162
    assert len({inputs_hash(s) for s in scns}) == 4


def test_inputs_hash_ignores_outputs_and_follows_files(tmp_path):
    a = validate({"name": "h", "object": {"shape": "cube", "dimensions": {"edge": 80}}})
    b = validate({"name": "h", "object": {"shape": "cube", "dimensions": {"edge": 80}}, "outputs": {"plots": False}})
    c = validate({"name": "h", "object": {"shape": "cube", "dimensions": {"edge": 81}}})
    assert inputs_hash(a) == inputs_hash(b) != inputs_hash(c)
    stl = tmp_path / "m.stl"
    stl.write_bytes((SCENARIOS / "meshes" / "peanut.stl").read_bytes())
    doc = {"name": "m", "object": {"mesh": "m.stl"}}
    h1 = inputs_hash(validate(doc, source=str(tmp_path / "x.yaml")))
    stl.write_bytes(stl.read_bytes() + b"\n")
    assert inputs_hash(validate(doc, source=str(tmp_path / "x.yaml"))) != h1


def test_inputs_hash_follows_the_execution_section():
    """softgrasp batch resumes by this hash: adding or changing the execution section reruns."""
    base = {"name": "h", "object": {"shape": "cube", "dimensions": {"edge": 80}}}
    hashes = [inputs_hash(validate({**base, **extra})) for extra in (
        {}, {"execution": {}}, {"execution": {"sensor": {"seed": 1}}}, {"execution": {"robustness": {"enabled": True}}},
        {"execution": {"enabled": False}})]
    assert len(set(hashes)) == len(hashes)
    assert inputs_hash(validate({**base, "execution": {"sensor": {"noise": "2 mN"}}})) == hashes[1]  # the default


def test_execution_defaults_are_the_execution_modules():
    """The schema's execution defaults give orchestrator.sim.execution.emulator's own defaults (FMU damping from the
    scenario's material, as the closing's)."""
    import dataclasses

    from orchestrator.sim.execution import CarryPath, DesignSpec, DriveModel, ExecutionOptions, SensorModel
    from orchestrator.run.resolve import execution_plan

    def execution_settings(scn):
        return execution_plan(scn).kwargs()

    scn = validate({**yaml_cube(), "execution": {}})
    kw = execution_settings(scn)
    assert kw["drive"] == DriveModel() and kw["sensor"] == SensorModel() and kw["spec"] == DesignSpec()
    assert kw["path"] == CarryPath()
    assert kw["options"].gamma == scn.material.gamma and kw["options"].c_t == scn.material.c_t
    assert dataclasses.replace(kw["options"], gamma=ExecutionOptions().gamma, c_t=ExecutionOptions().c_t) == ExecutionOptions()
    assert kw["plant_factors"] == {"E": 1.0, "mu": 1.0, "rho": 1.0} and kw["scale"] == 1.0
    assert kw["robustness_cases"] is False and kw["margin_scales"] is None
    # the values, in the user's units
    e = scn.execution
    assert (e.controller.rate, e.controller.drive_tau) == (200.0, 0.05)
    assert (e.sensor.noise, e.sensor.bias, e.sensor.lag) == (0.002, 0.003, 0.01)
    assert (e.carry.up, e.carry.across) == (200.0, 300.0)
    rob = execution_settings(validate({**yaml_cube(), "execution": {"robustness": {"enabled": True, "E": 0,
                                                                                  "margin_scales": [1, 1.5]}}}))
    assert list(rob["robustness_cases"]) == ["nominal", "mu +20%", "mu -20%", "mass +20%", "mass -20%"]
    assert rob["margin_scales"] == (1.0, 1.5) and list(rob["margin_cases"]) == ["mu -20%", "mass +20%",
                                                                                 "mu -20% & mass +20%"]


def yaml_cube() -> dict:
    import yaml

    return yaml.safe_load(CUBE)


@pytest.mark.parametrize("controller, words", [
    ("{max_crossover: 0.001 Hz}", "no PI gains meet the margins"),
    ("{bound_phase_margin: 89 deg}", "misses the minimums at the stiffness bounds"),
])
def test_an_impossible_controller_is_refused_before_any_stage(tmp_path, capsys, controller, words):
    err = _run_error(tmp_path, capsys, CUBE + f"execution:\n  controller: {controller}\n")
    assert ": execution.controller: " in err and words in err


def test_material_file_from_identify(tmp_path):
    """A material file (as softgrasp identify writes it) gives the law and its parameters; the
    scenario's own fields win; an old mass-spring file (beta) is refused with what to do."""
    (tmp_path / "material.yaml").write_text("name: silicone\nlaw: yeoh\nE_Pa: 3.5e6\nnu: 0.45\nc2: 0.4\nc3: 0.05\n")
    from orchestrator.run.scenario import material_values

    doc = {"name": "m", "object": {"shape": "cube", "dimensions": {"edge": 80}},
           "material": {"file": "material.yaml", "nu": 0.3}}
    scn = validate(doc, source=str(tmp_path / "s.yaml"))
    assert material_values(scn) == {"law": "yeoh", "E": 3.5e6, "nu": 0.3, "c2": 0.4, "c3": 0.05}
    (tmp_path / "material.yaml").write_text("name: foam\nE_Pa: 3.5e6\nnu: 0.35\nbeta: 2.0\n")
    with pytest.raises(ScenarioError, match="material.file: material file .*beta is the cubic edge hardening"):
        material_values(validate(doc, source=str(tmp_path / "s.yaml")))


def test_reference_in_scenarios_readme_is_current():
    text = (SCENARIOS / "README.md").read_text()
    assert reference_markdown() in text, "regenerate: python -m orchestrator.run.reference > scenarios/README.md"


# ------------------------------------------------------------------------------------- error cases

def _run_error(tmp_path, capsys, text: str | None, *, name="bad.yaml", extra=()):
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    out = tmp_path / "results"
    code = main(["run", str(path), "--out", str(out), "--quiet", *extra])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    assert str(path) in err
    assert not out.exists() or not any(out.iterdir()), "no result directory on a user error"
    return err


@pytest.mark.parametrize("text, field, words", [
    ("name: x\nobject: {shape: cube, dimensions: {edge: 80}\n", None, "invalid YAML at line"),
    (CUBE + "materail:\n  E: 4 MPa\n", "materail", "did you mean 'material'"),
    (CUBE + "material:\n  Young: 4 MPa\n", "material.Young", "unknown field"),
    (CUBE + "material:\n  nu: 0.5\n", "material.nu", "less than or equal to 0.495"),
    (CUBE + "material:\n  E: 4.9 mm\n", "material.E", "does not convert to 'Pa'"),
    (CUBE + "material:\n  mu: lots\n", "material.mu", "valid number"),
    (CUBE.replace("edge: 80 mm", "edge: -80 mm"), "object.dimensions.edge", "greater than 0"),
    ("name: x\nobject:\n  mesh: meshes/nothing.stl\n", "object.mesh", "mesh file not found"),
    (CUBE + "simulation:\n  solver: ME\n", "simulation.solver", "'CS'"),
    (CUBE + "execution:\n  sensor: {lag: -1 ms}\n", "execution.sensor.lag", "greater than 0"),
    (CUBE + "execution:\n  controler: {rate: 200 Hz}\n", "execution.controler", "did you mean 'execution.controller'"),
    (CUBE + "execution:\n  controller: {rate: 300 Hz}\n", "execution", "divided by a whole number"),
    (CUBE + "execution:\n  carry: {up: 2 kg}\n", "execution.carry.up", "does not convert to 'mm'"),
    (CUBE + "execution:\n  plant: {mu: 0}\n", "execution.plant.mu", "greater than 0"),
    (CUBE + "execution:\n  robustness: {margin_scales: [0, 1]}\n", "execution.robustness.margin_scales", "(0, 20]"),
])
def test_user_errors(tmp_path, capsys, text, field, words):
    err = _run_error(tmp_path, capsys, text)
    assert words in err
    if field:
        assert f": {field}: " in err


def test_missing_scenario_file(tmp_path, capsys):
    assert "scenario file not found" in _run_error(tmp_path, capsys, None, name="nope.yaml")


def test_unreachable_grasp_is_reported_before_the_closing(tmp_path, capsys):
    text = CUBE + "  pose: {xyz_mm: [3000, 0, 40], zyz_deg: [0, 0, 0]}\n"
    err = _run_error(tmp_path, capsys, text)
    assert "object.pose" in err and "unreachable grasp" in err


def test_sweep_error_names_the_value(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(CUBE + "sweep:\n  material.nu: [0.3, 0.7]\n")
    with pytest.raises(ScenarioError, match=r"material\.nu.*less than or equal to 0\.495.*sweep value"):
        load_scenarios(path)


def test_run_refuses_a_sweep_file(tmp_path, capsys):
    err = _run_error(tmp_path, capsys, CUBE + "sweep:\n  material.mu: [0.3, 0.5]\n")
    assert ": sweep: " in err and "softgrasp batch" in err


def test_rotated_object_is_refused(tmp_path, capsys):
    err = _run_error(tmp_path, capsys, CUBE + "  pose: {xyz_mm: [700, 0, 40], zyz_deg: [0, 30, 0]}\n")
    assert "object" in err and "B must be 0" in err


def test_a_mesh_that_cannot_carry_the_body_law_is_refused_before_a_build(monkeypatch):
    """A mesh with a tetrahedron of no positive volume (here forced in the body's mesh check) stops with
    the field named, before any code generation."""
    from orchestrator.sim import body
    from orchestrator.run import pipeline as P

    def broken(nodes, tets):
        raise ValueError("2 tetrahedra have non-positive volume")

    monkeypatch.setattr(body.TetNetwork, "from_arrays", staticmethod(broken))
    monkeypatch.setattr(body, "build_fmu", lambda *a, **k: pytest.fail("no build for a broken mesh"))
    scn = load_scenario(SCENARIOS / "peanut.yaml")
    obj = P.prepare_object(scn)
    grasp = P.synthesize_grasp(scn, obj)
    with pytest.raises(InputError, match="object.mesh: the mesh cannot carry the body law: 2 tetrahedra"):
        P.run_closing(scn, obj, grasp, P.plan_hand(scn, obj, grasp))
