"""The SingleContact FMU against the contact law (eqs. 4-10) computed independently here."""

import math

import numpy as np
import pytest

from orchestrator.fmu.cosim import CoSimulation, FMUModel
from orchestrator.errors import InputError


def psi(E1, nu1, E2, nu2):  # eq. 7, written again here on purpose (independent of the library)
    return 1.0 / ((1 - nu1**2) / E1 + (1 - nu2**2) / E2)


def press(fmu, params, depth, t_end=0.4, dt=1e-3):
    """Quasi-static press: indentation ramps linearly to depth over t_end."""
    model = FMUModel.load(fmu)
    with CoSimulation(model, params) as sim:
        n = int(round(t_end / dt))
        for i in range(n):
            sim.step(dt, {"deltaRef": depth * (i + 1) / n, "uRef": 0.0})
        return sim.trace()


@pytest.mark.parametrize("E2, nu2, R, n", [
    (4.928e6, 0.39, 0.010, 1.5),   # the paper's foam, 10 mm tip
    (1.0e6, 0.30, 0.006, 1.5),
    (2.0e7, 0.45, 0.015, 1.2),
    (4.928e6, 0.0, 0.012, 1.0),    # linear law
])
def test_quasi_static_indentation_matches_eqs_4_to_8(single_contact_fmu, E2, nu2, R, n):
    E1, nu1, gamma = 210e9, 0.3, 5.0
    tr = press(single_contact_fmu, {"E2": E2, "nu2": nu2, "R": R, "n": n, "E1": E1, "nu1": nu1, "gamma": gamma}, depth=1e-3)
    K = 2 * psi(E1, nu1, E2, nu2) * math.sqrt(R)          # eq. 6
    C = 4 * math.pi * R * gamma                          # eq. 8
    touching = tr[tr.delta > 1e-6]
    assert len(touching) > 100
    static = K * touching.delta.to_numpy() ** n
    expected = np.maximum(0, static + C * touching.deltaDot.to_numpy())  # eqs. 4-5
    np.testing.assert_allclose(touching.fn.to_numpy(), expected, rtol=1e-6)
    # quasi-static: the damping part is small, and the static part reaches K*depth^n at the end
    assert abs(tr.fn.iloc[-1] - K * tr.delta.iloc[-1] ** n) / tr.fn.iloc[-1] < 1e-2
    assert tr.delta.iloc[-1] == pytest.approx(1e-3, rel=2e-2)


def test_no_force_without_penetration(single_contact_fmu):
    model = FMUModel.load(single_contact_fmu)
    with CoSimulation(model, {}) as sim:
        for _ in range(50):
            sim.step(1e-3, {"deltaRef": -1e-3, "uRef": 1e-3})
        tr = sim.trace()
    assert (tr.fn == 0).all() and (tr.ft == 0).all()


def test_stick_then_slip(single_contact_fmu):
    """Fixed indentation, tangential displacement ramping: |f_t| = k_t*u in stick, mu*f_n in slip."""
    kt, mu, ct = 1.0e4, 0.5, 1.0
    model = FMUModel.load(single_contact_fmu)
    depth, slide, dt = 0.5e-3, 1.5e-3, 1e-3
    with CoSimulation(model, {"kt": kt, "mu": mu, "ct": ct}) as sim:
        for _ in range(200):                       # press and settle
            sim.step(dt, {"deltaRef": depth, "uRef": 0.0})
        for i in range(1000):                       # slide at 1.5 mm/s
            sim.step(dt, {"deltaRef": depth, "uRef": slide * (i + 1) / 1000})
        tr = sim.trace().iloc[201:]
    fn = tr.fn.to_numpy()
    assert np.ptp(fn) / fn.mean() < 1e-6, "normal load must stay fixed while sliding"
    limit = mu * fn
    stick = kt * tr.u.to_numpy() < 0.9 * limit
    slip = kt * tr.u.to_numpy() > 1.2 * limit
    assert stick.sum() > 50 and slip.sum() > 50
    # stick: anchor fixed at 0, f_t = -(k_t*u + c_t*u_dot) (eq. 10)
    np.testing.assert_allclose(tr.s.to_numpy()[stick], 0.0, atol=1e-12)
    np.testing.assert_allclose(tr.ft.to_numpy()[stick], -(kt * tr.u + ct * tr.uDot).to_numpy()[stick], rtol=1e-9, atol=1e-12)
    assert (tr.slipping.to_numpy()[stick] == 0).all()
    # slip: Coulomb (eq. 9), opposite to the sliding velocity, flagged as slipping
    np.testing.assert_allclose(tr.ft.to_numpy()[slip], -limit[slip], rtol=1e-3)
    # the deformation rests on the slip limit (the bodies' rate law): the anchor s = u - w follows the tip
    np.testing.assert_allclose(kt * np.abs(tr.w.to_numpy()[slip]), limit[slip], rtol=1e-3)
    assert (tr.slipping.to_numpy()[slip] == 1).all()


def test_anchor_resets_when_contact_breaks(single_contact_fmu):
    model = FMUModel.load(single_contact_fmu)
    with CoSimulation(model, {}) as sim:
        for i in range(300):
            sim.step(1e-3, {"deltaRef": 0.5e-3, "uRef": 2e-3 * min(1, i / 200)})
        assert abs(sim.outputs()["w"]) > 0
        for _ in range(100):
            sim.step(1e-3, {"deltaRef": -1e-3, "uRef": 2e-3})
        out = sim.outputs()
    assert out["fn"] == 0 and abs(out["w"]) < 1e-9


@pytest.mark.parametrize("name, value", [("nu2", 0.5), ("nu2", 0.7), ("nu1", 0.5), ("E2", 0.0), ("E2", -1e6), ("E1", 0.0), ("R", 0.0), ("R", -0.01)])
def test_bad_parameters_rejected_before_simulation(single_contact_fmu, name, value):
    model = FMUModel.load(single_contact_fmu)
    with pytest.raises(InputError, match=name):
        CoSimulation(model, {name: value})


def test_parameters_take_units(single_contact_fmu):
    model = FMUModel.load(single_contact_fmu)
    values = model.check_parameters({"E2": "4.928 MPa", "R": (10, "mm")})
    assert values == {"E2": pytest.approx(4.928e6), "R": pytest.approx(0.01)}
    with pytest.raises(InputError, match="R"):
        model.check_parameters({"R": "10 N"})
