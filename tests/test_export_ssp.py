"""`softgrasp export-ssp` on a real `softgrasp run scenarios/cube.yaml` result (the session's cube_run):
the package validates against the SSP 1.0 schemas and reads back with fmpy (structure, the parameter
values of the closing, the planned thresholds), its FMU is the run's and simulates with those values;
bad input is one line naming the file and the field, and nothing is written."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from orchestrator.cli import main
from orchestrator.fmu.build import file_sha256
from orchestrator.fmu.cosim import FMUModel
from orchestrator.fmu.ssp import PLAN_ANNOTATION, PLAN_NS
from orchestrator.model.interface import AXES, FINGERS, fingertip_command, fingertip_start, outputs


@pytest.fixture(scope="module")
def result(cube_run):
    code, res = cube_run
    assert code == 0
    return res, json.loads((res / "summary.json").read_text())


@pytest.fixture(scope="module")
def package(result, tmp_path_factory):
    res, _summary = result
    out = tmp_path_factory.mktemp("ssp") / "cube.ssp"
    assert main(["export-ssp", str(res), "--out", str(out)]) == 0
    return out


def test_the_package_reads_back_with_fmpy(result, package):
    from fmpy.ssp.ssd import Component, read_ssd

    _res, summary = result
    with zipfile.ZipFile(package) as zf:
        names = zf.namelist()
        fmu_name = summary["closing"]["fmu"]["file"]
        assert names == sorted(names) and set(names) == {"SystemStructure.ssd", f"resources/{fmu_name}", "resources/cube.ssv"}
        assert all(info.date_time == (1980, 1, 1, 0, 0, 0) for info in zf.infolist())
    ssd = read_ssd(str(package), validate=True)  # against the SSP 1.0 SystemStructureDescription schema
    assert ssd.name == "cube" and ssd.version == "1.0"
    (comp,) = ssd.system.elements
    assert isinstance(comp, Component) and comp.source == f"resources/{fmu_name}"
    # the component's connectors are the FMU's inputs, outputs and parameters, with the FMU's units
    with zipfile.ZipFile(package) as zf:
        zf.extract(f"resources/{fmu_name}", package.parent)
    model = FMUModel.load(package.parent / "resources" / fmu_name)
    kinds = {c.name: c.kind for c in comp.connectors}
    assert kinds == {n: v.causality for n, v in model.variables.items() if v.causality in ("input", "output", "parameter")}
    assert {fingertip_command(f, ax) for f in range(FINGERS) for ax in AXES} <= {n for n, k in kinds.items() if k == "input"}
    assert set(outputs("fn", "delta", "f")) <= {n for n, k in kinds.items() if k == "output"}
    # the system's inputs feed the component's inputs, its outputs come from the component's
    assert {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections} == (
        {(None, n, comp.name, n) for n, k in kinds.items() if k == "input"}
        | {(comp.name, n, None, n) for n, k in kinds.items() if k == "output"})
    units = {u.name: u for u in ssd.units}
    assert (units["N"].kg, units["N"].m, units["N"].s) == (1, 1, -2) and units["Pa"].m == -1
    # the parameter set: every parameter the closing set, the same numbers, the FMU's units
    (binding,) = comp.parameterBindings
    assert binding.source == "resources/cube.ssv"
    (pset,) = binding.parameterValues
    values = {p.name: float(p.value) for p in pset.parameters}
    assert values == summary["closing"]["parameters_SI"]
    assert {fingertip_start(f, ax) for f in range(FINGERS) for ax in AXES} <= set(values)
    assert {"E", "nu", "mu", "rho", "gamma", "ct"} <= set(values)
    assert all(p.unit == model.variable(p.name).unit for p in pset.parameters)


def test_the_plan_is_an_annotation(result, package):
    _res, summary = result
    with zipfile.ZipFile(package) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
        ssv = etree.fromstring(zf.read("resources/cube.ssv"))
    etree.XMLSchema(file=str(Path(__import__("fmpy").__file__).parent / "ssp" / "schema" /
                             "SystemStructureParameterValues.xsd")).assertValid(ssv)
    ns = {"ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon", "sg": PLAN_NS}
    (plan,) = root.findall(f"{{*}}Annotations/ssc:Annotation[@type='{PLAN_ANNOTATION}']/sg:Plan", ns)
    fingers = plan.findall("sg:Thresholds/sg:Finger", ns)
    assert [float(f.get("value")) for f in fingers] == summary["closing"]["thresholds_N"]
    assert [f.get("output") for f in fingers] == outputs("fn")
    by_hand = {int(f.get("handFinger")): float(f.get("value")) for f in fingers}
    assert [by_hand[k] for k in (1, 2, 3)] == summary["closing"]["thresholds_by_hand_finger_N"]
    assert plan.get("stable") == "true"
    pseudo = summary["closing"]["equilibrium_pseudo_time_s"]  # None on the quasi-static path (no time)
    assert (plan.get("equilibriumTime") is None) if pseudo is None else float(plan.get("equilibriumTime")) == pseudo
    assert plan.get("inputsSha256") == summary["inputs_sha256"]


def test_the_fmu_is_the_runs_and_simulates_with_the_parameter_set(result, package, tmp_path):
    from fmpy import simulate_fmu
    from fmpy.ssp.ssd import read_ssd

    _res, summary = result
    ssd = read_ssd(str(package))
    (comp,) = ssd.system.elements
    with zipfile.ZipFile(package) as zf:
        zf.extract(comp.source, tmp_path)
    fmu = tmp_path / comp.source
    assert file_sha256(fmu) == summary["closing"]["fmu"]["sha256"]
    values = {p.name: float(p.value) for p in comp.parameterBindings[0].parameterValues[0].parameters}
    # fingertips held 1 mm outside their start centres (no contact), the body settles on the table
    held = {fingertip_command(f, ax): values[fingertip_start(f, ax)] for f in range(FINGERS) for ax in AXES}
    res = simulate_fmu(str(fmu), fmi_type="CoSimulation", start_values={**values, **held}, stop_time=0.02,
                       output_interval=1e-3, output=["mass", "c0x", "c1y", "comz", "fn0"])
    assert len(res) == 21 and np.all(np.isfinite(res["comz"]))
    assert res["mass"][-1] == pytest.approx(summary["object"]["mass_kg"], rel=1e-9)  # rho from the set
    assert res["c0x"][-1] == pytest.approx(values[fingertip_start(0, "x")], abs=1e-9)  # the starts from the set
    assert res["fn0"].max() == 0.0


def test_the_export_is_deterministic_and_defaults_into_the_result(result, package, tmp_path):
    res, _summary = result
    copy = tmp_path / "cube"
    shutil.copytree(res, copy)
    assert main(["export-ssp", str(copy)]) == 0
    assert (copy / "cube.ssp").read_bytes() == package.read_bytes()


def _bad(tmp_path, result, edit):
    res, summary = result
    copy = tmp_path / "res"
    shutil.copytree(res, copy)
    data = json.loads(json.dumps(summary))
    edit(data)
    (copy / "summary.json").write_text(json.dumps(data))
    return copy


@pytest.mark.parametrize("edit, expected", [
    (lambda s: s.pop("closing"), "summary.json: closing: no closing in this result"),
    (lambda s: s["closing"]["fmu"].update(sha256="0" * 64), "summary.json: closing.fmu.sha256: no FMU"),
    (lambda s: s["closing"]["parameters_SI"].update(E="soft"), "summary.json: closing.parameters_SI.E: must be a finite number"),
    (lambda s: s["closing"]["parameters_SI"].update(nu=0.7), "summary.json: closing.parameters_SI.nu: must be <= 0.495, got 0.7"),
    (lambda s: s["closing"].pop("thresholds_N"), "summary.json: closing.thresholds_N: missing"),
])
def test_bad_results_are_refused_in_one_line(result, tmp_path, capsys, edit, expected):
    copy = _bad(tmp_path, result, edit)
    assert main(["export-ssp", str(copy)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("softgrasp export-ssp: error: ") and expected in err, err
    assert not (copy / "cube.ssp").exists() and not list(copy.glob(".*tmp*"))


def test_bad_folders_and_outputs_are_refused(result, tmp_path, capsys):
    res, _summary = result
    assert main(["export-ssp", str(tmp_path / "nope")]) == 2
    assert "RESULT_DIR: " in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["export-ssp", str(tmp_path / "empty")]) == 2
    assert "empty/summary.json: not found" in capsys.readouterr().err
    assert main(["export-ssp", str(res), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--out: " in err and "is a folder" in err
    other = tmp_path / "other.fmu"
    shutil.copyfile(Path(__file__).resolve().parent.parent / "fmus" / "SingleContact.fmu", other)
    assert main(["export-ssp", str(res), "--fmu", str(other), "--out", str(tmp_path / "x.ssp")]) == 2
    assert "--fmu: " in capsys.readouterr().err and not (tmp_path / "x.ssp").exists()
