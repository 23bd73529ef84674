"""End to end on the bundled cube scenario (one real closing, on the default quasi-static path, and its
emulated execution, shared by the assertions), determinism, a closing without static equilibrium (the
dynamic path within a short pseudo-time: best state and traces written, exit code 1), and an execution
that fails with an error (closing results kept, reported, exit code 1)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from orchestrator.cli import main
from orchestrator.run.pipeline import EXECUTION_FILES, RESULT_FILES, run_scenario
from orchestrator.run.resolve import resolve
from orchestrator.run.inputs import inputs_hash
from orchestrator.run.scenario import load_scenario, validate

REPO = Path(__file__).resolve().parent.parent
CUBE = REPO / "scenarios" / "cube.yaml"


# cube_run (tests/conftest.py): `softgrasp run scenarios/cube.yaml` once per session -> (exit code, result folder)


@pytest.fixture(scope="module")
def summary(cube_run):
    return json.loads((cube_run[1] / "summary.json").read_text())


def test_run_writes_every_result_file(cube_run, summary):
    code, res = cube_run
    assert code == 0
    for name in RESULT_FILES + EXECUTION_FILES:
        assert (res / name).is_file() and (res / name).stat().st_size > 0, name
    assert sorted(summary["files"]) == sorted(RESULT_FILES + EXECUTION_FILES)  # cube.yaml has no robustness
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
    # the default path: quasi-static, no time (the dynamic path's pseudo-times are None), increments and
    # the physical closing duration at the hand's finger speed instead; each finger touched, then advanced
    assert c["method"] == c["method_requested"] == "quasistatic" and c["fallback_reason"] is None
    assert c["equilibrium_pseudo_time_s"] is None and c["end_pseudo_time_s"] is None
    assert c["touch_pseudo_times_s"] == [None, None, None]
    assert c["increments"] >= 1
    assert all(0 < t < a for t, a in zip(c["touch_distances_mm"], c["finger_advance_mm"]))
    assert c["closing_duration_s"] == pytest.approx(max(c["finger_advance_mm"]) / c["finger_speed_mm_s"])
    assert isinstance(s["stable"], bool) and s["stable"] == c["stable"] and s["reason"]
    # the thresholds hold the object's weight through friction (safety factor 2)
    weight = s["object"]["mass_kg"] * 9.81
    assert c["parameters_SI"]["mu"] * th.sum() >= 2.0 * weight * 0.99
    assert c["fmu"]["file"] == "GraspBodyCube.fmu" and c["fmu"]["reused"] is True and len(c["fmu"]["sha256"]) == 64
    assert {"mesh", "synthesis", "pregrasp", "arm", "fmu", "closing", "execution", "total"} <= set(s["timings_s"])
    assert {"softgrasp", "numpy", "fmpy", "pin"} <= set(s["versions"])
    trace = pd.read_parquet(cube_run[1] / "closing_trace.parquet")
    assert set(trace.phase) == {"close", "lift"}
    assert trace.fn0.iloc[-1] >= 0 and len(trace) == len(pd.read_csv(cube_run[1] / "closing_trace.csv"))
    assert "time" not in trace and list(trace.increment) == list(range(len(trace)))  # numbered, not timed
    at_eq = trace[trace.phase == "close"].iloc[-1]  # the threshold state
    assert [at_eq[f"fn{f}"] for f in range(3)] == pytest.approx(c["thresholds_N"], rel=1e-9)


def test_execution_of_the_plan_settles_and_carries(cube_run, summary):
    """cube.yaml's execution section: the closing's thresholds executed against the body FMU settle
    within 5 % and the object is carried without slip beyond the tolerance (numbers from the trace)."""
    s, res = summary, cube_run[1]
    e = s["execution"]
    assert e["status"] == "done" and e["success"] is True, e["reason"]
    scn = load_scenario(CUBE)
    assert scn.execution is not None and not scn.execution.robustness.enabled
    th = np.array(s["closing"]["thresholds_N"]) * scn.execution.thresholds_scale
    np.testing.assert_allclose(e["references_N"], th, rtol=1e-12)
    crit = e["criteria"]
    assert crit["settle_band_rel"] == pytest.approx(0.05) and crit["slip_tol_mm"] == pytest.approx(2.0)
    assert e["controller"]["meets_minimums"] is True
    assert e["controller"]["gain_margin_db"] >= scn.execution.controller.min_gain_margin
    assert e["controller"]["phase_margin_deg"] >= scn.execution.controller.min_phase_margin
    assert e["controller"]["rate_hz"] == pytest.approx(200.0)
    assert e["plant_SI"]["mu"] == pytest.approx(0.5) and e["plant_factors"] == {"E": 1.0, "mu": 1.0, "rho": 1.0}
    tr = pd.read_parquet(res / "execution_trace.parquet")
    assert set(tr.phase) >= {"approach", "force", "carry", "release"}
    # the true forces over the settle window at the end of force control, within 5 % of the thresholds
    force = tr[tr.phase == "force"]
    last = force[force.time > force.time.iloc[-1] - scn.execution.success.settle_window + 1e-9]
    for f in range(3):
        assert np.all(np.abs(last[f"fn{f}"] / th[f] - 1) < 0.05), f
        assert abs(e["settle_error_rel"][f]) < 0.05
        assert last[f"ref{f}"].iloc[-1] == pytest.approx(th[f])
        assert np.all(np.abs(last[f"meas{f}"] - last[f"fn{f}"]) < 0.05 * th[f])  # the sensor sees the force
    # carried: lifted and moved across, the object followed the fingertips
    carry = tr[tr.phase == "carry"]
    assert carry.pathz.max() > 0 and carry.pathx.max() > 0
    tips = sum(carry[[f"c{f}x", f"c{f}y", f"c{f}z"]].to_numpy() for f in range(3)) / 3
    rel = carry[["comx", "comy", "comz"]].to_numpy() - tips  # the object's COM relative to the fingertips
    moved = np.linalg.norm(rel - rel[0], axis=1).max() * 1e3  # over the carry and the set-down
    assert e["object_slip_max_mm"] <= moved + 1e-9 < crit["drop_tol_mm"]
    assert e["object_slip_max_mm"] < crit["drop_tol_mm"] and not e["dropped"]
    assert max(e["finger_slip_mm"]) < crit["slip_tol_mm"]
    assert max(e["carry_force_dev_rel"]) < crit["carry_band_rel"]
    assert e["robustness"] is None and e["threshold_margin"] is None
    assert s["timings_s"]["execution"] == e["timings_s"]["execution"] > 0
    rep = json.loads((res / "execution_report.json").read_text())
    assert rep["summary"]["success"] is True and rep["controller"]["meets_minimums"] is True
    assert rep["controller"]["thresholds_N"] == pytest.approx(e["references_N"])


@pytest.fixture(scope="module")
def closing_only(tmp_path_factory):
    """cube.yaml without its execution section, run again (not written): a second real closing."""
    scn = load_scenario(CUBE).model_copy(update={"execution": None})
    return scn, run_scenario(scn, tmp_path_factory.mktemp("again"), write=False)


def test_same_scenario_twice_gives_identical_thresholds(closing_only, summary):
    _scn, rep = closing_only
    assert "execution" not in rep.summary and "execution" not in rep.summary["timings_s"]
    assert rep.summary["closing"]["thresholds_N"] == summary["closing"]["thresholds_N"]
    for key in ("method", "increments", "finger_advance_mm", "closing_duration_s"):
        assert rep.summary["closing"][key] == summary["closing"][key], key


def test_an_execution_error_is_reported_and_the_closing_results_kept(closing_only, tmp_path, capsys, monkeypatch):
    """The execution stage raising (here: a broken plant FMU, simulated) after a real closing: exit code 1,
    one line naming the scenario and the execution, summary status execution_error with the reason,
    the closing's files written, and a batch would run it again."""
    from orchestrator.run import pipeline as P
    from orchestrator.run.batch import is_complete

    _scn, rep = closing_only
    monkeypatch.setattr(P, "run_closing", lambda *a, **k: rep.stages["closing"])  # the closing already run

    def broken(*a, **k):
        raise RuntimeError("plant FMU step failed at t = 0.42 s")

    monkeypatch.setattr(P, "run_execution_stage", broken)
    code = main(["run", str(CUBE), "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert len(err.splitlines()) == 1 and str(CUBE) in err and "execution" in err and "plant FMU step failed" in err
    res = tmp_path / "cube"
    s = json.loads((res / "summary.json").read_text())
    assert s["status"] == "execution_error" and s["complete"] is True
    assert s["execution"]["status"] == "error" and s["execution"]["success"] is False
    assert "RuntimeError: plant FMU step failed" in s["execution"]["reason"]
    assert s["closing"]["thresholds_N"] == rep.summary["closing"]["thresholds_N"]
    assert sorted(s["files"]) == sorted(RESULT_FILES)
    assert all((res / f).is_file() for f in RESULT_FILES)
    assert "execution" in s["timings_s"]
    assert is_complete(res, s["inputs_sha256"]) is None  # rerun by softgrasp batch


def test_no_equilibrium_reports_best_state_and_traces(tmp_path, capsys):
    """The dynamic path within 0.3 s of pseudo-time (the quasi-static path has no time limit)."""
    text = (CUBE.read_text().replace("name: cube", "name: cube-short")
            + "simulation:\n  method: dynamic\n  end_time: 0.3 s\n")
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
    assert c["equilibrium"] is False and c["equilibrium_pseudo_time_s"] is None and c["stable"] is False
    assert c["method"] == c["method_requested"] == "dynamic" and c["fallback_reason"] is None
    assert c["closing_duration_s"] is None and c["end_pseudo_time_s"] == pytest.approx(0.3, abs=2e-3)
    assert "no static equilibrium" in c["reason"] and c["residuals"]
    assert (res / "closing_trace.csv").is_file() and (res / "closing.png").is_file()
    # cube.yaml's execution section: not run without thresholds, and the summary says so
    assert s["execution"]["status"] == "skipped" and "no static equilibrium" in s["execution"]["reason"]
    assert not (res / "execution_trace.csv").exists()
    trace = pd.read_csv(res / "closing_trace.csv")
    assert trace.time.iloc[-1] == pytest.approx(0.3, abs=2e-3)


def test_stages_are_callable_from_python():
    from orchestrator.run import pipeline as P

    scn = validate({"name": "api", "object": {"shape": "cube", "dimensions": {"edge": 80}, "nodes": 162}})
    obj = P.prepare_object(scn)
    grasp = P.synthesize_grasp(scn, obj)
    hand = P.plan_hand(scn, obj, grasp)
    arm = P.plan_arm(scn, obj, hand)
    assert hand.ok and arm.trajectory.t[-1] > 0
    assert resolve(scn).body_parameters["E"] == pytest.approx(4.928e6)


def test_without_the_compiler_a_new_body_stops_before_the_other_stages(tmp_path, capsys, monkeypatch):
    """The runtime install has no Modelica compiler: a scenario whose body FMU is neither committed nor
    cached stops right after the synthesis, in one line saying how to install the compiler, with nothing
    written; the bundled cube (its committed FMU) passes the same check."""
    from orchestrator.fmu import build as fmu_build
    from orchestrator.run import pipeline as P

    monkeypatch.setattr(fmu_build, "compiler_problem", lambda: "the Modelica compiler rumoca 0.9.20 is not installed: "
                        + fmu_build.INSTALL_HINT)
    monkeypatch.setenv("SOFTGRASP_CACHE", str(tmp_path / "empty-cache"))

    def no_further(*_a, **_k):
        raise AssertionError("a stage after the synthesis ran")

    monkeypatch.setattr(P, "plan_hand", no_further)
    path = tmp_path / "coarse.yaml"
    path.write_text(CUBE.read_text().replace("name: cube", "name: cube-coarse").replace("nodes: 162", "nodes: 120"))
    code = main(["run", str(path), "--out", str(tmp_path / "results"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith(f"softgrasp run: error: {path}: the grasp body") and "pip install -e '.[build]'" in err
    assert not (tmp_path / "results").exists() and not (tmp_path / "empty-cache" / "fmus").exists()
    # the committed cube needs no build: the check passes without the compiler
    run = resolve(load_scenario(CUBE))
    obj = P.prepare_object(run)
    P.check_body_fmu(run, obj, P.synthesize_grasp(run, obj))
