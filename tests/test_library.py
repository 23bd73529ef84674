"""modelica/ and fmus/ are in step: generated Modelica is current, and a rebuild reproduces fmus/."""

import zipfile

import numpy as np
import pytest

from orchestrator.fmu import build as fmu_build
from orchestrator.fmu import library
from orchestrator.fmu.library import FMU_DIR, LIBRARY_MODELS, compare_fmus, stale_files, stale_fmus


def test_generated_modelica_is_current():
    assert stale_files() == [], "run `softgrasp build-fmus` and commit modelica/ and fmus/"


def test_fmus_reproduce_byte_for_byte_from_modelica():
    """Rebuild every library FMU from modelica/ and compare with the committed fmus/ (stale check)."""
    assert stale_fmus() == {}, "fmus/ is stale against modelica/: run `softgrasp build-fmus` and commit"


def test_compare_detects_a_change(tmp_path):
    src = FMU_DIR / "SingleContact.fmu"
    changed = tmp_path / "changed.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(changed, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"Penetration", b"Penetratio_")
            zout.writestr(item, data)
    assert compare_fmus(src, changed) == ["modelDescription.xml"]


def test_deterministic_zip(tmp_path):
    (tmp_path / "d" / "sub").mkdir(parents=True)
    (tmp_path / "d" / "b.txt").write_text("b")
    (tmp_path / "d" / "sub" / "a.txt").write_text("a")
    fmu_build.write_deterministic_zip(tmp_path / "d", tmp_path / "1.zip")
    (tmp_path / "d" / "b.txt").touch()  # a new mtime must not change the bytes
    fmu_build.write_deterministic_zip(tmp_path / "d", tmp_path / "2.zip")
    assert (tmp_path / "1.zip").read_bytes() == (tmp_path / "2.zip").read_bytes()


def test_flattened_library_is_one_package():
    text = library.flatten_library()
    assert text.startswith("package SoftGrasp") and text.rstrip().endswith("end SoftGrasp;")
    assert "within" not in text
    for name in LIBRARY_MODELS:
        assert f"model {name}" in text


def test_build_cache_is_reused(tmp_path):
    """A second build with the same Modelica text and toolchain copies the cached FMU: nothing is built."""
    text = library.flatten_library()
    cache = tmp_path / "cache"
    first = fmu_build.build_fmu(text, "SoftGrasp.SingleContact", tmp_path / "a.fmu", cache_dir=cache)
    second = fmu_build.build_fmu(text, "SoftGrasp.SingleContact", tmp_path / "b.fmu", cache_dir=cache)
    assert not first.cached and second.cached
    assert second.codegen_s == 0 and second.compile_s == 0
    assert (tmp_path / "a.fmu").read_bytes() == (tmp_path / "b.fmu").read_bytes()
    other = fmu_build.build_fmu(text, "SoftGrasp.SingleContact", tmp_path / "c.fmu", cache_dir=cache, opt="-O0")
    assert not other.cached  # another flag is another key


@pytest.mark.slow
def test_examples_simulate_the_documented_experiments(tmp_path):
    """The library's Examples compile with rumoca and do what their Documentation says: the press
    reaches K*delta^1.5 (eqs. 4-7), the slide saturates at mu*fn; the cube compression follows
    the specimen law's analytic uniaxial curve to 60 % strain, with slope E and lateral strain nu at small strain."""
    import math

    from orchestrator.fmu.cosim import FMUModel, simulate_cs
    from orchestrator.model.interface import FRICTION, PAPER_FOAM, STEEL_TIP, TIP_RADIUS

    text = library.flatten_library()
    fmu = fmu_build.build_fmu(text, "SoftGrasp.Examples.PressAndSlide", tmp_path / "PressAndSlide.fmu").fmu
    model = FMUModel.load(fmu)
    tr = simulate_cs(model, {}, None, 1.2, 1e-3, outputs=["fn", "ft", "delta"])
    psi = 1 / ((1 - STEEL_TIP.nu ** 2) / STEEL_TIP.E + (1 - PAPER_FOAM.nu ** 2) / PAPER_FOAM.E)
    K = 2 * psi * math.sqrt(TIP_RADIUS)
    hold = tr.iloc[int(round(0.58 / 1e-3))]
    assert hold.fn == pytest.approx(K * hold.delta ** 1.5, rel=1e-3)
    assert hold.delta == pytest.approx(0.5e-3, rel=1e-3)
    end = tr.iloc[-1]
    assert abs(end.ft) == pytest.approx(FRICTION * end.fn, rel=1e-3)
    cube = fmu_build.build_fmu(text, "SoftGrasp.Examples.CompressCube", tmp_path / "CompressCube.fmu").fmu
    tr = simulate_cs(FMUModel.load(cube), {}, None, 3.5, 1e-3, outputs=["stress", "strain", "lateralStrain"])
    law = library.LIBRARY_SPECIMENS["CompressionTestCube"][3]
    assert tr.strain.iloc[-1] == pytest.approx(0.6, rel=1e-6)
    rows = tr[tr.strain > 0.05].iloc[::50]  # the ramp's numerical drag (1.5 kPa) is under 1 % there
    P, lateral = law.uniaxial(1.0 - rows.strain.to_numpy())
    np.testing.assert_allclose(rows.stress, -P, rtol=0.02)  # the slow ramp is quasi-static
    small = tr[(tr.strain > 0.002) & (tr.strain < 0.006)]
    assert np.polyfit(small.strain, small.stress, 1)[0] == pytest.approx(law.E, rel=0.05)
    assert (small.lateralStrain / small.strain).mean() == pytest.approx(law.nu, rel=0.05)


_IF_IN_FUNCTION = """package IfInFunction
  function sideOf "1 when d >= 0, else -1: the facet contact's side test"
    input Real d;
    output Real s;
  algorithm
    s := noEvent(if d >= 0 then 1 else -1);
  end sideOf;
  model Sweep
    Real d(start = -1, fixed = true);
    output Real inFunction;
    output Real inEquation;
  equation
    der(d) = 1;
    inFunction = sideOf(d);
    inEquation = noEvent(if d >= 0 then 1 else -1);
  end Sweep;
end IfInFunction;
"""


def test_rumoca_folds_if_expressions_in_functions(tmp_path):
    """Why the grasp bodies' facet contact and stick/slip are generated equations and not Functions
    (issue 19, item 5a): rumoca 0.9.20 evaluates an if-expression inside a function's algorithm once,
    to a constant, while the same expression in an equation switches. Both laws test sides and
    limits (``noEvent(if ...)``); a min/max rewrite would change their arithmetic, and the paper
    objects' thresholds must stay bit-identical. When this test fails, the compiler has been fixed
    and the generator can call Functions."""
    from orchestrator.fmu.cosim import FMUModel, simulate_cs

    fmu = fmu_build.build_fmu(_IF_IN_FUNCTION, "IfInFunction.Sweep", tmp_path / "Sweep.fmu").fmu
    tr = simulate_cs(FMUModel.load(fmu), {}, None, 2.0, 0.1, outputs=["inFunction", "inEquation"])
    assert set(tr.inEquation) == {-1.0, 1.0}      # the equation switches at d = 0
    assert set(tr.inFunction) == {-1.0}           # the function's output is the folded constant
