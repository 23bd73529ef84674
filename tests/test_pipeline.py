"""End to end on the bundled cube scenario (one real closing, shared by the assertions), determinism,
and a closing without static equilibrium (best state and traces written, exit code 1)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.cli import main
from orchestrator.pipeline import RESULT_FILES, run_scenario
from orchestrator.scenario import inputs_hash, load_scenario, validate

REPO = Path(__file__).resolve().parent.parent
CUBE = REPO / "scenarios" / "cube.yaml"


@pytest.fixture(scope="module")
def cube_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    code = main(["run", str(CUBE), "--out", str(out), "--quiet"])
    return code, out / "cube"


@pytest.fixture(scope="module")
def summary(cube_run):
    return json.loads((cube_run[1] / "summary.json").read_text())


def test_run_writes_every_result_file(cube_run, summary):
    code, res = cube_run
    assert code == 0
    for name in RESULT_FILES:
        assert (res / name).is_file() and (res / name).stat().st_size > 0, name
    assert sorted(summary["files"]) == sorted(RESULT_FILES)
    assert not [p for p in res.parent.iterdir() if p.name.startswith(".")], "temporary directory left behind"
    # the copy of the scenario runs again as it is
    again = load_scenario(res / "scenario.yaml")
    assert inputs_hash(again) == summary["inputs_sha256"] == inputs_hash(load_scenario(CUBE))


def test_summary_is_consistent(cube_run, summary):
    s = summary
    assert s["status"] == "complete" and s["complete"] is True
    syn = s["synthesis"]
    assert np.array(syn["points_mm"]).shape == (3, 3) and 0 <= syn["Q1"] <= 0.3 and syn["Q2_mm"] >= 0
    assert syn["epsilon"] > 0
    assert len(s["pregrasp"]["q_M"]) == 4 and max(s["pregrasp"]["joint_error_deg"]) < 2.0
    assert sorted(s["pregrasp"]["assignment"]) == [1, 2, 3]
    assert len(s["arm"]["joints_deg"]) == 6 and set(s["arm"]["tcp_base"]) == {"xyz_mm", "zyz_deg"}
    c = s["closing"]
    th = np.array(c["thresholds_N"])
    assert np.all(th > 0)
    assert sorted(c["thresholds_by_hand_finger_N"]) == sorted(c["thresholds_N"])
    assert c["equilibrium"] is True
    assert 0 < c["equilibrium_time_s"] < c["end_time_s"] <= c["t_max_s"] + 2.0
    assert all(0 < t < c["equilibrium_time_s"] for t in c["touch_times_s"])
    assert isinstance(s["stable"], bool) and s["stable"] == c["stable"] and s["reason"]
    # the thresholds hold the object's weight through friction (safety factor 2)
    weight = s["object"]["mass_kg"] * 9.81
    assert c["parameters_SI"]["mu"] * th.sum() >= 2.0 * weight * 0.99
    assert c["fmu"]["file"] == "GraspBodyCube.fmu" and c["fmu"]["reused"] is True and len(c["fmu"]["sha256"]) == 64
    assert {"mesh", "synthesis", "pregrasp", "arm", "fmu", "closing", "total"} <= set(s["timings_s"])
    assert {"softgrasp", "numpy", "fmpy", "pin"} <= set(s["versions"])
    trace = pd.read_parquet(cube_run[1] / "closing_trace.parquet")
    assert set(trace.phase) == {"close", "lift"}
    assert trace.fn0.iloc[-1] >= 0 and len(trace) == len(pd.read_csv(cube_run[1] / "closing_trace.csv"))
    at_eq = trace[trace.time <= c["equilibrium_time_s"] + 1e-12].iloc[-1]
    assert [at_eq[f"fn{f}"] for f in range(3)] == pytest.approx(c["thresholds_N"], rel=1e-9)


def test_same_scenario_twice_gives_identical_thresholds(tmp_path, summary):
    rep = run_scenario(load_scenario(CUBE), tmp_path, write=False)
    assert rep.summary["closing"]["thresholds_N"] == summary["closing"]["thresholds_N"]
    assert rep.summary["closing"]["equilibrium_time_s"] == summary["closing"]["equilibrium_time_s"]


def test_no_equilibrium_reports_best_state_and_traces(tmp_path, capsys):
    text = CUBE.read_text().replace("name: cube", "name: cube-short") + "simulation:\n  end_time: 0.3 s\n"
    path = tmp_path / "short.yaml"
    path.write_text(text)
    code = main(["run", str(path), "--out", str(tmp_path / "results"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1
    assert "simulation.end_time" in err and "no static equilibrium" in err and str(path) in err
    res = tmp_path / "results" / "cube-short"
    s = json.loads((res / "summary.json").read_text())
    assert s["status"] == "no_equilibrium" and s["complete"] is True
    c = s["closing"]
    assert c["equilibrium"] is False and c["equilibrium_time_s"] is None and c["stable"] is False
    assert "no static equilibrium" in c["reason"] and c["residuals"]
    assert (res / "closing_trace.csv").is_file() and (res / "closing.png").is_file()
    trace = pd.read_csv(res / "closing_trace.csv")
    assert trace.time.iloc[-1] == pytest.approx(0.3, abs=2e-3)


def test_stages_are_callable_from_python():
    from orchestrator import pipeline as P

    scn = validate({"name": "api", "object": {"shape": "cube", "dimensions": {"edge": 80}, "nodes": 162}})
    obj = P.prepare_object(scn)
    grasp = P.synthesize_grasp(scn, obj)
    hand = P.plan_hand(scn, obj, grasp)
    arm = P.plan_arm(scn, obj, hand)
    assert hand.ok and arm.trajectory.t[-1] > 0
    assert P.closing_parameters(scn)["E"] == pytest.approx(4.928e6)
