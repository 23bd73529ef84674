"""The FMU post-processor (orchestrator.fmu.postprocess) and its SoftGrasp tables (orchestrator.fmu.models)
as functions, on rumoca's own output (issue 17).

rumoca's ``fmi3`` output of SingleContact is generated once per session (under a second); the
post-processor runs on copies of it. What the FMUs carry after the build (which runs the
post-processor) is checked in tests/test_fmu_interop.py.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.fmu import build as fmu_build
from orchestrator.fmu.cosim import FMUModel, simulate_cs
from orchestrator.fmu.library import flatten_library
from orchestrator.fmu.models import experiment_annotation, model_identifier_for, softgrasp_inputs
from orchestrator.fmu.postprocess import (PostprocessError, VariableInfo, derivative_unit, parse_unit, postprocess,
                                          short_literal)



@pytest.fixture(scope="session")
def rumoca_output(tmp_path_factory):
    """A folder with rumoca's raw fmi3 output for SoftGrasp.SingleContact (needs the compiler)."""
    if fmu_build.compiler_problem():
        pytest.skip(fmu_build.compiler_problem())
    root = tmp_path_factory.mktemp("rumoca")
    (root / "model.mo").write_text(flatten_library())
    fmu_build._codegen(root / "model.mo", "SoftGrasp.SingleContact", root / "gen")
    return root / "gen"


@pytest.fixture
def raw(rumoca_output, tmp_path):
    """A fresh copy of rumoca's output to post-process."""
    return Path(shutil.copytree(rumoca_output, tmp_path / "gen"))


def md_variables(folder: Path) -> dict[str, dict]:
    return {el.get("name"): dict(el.attrib) for el in ET.parse(folder / "modelDescription.xml").getroot().find("ModelVariables")}


# ------------------------------------------------------------------------------------------------
# units, literals, the experiment annotation (pure functions)
# ------------------------------------------------------------------------------------------------

def test_unit_parser_and_derivative_units():
    assert parse_unit("N") == ({"kg": 1, "m": 1, "s": -2}, 1.0)
    assert parse_unit("N.s/m2") == ({"kg": 1, "m": -1, "s": -1}, 1.0)
    assert parse_unit("kg/m3") == ({"kg": 1, "m": -3}, 1.0)
    assert parse_unit("rad/s") == ({"rad": 1, "s": -1}, 1.0)
    assert parse_unit("1") == ({}, 1.0)
    assert parse_unit("mm") == ({"m": 1}, 1e-3)
    assert parse_unit("N.m") == parse_unit("J")
    assert [derivative_unit(u) for u in ("m", "m/s", "1", "N/m")] == ["m/s", "m/s2", "1/s", "N/(m.s)"]
    with pytest.raises(ValueError):
        parse_unit("furlong")


def test_short_literals_drop_float_noise_only():
    assert short_literal(-0.052000000000000005) == "-0.052"
    assert short_literal(0.1 + 0.2) == "0.3"
    assert short_literal(1e-6) == "1e-06"
    # a genuine full-precision value (a calibration) is kept bit for bit
    for x in (5.801786029325411, 0.04802292175704459, 6.188153737474501, 9.338413535198877e-05):
        assert short_literal(x) == repr(x)
    for x in np.random.default_rng(0).normal(size=200) * 10.0 ** np.random.default_rng(1).integers(-9, 9, 200):
        assert abs(float(short_literal(x)) - x) <= 4 * np.spacing(abs(x))


PACKAGE = '''package P "mentions experiment(StopTime = 99) in a string"
  model A "A"
    Real x(start = 1);
  equation
    der(x) = -x;
    annotation(Documentation(info = "<html>experiment(StopTime = 7)</html>"),
               experiment(StartTime = 0.5, StopTime = 2, Tolerance = 1e-7, Interval = 2e-3, __Dymola_Algorithm = "Dassl"));
  end A;
  package Sub
    // model A annotation(experiment(StopTime = 5)); in a comment
    model A
      Real y = 1 annotation(Dialog(group = "g"));
      annotation(experiment(StopTime = 3));
    end A;
    model NoExperiment
      Real z = 2;
      annotation(Documentation(info = "experiment(StopTime = 4)"));
    end NoExperiment;
    model Bad
      parameter Real T = 1;
      annotation(experiment(StopTime = T));
    end Bad;
  end Sub;
  annotation(Documentation(info = "no experiment"));
end P;
'''


def test_experiment_annotation_is_read_from_the_class_being_built():
    assert experiment_annotation(PACKAGE, "P.A") == {"StartTime": 0.5, "StopTime": 2.0, "Tolerance": 1e-7, "Interval": 2e-3}
    assert experiment_annotation(PACKAGE, "P.Sub.A") == {"StopTime": 3.0}  # the nested class of the same name
    assert experiment_annotation(PACKAGE, "P.Sub.NoExperiment") is None       # strings do not count
    assert experiment_annotation(PACKAGE, "P") is None
    with pytest.raises(PostprocessError, match="StopTime = T"):
        experiment_annotation(PACKAGE, "P.Sub.Bad")
    with pytest.raises(PostprocessError, match="P.Missing not found"):
        experiment_annotation(PACKAGE, "P.Missing")
    # the library: what SingleContact.mo and the Examples declare
    lib = flatten_library()
    assert experiment_annotation(lib, "SoftGrasp.SingleContact") == {"StartTime": 0.0, "StopTime": 1.0, "Interval": 1e-3}
    assert experiment_annotation(lib, "SoftGrasp.Examples.PressAndSlide")["StopTime"] == 1.2


def test_grasp_body_identifiers_carry_the_source_hash():
    a, b = "package SoftGrasp model GraspBody end GraspBody; end SoftGrasp;", "package SoftGrasp model GraspBody  end GraspBody; end SoftGrasp;"
    assert model_identifier_for("SoftGrasp.GraspBody", a) != model_identifier_for("SoftGrasp.GraspBody", b)
    assert model_identifier_for("SoftGrasp.GraspBody", a).startswith("SoftGrasp_GraspBody_")
    assert model_identifier_for("SoftGrasp.SingleContact", a) == "SoftGrasp_SingleContact"


# ------------------------------------------------------------------------------------------------
# the post-processor on rumoca's output
# ------------------------------------------------------------------------------------------------

def test_postprocess_is_deterministic_and_refuses_unknown_input(rumoca_output, current_fmu, tmp_path):
    text = flatten_library()
    reports, folders = [], []
    for k in ("a", "b"):
        folder = Path(shutil.copytree(rumoca_output, tmp_path / k))
        reports.append(postprocess(folder, **softgrasp_inputs("SoftGrasp.SingleContact", text)))
        folders.append(folder)
    assert reports[0].instantiation_token == reports[1].instantiation_token
    names = sorted(p.relative_to(folders[0]).as_posix() for p in folders[0].rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(folders[1]).as_posix() for p in folders[1].rglob("*") if p.is_file())
    for rel in names:
        assert (folders[0] / rel).read_bytes() == (folders[1] / rel).read_bytes(), rel
    # a folder that is already post-processed is not of rumoca's form: refused, nothing written
    before = (folders[0] / "modelDescription.xml").read_bytes()
    with pytest.raises(PostprocessError, match="already post-processed"):
        postprocess(folders[0], **softgrasp_inputs("SoftGrasp.SingleContact", text))
    assert (folders[0] / "modelDescription.xml").read_bytes() == before
    # so is an FMU built with the post-processor
    with zipfile.ZipFile(current_fmu("SingleContact")) as zf:
        zf.extractall(tmp_path / "committed")
    with pytest.raises(PostprocessError):
        postprocess(tmp_path / "committed", **softgrasp_inputs("SoftGrasp.SingleContact", text))
    with pytest.raises(PostprocessError, match="not a C identifier"):
        postprocess(Path(shutil.copytree(rumoca_output, tmp_path / "c")), model_identifier="not an identifier")


def test_table_entries_reach_the_xml(raw):
    before = md_variables(raw)
    assert "nominal" not in before["pen"] and "DefaultExperiment" not in (raw / "modelDescription.xml").read_text()
    report = postprocess(raw, model_identifier="X_1", default_experiment={"StartTime": 0, "StopTime": 0.35, "Interval": 0.001},
                         variables={"R": VariableInfo(display_unit="um", description="radius", max=0.1),
                                    "pen": VariableInfo(nominal=2e-4), "wn": VariableInfo(nominal=1e-4)},
                         patterns=[(r"E(\d)", VariableInfo(description="modulus {0}"))], keep_locals=lambda n: n == "omega")
    vs = md_variables(raw)
    assert vs["R"]["displayUnit"] == "um" and vs["R"]["description"] == "radius" and vs["R"]["max"] == "0.1"
    assert vs["E1"]["description"] == "Young's modulus of the fingertip (steel-like)"  # patterns only fill gaps
    assert vs["pen"]["nominal"] == "0.0002" and vs["wn"]["nominal"] == "0.0001"
    assert "omega" in vs and "Psi" not in vs and "slipRate" not in vs  # locals: only those asked for
    root = ET.parse(raw / "modelDescription.xml").getroot()
    assert root.find("DefaultExperiment").attrib == {"startTime": "0.0", "stopTime": "0.35", "stepSize": "0.001"}
    assert {el.get("modelIdentifier") for el in root if el.tag in ("ModelExchange", "CoSimulation")} == {"X_1"}
    assert sorted(p.name for p in (raw / "sources").glob("*.c")) == ["X_1.c"]
    c = (raw / "sources" / "X_1.c").read_text()
    assert "nominals[0] = 0.0002;" in c  # the same nominal for the solver
    assert report.variables_after < report.variables_before and report.undescribed_after <= report.undescribed_before


def test_postprocessing_changes_no_numbers(raw, current_fmu, tmp_path):
    """rumoca's output compiled as it is and the post-processed SingleContact of the build give the same
    Co-Simulation trace bit for bit."""
    ident = ET.parse(raw / "modelDescription.xml").getroot().find("CoSimulation").get("modelIdentifier")
    (raw / "build.sh").unlink(missing_ok=True)
    bindir = raw / "binaries" / fmu_build.PLATFORM
    bindir.mkdir(parents=True)
    fmu_build._compile(sorted((raw / "sources").glob("*.c")), ident, bindir / f"{ident}.so", fmu_build.DEFAULT_OPT, raw)
    fmu_build.write_deterministic_zip(raw, tmp_path / "raw.fmu")

    def press_and_slide(t):
        return {"deltaRef": 0.5e-3 * min(t / 0.1, 1.0), "uRef": 2e-3 * max(0.0, min((t - 0.15) / 0.15, 1.0))}

    traces = []
    post = current_fmu("SingleContact")
    assert FMUModel.load(post).description.defaultExperiment is not None  # the post-processed one
    for path in (tmp_path / "raw.fmu", post):
        model = FMUModel.load(path)
        traces.append(simulate_cs(model, {"mu": 0.3}, press_and_slide, 0.35, 1e-3, outputs=model.names("output")))
    assert list(traces[0].columns) == list(traces[1].columns)
    np.testing.assert_array_equal(traces[0].to_numpy(), traces[1].to_numpy())
    assert traces[1]["fn"].max() > 10.0 and traces[1]["slipping"].max() == 1.0  # the run exercises the contact
