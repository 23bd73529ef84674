"""Machine-independent generator numerics (model/portable.py): the small-matrix kernels against numpy,
and the generated Modelica text (so the content hash that finds committed and cached FMUs) the same
whichever BLAS kernels and SIMD extensions numpy uses on this CPU."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.model import portable

REPO = Path(__file__).resolve().parent.parent

#: prints the sha256 of the generated text of the paper cube's grasp body and of both compression specimens
DIGESTS = r"""
import hashlib
from orchestrator.fmu.library import LIBRARY_SPECIMENS, compression_specimen, SPECIMEN_NODES
from orchestrator.grasp.liftable import paper_grasp
from orchestrator.model.modelgen import compression_test_model
from orchestrator.sim.body import body_modelica, body_spec
from orchestrator.sim.options import ClosingOptions
o = ClosingOptions()
mesh, contacts = paper_grasp("cube")
spec, _ = body_spec(mesh, contacts, R=0.01, gap=o.approach_gap, max_depth=o.max_depth)
texts = [body_modelica(spec)]
for name, (shape, width, height, law) in sorted(LIBRARY_SPECIMENS.items()):
    texts.append(compression_test_model(compression_specimen(shape, width, height, law=law, target_nodes=SPECIMEN_NODES, name=name)))
print(" ".join(hashlib.sha256(t.encode()).hexdigest()[:16] for t in texts))
"""


def _digests(**env) -> str:
    full = {**os.environ, "PYTHONPATH": str(REPO), **env}
    proc = subprocess.run([sys.executable, "-c", DIGESTS], capture_output=True, text=True, env=full, cwd=REPO, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc.stdout.strip().splitlines()[-1]


def test_generated_text_does_not_depend_on_the_blas_kernels_or_simd():
    """OpenBLAS picks its kernels by CPU (Haswell, SkylakeX, Zen...) and numpy its SIMD loops: forcing
    the oldest ones must give the same text as this CPU's own (a committed FMU built on one machine is
    then found on any other)."""
    native = _digests()
    assert len(native.split()) == 3
    for env in ({"OPENBLAS_CORETYPE": "Prescott"}, {"OPENBLAS_CORETYPE": "Sandybridge"},
                {"NPY_DISABLE_CPU_FEATURES": "X86_V3"}):
        assert _digests(**env) == native, env


def _matrices(n=200, seed=3):
    rng = np.random.default_rng(seed)
    m = rng.normal(size=(n, 3, 3))
    return m + 2.0 * np.eye(3)  # well conditioned


def test_det_and_inverse_agree_with_lapack():
    m = _matrices()
    assert np.allclose(portable.det3(m), np.linalg.det(m), rtol=1e-13, atol=0)
    inv = portable.inv3(m)
    assert np.allclose(inv, np.linalg.inv(m), rtol=1e-11, atol=1e-13)
    assert np.allclose(np.einsum('tij,tjk->tik', inv, m), np.eye(3), atol=1e-12)


def test_vector_kernels_agree_with_numpy():
    rng = np.random.default_rng(5)
    u, v = rng.normal(size=(2, 100, 3))
    assert np.allclose(portable.cross3(u, v), np.cross(u, v), rtol=1e-14, atol=1e-15)
    assert np.allclose(portable.dot3(u, v), (u * v).sum(axis=1), rtol=1e-13, atol=1e-15)
    assert np.allclose(portable.norm3(u), np.linalg.norm(u, axis=1), rtol=1e-14)


def test_total_is_the_exactly_rounded_sum():
    x = np.array([1e16, 1.0, -1e16, 1.0] * 10)
    assert portable.total(x) == 20.0
    rng = np.random.default_rng(1)
    y = rng.normal(size=(37, 3))
    assert portable.total(y) == math.fsum(y.ravel())


@pytest.mark.parametrize("seed", [0, 1])
def test_tet_network_coefficients_unchanged_in_meaning(seed):
    """The reformulated rest coefficients still give I1 = tr C and the volume of the deformed tets."""
    from orchestrator.model.network import lattice_box
    from orchestrator.model.tet_network import TetNetwork

    nodes, tets = lattice_box((2, 2, 2), (0.02, 0.03, 0.04))
    net = TetNetwork.from_arrays(nodes, tets)
    F = np.eye(3) + 0.2 * np.random.default_rng(seed).normal(size=(3, 3))
    x = nodes @ F.T
    s = net.squared_edges(x)
    I1 = (net.i1_coeff * s).sum(axis=1)
    C = F.T @ F
    assert np.allclose(I1, np.trace(C), rtol=1e-12)
    I2 = 0.5 * np.einsum("tk,tkf,tf->t", s, net.i2_coeff, s)
    assert np.allclose(I2, 0.5 * (np.trace(C) ** 2 - np.trace(C @ C)), rtol=1e-10)
    assert np.allclose(net.volume.sum(), 0.02 * 0.03 * 0.04, rtol=1e-12)
