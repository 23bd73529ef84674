"""The body law in the generated FMUs (issue 13): the compression specimens follow the analytic
hyperelastic law to 60 % strain, their lateral strain gives the requested Poisson's ratio, the
generated equations equal the numpy mirror (orchestrator.model.tet_network) at random states, and
the grasp body and a specimen of the same law give the same stress at the same strain."""

from __future__ import annotations

import numpy as np
import pytest

from fmu_probe import Probe
from orchestrator.fmu.cosim import CoSimulation, FMUModel
from orchestrator.fmu.library import LIBRARY_SPECIMENS, SPECIMEN_NODES, compression_specimen
from orchestrator.model import modelgen
from orchestrator.model.interface import AXES, law_values
from orchestrator.model.material import Hyperfoam, NeoHookean, Yeoh
from orchestrator.model.tet_network import TetNetwork

LEVELS = (0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6)


def specimen(name: str, law=None) -> modelgen.Specimen:
    shape, width, height, structure = LIBRARY_SPECIMENS[name]
    return compression_specimen(shape, width, height, law=law or structure, target_nodes=SPECIMEN_NODES, name=name)


def ramp_and_hold(path, parameters: dict, height: float, levels=LEVELS, ramp=0.1, hold=0.25, dt=1e-3):
    """Quasi-static points: the platen moves smoothly to each nominal strain of ``levels`` in ``ramp``
    s and holds ``hold`` s; returns (stress Pa, lateral strain) at the end of every hold."""
    stress, lateral = [], []
    with CoSimulation(FMUModel.load(path), parameters, outputs=["stress", "lateralStrain", "strain"]) as sim:
        start = 0.0
        for level in levels:
            n_ramp, n_hold = int(round(ramp / dt)), int(round(hold / dt))
            for i in range(n_ramp + n_hold):
                s = min((i + 1) / n_ramp, 1.0)
                smooth = s * s * (3 - 2 * s)
                out = sim.step(dt, {"dRef": height * (start + (level - start) * smooth)})
            assert out["strain"] == pytest.approx(level, rel=1e-6)
            stress.append(out["stress"])
            lateral.append(out["lateralStrain"])
            start = level
    return np.array(stress), np.array(lateral)


# a stiffening rubber (Yeoh: a silicone-like set, nearly incompressible) and a foam with a plateau
# (one hyperfoam term, alpha = 8 with alpha2's term switched off, nu = 0.05)
STIFFENING = ("CompressionTestCube", Yeoh(E=1.2e6, nu=0.45, c2=-0.05, c3=0.02))
PLATEAU = ("CompressionTestCylinder", Hyperfoam(E=2e5, nu=0.05, alpha=8, alpha2=-2, frac2=0.0))


@pytest.mark.parametrize("case", [STIFFENING, PLATEAU], ids=["stiffening-yeoh", "plateau-hyperfoam"])
def test_specimen_fmu_follows_the_analytic_law_to_60_percent(fmu_dir, case):
    name, law = case
    spec = specimen(name)
    stress, _ = ramp_and_hold(fmu_dir / f"{name}.fmu", law_values(law), spec.height)
    analytic = -law.nominal_stress(-np.array(LEVELS))
    np.testing.assert_allclose(stress, analytic, rtol=0.05)
    secant = analytic / (law.E * np.array(LEVELS))
    if name == "CompressionTestCube":   # the rubber stiffens: secant modulus at 60 % well above E
        assert secant[-1] > 1.5
    else:                               # the foam softens (secant 0.60 E at 40 %), then densifies
        assert secant[4] < 0.65 and secant[-1] > 1.15 * secant[4]


@pytest.mark.parametrize("nu", [0.0, 0.25, 0.45])
def test_specimen_fmu_lateral_strain_gives_the_requested_poisson_ratio(fmu_dir, nu):
    name = "CompressionTestCylinder"
    law = Hyperfoam(E=2e5, nu=nu, alpha=8, alpha2=-2, frac2=0.0)
    spec = specimen(name)
    _, lateral = ramp_and_hold(fmu_dir / f"{name}.fmu", law_values(law), spec.height, levels=(0.05, 0.2))
    # a hyperfoam's uniaxial lateral stretch is lambda^-nu exactly: nu = ln(lateral stretch) / -ln(lambda)
    apparent = np.log1p(lateral) / -np.log1p(-np.array([0.05, 0.2]))
    np.testing.assert_allclose(apparent, nu, atol=0.03)


def _random_state(nodes: np.ndarray, free, scale: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = rng.normal(scale=scale, size=nodes.shape)
    return u * np.array([[free(i, a) for a in range(3)] for i in range(len(nodes))])


@pytest.mark.parametrize("name,law", [("CompressionTestCube", Yeoh(E=1e6, nu=0.45, c2=0.3, c3=0.1)),
                                      ("CompressionTestCylinder", Hyperfoam(E=2e5, nu=0.2, alpha=8, alpha2=-2,
                                                                            frac2=0.4))],
                         ids=["yeoh", "hyperfoam-two-terms"])
def test_generated_specimen_law_equals_the_numpy_mirror(fmu_dir, name, law):
    """At a random deformation (2 mm node displacements, platens at rest) the FMU's node forces are
    the numpy network's -dE/dx for the same law, to rounding."""
    spec = specimen(name)
    X = spec.nodes
    face = (X[:, 2] < 1e-9) | (X[:, 2] > spec.height - 1e-9)
    u = _random_state(X, lambda i, a: not (a == 2 and face[i]), 2e-3, seed=1)
    names = [f"fs{AXES[a]}{i}" for i in range(len(X)) for a in range(3) if not (a == 2 and face[i])]
    state = {f"u{AXES[a]}{i}": u[i, a] for i in range(len(X)) for a in range(3) if not (a == 2 and face[i])}
    with Probe(fmu_dir / f"{name}.fmu", law_values(law)) as probe:
        fmu = probe.at(state, names)
    F = TetNetwork.from_arrays(X, spec.tets).forces(X + u, law)
    ref = np.array([F[i, a] for i in range(len(X)) for a in range(3) if not (a == 2 and face[i])])
    np.testing.assert_allclose(fmu, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


@pytest.fixture(scope="module")
def cube_body_spec():
    from orchestrator.grasp.liftable import paper_grasp
    from orchestrator.sim.body import body_spec

    mesh, contacts = paper_grasp("cube")
    spec, _shift = body_spec(mesh, contacts, R=0.01, gap=0.002, max_depth=0.008)
    return spec


def test_generated_body_law_equals_the_numpy_mirror(fmu_dir, cube_body_spec):
    """The committed cube body (neo-Hookean) at a random deformation: fs = numpy -dE/dx."""
    law = NeoHookean(E=3e5, nu=0.3)
    X = cube_body_spec.nodes
    u = _random_state(X, lambda i, a: True, 1e-3, seed=2)
    names = [f"fs{AXES[a]}{i}" for i in range(len(X)) for a in range(3)]
    with Probe(fmu_dir / "GraspBodyCube.fmu", law_values(law)) as probe:
        fmu = probe.at({f"u{AXES[a]}{i}": u[i, a] for i in range(len(X)) for a in range(3)}, names)
    ref = TetNetwork.from_arrays(X, cube_body_spec.tets).forces(X + u, law).reshape(-1)
    np.testing.assert_allclose(fmu, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


@pytest.mark.slow
def test_grasp_body_and_specimen_give_the_same_stress_at_the_same_strain(fmu_dir, cube_body_spec, tmp_path):
    """One law, two models: a small neo-Hookean specimen (built here) held at 30 % strain, and the
    committed cube grasp body put in the homogeneous uniaxial state of that strain (its top face's
    nodal forces over its area): the same nominal stress."""
    from orchestrator.fmu.build import build_fmu
    from orchestrator.fmu.library import functions_text

    law = NeoHookean(E=3e5, nu=0.3)
    spec = compression_specimen("cube", 0.04, 0.04, law=law, target_nodes=40, name="Specimen")
    text = modelgen.compression_test_model(spec)
    pkg = "package SoftGrasp\n" + functions_text() + "\n" + text.replace("within SoftGrasp;\n", "") + "end SoftGrasp;\n"
    path = build_fmu(pkg, "SoftGrasp.Specimen", tmp_path / "Specimen.fmu").fmu
    strain = 0.3
    stress, _ = ramp_and_hold(path, law_values(law), spec.height, levels=(strain,), ramp=0.2, hold=0.3)

    X = cube_body_spec.nodes
    lam = 1.0 - strain
    t = float(law.uniaxial(np.array([lam]))[1][0])  # lateral stretch of the free uniaxial state
    centre = X.mean(axis=0)
    x = centre + (X - centre) * np.array([t, t, lam])
    u = x - X
    top = np.flatnonzero(X[:, 2] > X[:, 2].max() - 1e-9)
    names = [f"fsz{i}" for i in top]
    with Probe(fmu_dir / "GraspBodyCube.fmu", law_values(law)) as probe:
        fz = probe.at({f"u{AXES[a]}{i}": u[i, a] for i in range(len(X)) for a in range(3)}, names)
    side = X[:, 0].max() - X[:, 0].min()
    body_stress = fz.sum() / side**2   # the body pushes its top face up: nominal compressive stress
    assert stress[0] == pytest.approx(body_stress, rel=2e-3)
    assert body_stress == pytest.approx(-law.nominal_stress(-strain), rel=1e-6)
