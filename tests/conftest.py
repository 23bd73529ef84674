import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FMU_DIR = REPO / "fmus"


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    return FMU_DIR


@pytest.fixture(scope="session")
def single_contact_fmu() -> Path:
    path = FMU_DIR / "SingleContact.fmu"
    assert path.exists(), "fmus/SingleContact.fmu is missing: run `softgrasp build-fmus`"
    return path


#: planning material of the paper-object closings shared by the tests (FMU parameter names, SI; the rest
#: are the FMU's defaults): the scenario cube's density and friction
CUBE_PLANNING = {"rho": 50.0, "mu": 0.5}


def _paper_body(name: str):
    from orchestrator.sim.body import body_fmu
    from orchestrator.grasp.liftable import paper_grasp

    mesh, contacts = paper_grasp(name)
    return mesh, contacts, body_fmu(mesh, contacts, R=0.01)


def _dynamic_closing(body):
    from orchestrator.sim.options import ClosingOptions
    from orchestrator.sim.closing import close_grasp

    _mesh, contacts, fmu = body
    return close_grasp(fmu, contacts, CUBE_PLANNING, ClosingOptions())


@pytest.fixture(scope="session")
def cube_body():
    """The paper's cube, its Algorithm-1 grasp on the liftable points and its body FMU (the committed
    fmus/GraspBodyCube.fmu): (mesh, contacts, fmu)."""
    return _paper_body("cube")


@pytest.fixture(scope="session")
def sphere_body():
    """The paper's sphere as :func:`cube_body` (fmus/GraspBodySphere.fmu)."""
    return _paper_body("sphere")


@pytest.fixture(scope="session")
def cylinder_body():
    """The paper's lying cylinder as :func:`cube_body` (fmus/GraspBodyCylinder.fmu)."""
    return _paper_body("cylinder")


@pytest.fixture(scope="session")
def cube_closing(cube_body):
    """One dynamic closing (close_grasp) of the cube with the default ClosingOptions and CUBE_PLANNING
    (about 35 s): its per-finger thresholds are the plan that tests/test_execution.py executes, and
    the reference of the quasi-static path (tests/test_quasistatic.py)."""
    return _dynamic_closing(cube_body)


@pytest.fixture(scope="session")
def sphere_closing(sphere_body):
    """The dynamic closing of the sphere as :func:`cube_closing` (about 40-60 s; tests/test_closing.py,
    tests/test_quasistatic.py)."""
    return _dynamic_closing(sphere_body)


@pytest.fixture(scope="session")
def cylinder_closing(cylinder_body):
    """The dynamic closing of the cylinder as :func:`cube_closing` (about 45-80 s)."""
    return _dynamic_closing(cylinder_body)


@pytest.fixture(scope="session")
def sphere_scenario_run(tmp_path_factory):
    """The bundled sphere scenario run end to end with its defaults (hand paths through the motors, the
    breakaway finger model, the quasi-static closing) and ``outputs.animation: true``, written to a
    temporary folder (about 15-35 s): the RunReport."""
    from orchestrator.run.pipeline import run_scenario
    from orchestrator.run.scenario import load_scenario

    scn = load_scenario(REPO / "scenarios" / "sphere.yaml")
    scn = scn.model_copy(update={"outputs": scn.outputs.model_copy(update={"animation": True})})
    return run_scenario(scn, tmp_path_factory.mktemp("runs"))
