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


@pytest.fixture(scope="session")
def peanut_run(tmp_path_factory):
    """The bundled peanut scenario (a rounded user mesh that the run first turns onto its resting pose;
    straight paths, the quasi-static closing) run end to end into a temporary folder: the RunReport
    (stages: object, synthesis, closing with its body FMU). The body is the committed
    fmus/GraspBodyPeanut.fmu (orchestrator/run/committed.py; else a build of 4-10 min into the cache);
    the closing takes seconds."""
    from orchestrator.run.pipeline import run_scenario
    from orchestrator.run.scenario import load_scenario

    return run_scenario(load_scenario(REPO / "scenarios" / "peanut.yaml"), tmp_path_factory.mktemp("runs"))


@pytest.fixture(scope="session")
def cube_run(tmp_path_factory):
    """`softgrasp run scenarios/cube.yaml` once per session (about a minute, the committed cube FMU):
    (exit code, result folder). Tests read the folder; they never change it."""
    from orchestrator.cli import main

    out = tmp_path_factory.mktemp("results")
    code = main(["run", str(REPO / "scenarios" / "cube.yaml"), "--out", str(out), "--quiet"])
    return code, out / "cube"


#: the FMUs the tests build with this checkout's build step (the post-processor included, issue 17) as long
#: as fmus/ holds builds from before it: two library models and a small new grasp body (40 nodes)
CURRENT_FMUS = ("SingleContact", "CompressionTestCube", "GraspBodySmall")


def committed_is_current(path: Path) -> bool:
    """fmus/<name>.fmu was built with this checkout's post-processor (its build record says so)."""
    from orchestrator.fmu.build import build_info
    from orchestrator.fmu.postprocess import POSTPROCESS_VERSION

    return path.exists() and build_info(path).get("postprocess") == POSTPROCESS_VERSION


def small_body():
    """A small new grasp body: a 40-node cube of 40 mm with its liftable grasp -> (mesh, contacts)."""
    from orchestrator.geometry.meshing import mesh_primitive
    from orchestrator.grasp.liftable import liftable_grasp

    mesh = mesh_primitive("cube", {"edge": 0.04}, target_nodes=40)
    return mesh, liftable_grasp(mesh)


@pytest.fixture(scope="session")
def current_fmu():
    """current_fmu(name) -> path of an FMU as this checkout's build step makes it (name in CURRENT_FMUS, or a
    committed FMU). The committed fmus/<name>.fmu if its build record names this post-processor, else a
    build through the build cache: the library models with `build_fmu`, GraspBodySmall with
    `sim.body.body_fmu` (a body no FMU in fmus/ has, so it is built). About 70 s the first time, once."""
    from orchestrator.fmu.build import build_fmu
    from orchestrator.fmu.library import flatten_library
    from orchestrator.model import modelgen
    from orchestrator.paths import cache_dir
    from orchestrator.sim.body import body_fmu

    done: dict[str, Path] = {}

    def get(name: str) -> Path:
        if name in done:
            return done[name]
        committed = FMU_DIR / f"{name}.fmu"
        if committed_is_current(committed):
            done[name] = committed
        elif name == "GraspBodySmall":
            mesh, contacts = small_body()
            done[name] = body_fmu(mesh, contacts, R=0.01).path
        elif name in ("SingleContact", "CompressionTestCube", "CompressionTestCylinder"):
            done[name] = build_fmu(flatten_library(), f"SoftGrasp.{name}", None, generator_version=modelgen.GENERATOR_VERSION,
                                   cache_dir=cache_dir() / "fmus").fmu
        else:
            raise AssertionError(f"fmus/{name}.fmu was built before the post-processor; no test build for it")
        return done[name]

    return get
