"""The execution stage of a scenario in one call (:func:`run_execution`): design, execute,
optionally the robustness table and the threshold-margin search, and the outputs."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ...grasp.liftable import GraspContacts
from ..body import BodyFMU
from ..options import CarryPath, DesignSpec, DriveModel, ExecutionOptions, SensorModel
from .design import PLANNING_DEFAULTS, ControllerDesign, design_controller
from .emulator import ExecutionResult, execute
from .report import _json_default, write_execution_outputs, write_robustness
from .robustness import PERTURBATIONS, WORST_CASES, outcome_row, perturbed, robustness, threshold_margin


@dataclass
class ExecutionRun:
    """What :func:`run_execution` did: the execution against the plant, its controller, optionally the
    robustness table and the threshold-margin search, and the wall time of each part (s)."""

    result: ExecutionResult
    design: ControllerDesign
    plant_factors: dict
    scale: float
    options: ExecutionOptions = ExecutionOptions()
    robustness: pd.DataFrame | None = None
    margin: float | None = None
    margin_scales: tuple | None = None
    margin_cases: dict | None = None
    margin_table: pd.DataFrame | None = None
    timings: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """JSON-able numbers of the run (the scenario summary's ``execution`` section)."""
        r, c, n = self.result, self.result.checks, self.design.nominal
        out = {
            "status": "done", "success": bool(r.success), "reason": r.reason,
            "thresholds_scale": self.scale, "references_N": c["thresholds_N"],
            "plant_factors": self.plant_factors, "plant_SI": {k: r.plant[k] for k in ("E", "mu", "rho") if k in r.plant},
            "settled": c["settled"], "settle_error_rel": c["settle_error_rel"], "settle_time_s": c["settle_time_s"],
            "carry_force_dev_rel": c["carry_force_dev_rel"], "object_slip_max_mm": c["object_slip_max_mm"],
            "finger_slip_mm": c["finger_slip_mm"], "dropped": c["dropped"],
            "criteria": {"settle_band_rel": self.options.settle_band, "carry_band_rel": self.options.carry_band,
                         "slip_tol_mm": self.options.slip_tol * 1e3, "drop_tol_mm": self.options.drop_tol * 1e3},
            "controller": {"rate_hz": self.design.rate, "kp_m_per_N": self.design.kp.tolist(), "ki_m_per_Ns": self.design.ki.tolist(),
                           "gain_margin_db": n["gain_margin_db"], "phase_margin_deg": n["phase_margin_deg"],
                           "crossover_hz": n["crossover_hz"], "bandwidth_hz": n.get("bandwidth_hz"),
                           "settling_time_s": n.get("settling_time_s"), "overshoot_pct": n.get("overshoot_pct"),
                           "meets_minimums": self.design.ok(),
                           "minimums": {"gain_margin_db": self.design.spec.min_gain_margin,
                                        "phase_margin_deg": self.design.spec.min_phase_margin}},
            "path": c["path"],
            "robustness": None, "threshold_margin": None,
        }
        if self.robustness is not None:
            t = self.robustness
            out["robustness"] = {"cases": int(len(t)), "passed": int(t.success.sum()),
                                 "failed": [str(x) for x in t.case[~t.success]],
                                 "rows": json.loads(t.to_json(orient="records"))}
        if self.margin_scales:
            out["threshold_margin"] = {"smallest_scale": self.margin, "scales_tried": sorted(self.margin_scales),
                                       "cases": list(self.margin_cases or WORST_CASES),
                                       "meaning": "smallest scale of the closing's thresholds (from scales_tried) at which "
                                                  "every case succeeds; null: none of them"}
        out["timings_s"] = dict(self.timings)
        return out

    def write(self, directory: Path, *, parquet: bool = True, csv: bool = True, plots: bool = True) -> list[Path]:
        """Traces, controller report, plots, robustness table and margin runs into ``directory``."""
        directory = Path(directory)
        files = write_execution_outputs(self.result, directory, parquet=parquet, csv=csv, plots=plots)
        if self.robustness is not None:
            files += write_robustness(self.robustness, directory)
        if self.margin_table is not None:
            self.margin_table.to_csv(directory / "threshold_margin.csv", index=False)
            files.append(directory / "threshold_margin.csv")
        return files


def run_execution(fmu: BodyFMU, contacts: GraspContacts, thresholds, planning: dict | None, directory: Path | None = None, *,
                  plant_factors: dict | None = None, scale: float = 1.0, robustness_cases: bool | dict = False,
                  margin_scales=None, margin_cases: dict | None = None, drive: DriveModel = DriveModel(),
                  sensor: SensorModel = SensorModel(), spec: DesignSpec = DesignSpec(), path: CarryPath = CarryPath(),
                  options: ExecutionOptions = ExecutionOptions(), paths=None, progress=None) -> ExecutionRun:
    """Everything of an ``execution`` stage in one call (the scenario pipeline's): design the controller
    for the thresholds x ``scale`` on the planning model, execute against the plant (planning material x
    ``plant_factors``, keys E, mu, rho), optionally the robustness table (``True``: E, mu, mass +-20 %;
    or a dict of cases as :data:`PERTURBATIONS`) and the threshold-margin search over
    ``margin_scales`` (cases ``margin_cases``, default :data:`WORST_CASES`). Writes the outputs into
    ``directory`` when given. ``paths``: the closing's fingertip paths (None: straight; HandPaths: the
    fingers follow the motors' paths, :func:`~orchestrator.sim.execution.emulator.execute`).
    ``progress(stage)`` is called before each part."""
    import time

    say = progress or (lambda stage: None)
    planning = {**PLANNING_DEFAULTS, **(planning or {})}
    factors = {k: float(v) for k, v in (plant_factors or {}).items() if float(v) != 1.0}
    base = np.asarray(thresholds, float)
    th = base * scale
    timings = {}
    t0 = time.perf_counter()
    design = design_controller(th, planning, drive, sensor, spec)
    kw = dict(drive=drive, sensor=sensor, spec=spec, path=path, options=options, paths=paths)
    res = execute(fmu, contacts, th, planning, perturbed(planning, factors), design=design, **kw)
    timings["execution"] = round(time.perf_counter() - t0, 3)
    run = ExecutionRun(res, design, {"E": 1.0, "mu": 1.0, "rho": 1.0, **factors}, float(scale), options, timings=timings)
    if robustness_cases:
        say("robustness")
        t0 = time.perf_counter()
        cases = dict(PERTURBATIONS if robustness_cases is True else robustness_cases)
        reuse = not factors and cases.get("nominal", None) == {}
        if reuse:  # the nominal plant is the execution just run (same plan, controller and seed)
            cases.pop("nominal")
        table, _ = robustness(fmu, contacts, base, planning, cases=cases, scale=scale, design=design, **kw)
        if reuse:
            table = pd.concat([pd.DataFrame([outcome_row("nominal", res, scale=float(scale))]), table], ignore_index=True)
        run.robustness = table
        timings["robustness"] = round(time.perf_counter() - t0, 3)
    if margin_scales:
        say("threshold margin")
        t0 = time.perf_counter()
        run.margin_cases = dict(margin_cases or WORST_CASES)
        run.margin_scales = tuple(float(x) for x in margin_scales)
        run.margin, run.margin_table = threshold_margin(fmu, contacts, base, planning, scales=run.margin_scales,
                                                        cases=run.margin_cases, **kw)
        timings["threshold_margin"] = round(time.perf_counter() - t0, 3)
    if directory is not None:
        files = run.write(directory)
        (Path(directory) / "execution_summary.json").write_text(
            json.dumps({**run.summary(), "files": [f.name for f in files]}, indent=2, default=_json_default))
    return run
