"""Linear modes of a body FMU (orchestrator/sim/modes.py) against the analytic modes of a body on the table.

The paper's cube (committed FMU) rests on the table, fingers away, on soft table springs (kTable
200 N/m per node, so the bounce is far below the body's elastic modes and the body moves as a rigid
one): its vertical bounce solves M s^2 + n c s + n k = 0 (M the scaled mass, n the table nodes in
contact, k and c per node), and a horizontal translation is damped by the regularised table friction
at s = -muTable g / (vTable massScale) (the friction force muTable tn v / vTable of each node sums to
muTable W v / vTable; vTable 10 mm/s makes it slow against the rocking on the table springs, which
it would otherwise drag along), a twist about the vertical at -muTable sum(tn_i r_i^2) / (vTable I_z). Aliases: a 912 Hz vibration sampled every 1 ms shows at 88 Hz.
"""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator.model.interface import default
from orchestrator.sim.modes import alias_frequency, linear_modes
from orchestrator.sim.options import ClosingOptions, QuasiStaticOptions


def test_alias_frequency():
    assert alias_frequency(912.0, 1e-3) == pytest.approx(88.0)
    assert alias_frequency(1090.0, 1e-3) == pytest.approx(90.0)
    assert alias_frequency(40.0, 1e-3) == pytest.approx(40.0)


def test_modes_of_a_body_resting_on_the_table(cube_body):
    from orchestrator.sim.quasistatic import _QuasiStaticClosing

    mesh, contacts, fmu = cube_body
    k, c, v_table = 200.0, 0.05, 0.01
    planning = {"rho": 50.0, "mu": 0.5, "kTable": k, "cTable": c, "vTable": v_table}
    closing = _QuasiStaticClosing(fmu, contacts, planning, ClosingOptions(), QuasiStaticOptions(), mesh, None)
    try:
        closing.settle()
        state = closing.body.state()
        params = closing.fmu_parameters
        z = closing.body.X[:, 2] + state["u"][2::3]
    finally:
        closing.close()
    n = int(np.sum(z < 0))
    scale = params.get("massScale", default("massScale"))
    mass = scale * 50.0 * fmu.mass_per_density
    assert n >= 9
    modes = linear_modes(fmu, mesh, params, state)
    rigid = [m for m in modes if m.rigid > 0.99]
    # the vertical bounce on n table springs
    bounce = np.roots([mass, n * c, n * k])
    got = min(rigid, key=lambda m: abs(m.eigenvalue - bounce[0]))
    assert got.eigenvalue.imag == pytest.approx(abs(bounce[0].imag), rel=0.01)
    assert got.frequency == pytest.approx(np.sqrt(n * k / mass) / (2 * np.pi), rel=0.01)
    # horizontal translations damped by the table's regularised friction (x and y: a double eigenvalue)
    s = -default("muTable") * default("g") / (v_table * scale)
    near = min(rigid, key=lambda m: abs(m.eigenvalue - s))
    assert abs(near.eigenvalue - s) < 0.01 * abs(s)
    # the rotation about the vertical through the COM, damped by the same friction at each node's
    # lever: s = -muTable sum(tn_i r_i^2) / (vTable I_z), tn_i = k * penetration_i
    x = fmu.rest_nodes + state["u"].reshape(-1, 3)
    m_i = scale * 50.0 * fmu.node_volumes
    com = (m_i[:, None] * x).sum(0) / m_i.sum()
    r2 = ((x - com)[:, :2] ** 2).sum(1)
    tn = k * np.maximum(0.0, -z)
    s_z = -default("muTable") * (tn * r2).sum() / (v_table * (m_i * r2).sum())
    assert abs(s_z - s) > 0.1 * abs(s)        # the table's load is not spread as the mass is
    twist = min(rigid, key=lambda m: abs(m.eigenvalue - s_z))
    assert abs(twist.eigenvalue - s_z) < 0.01 * abs(s_z)
    # the elastic modes are far above: the body moved as a rigid one
    elastic = [m for m in modes if m.rigid < 0.01 and m.frequency > 0]
    assert min(m.frequency for m in elastic) > 10 * got.frequency
