"""The result folder of a run: ``summary.json``, the scenario as run, traces and plots, written
atomically (:func:`orchestrator.files.atomic_directory`)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from ..model.interface import out
from .resolve import RunOptions
from .scenario import Scenario


def _plot_closing(path: Path, clo, grasp) -> None:
    """Finger forces and the object's motion along the closing and the lift check: against pseudo-time
    (dynamic path) or the number of the static equilibrium (quasi-static path, which has no time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..sim.closing import equilibrium_position, trace_axis

    r = clo.result
    tr = r.trace
    x, xlabel = trace_axis(tr)
    marker = None if "time" in tr else "."
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
    finger_of = {f: k for k, f in enumerate(grasp.assignment)}
    for f in range(3):
        ax1.plot(x, tr[out("fn", f)], marker=marker, label=f"contact {f + 1} (hand finger {finger_of[f] + 1})")
    at = equilibrium_position(r)
    if at is not None:
        ax1.axvline(at, c="k", ls="--", lw=1, label="static equilibrium (thresholds)")
    ax1.set_xlabel(xlabel); ax1.set_ylabel("normal force (N)"); ax1.grid(alpha=0.3)
    path_name = r.method + (" (fallback)" if r.fallback_reason else "")
    ax1.set_title(f"Closing, {path_name} path: finger forces (Figure 13)"); ax1.legend(fontsize=8)
    for ax_name in "xyz":
        if f"com{ax_name}" in tr:
            col = tr[f"com{ax_name}"]
            ax2.plot(x, (col - col.iloc[0]) * 1e3, marker=marker, label=f"COM {ax_name} - start")
    lo = ax2.get_ylim()[0]
    for f in range(3):  # slipping (dynamic) or sliding (quasi-static return mapping) states as ticks under the curves
        flag = f"slipping{f}" if "time" in tr else f"sliding{f}"
        if flag in tr:
            x_slip = x[tr[flag] > 0.5]
            ax2.plot(x_slip, np.full(len(x_slip), lo - 0.05 * (f + 1)), "|", ms=4, label=f"contact {f + 1} slipping")
    lift = x[tr.phase == "lift"] if "phase" in tr else []
    if len(lift):
        ax2.axvspan(lift.iloc[0], lift.iloc[-1], color="tab:orange", alpha=0.15, label="lift check (table lowered)")
    ax2.set_ylabel("mm")
    ax2.set_xlabel(xlabel); ax2.grid(alpha=0.3); ax2.legend(fontsize=8)
    ax2.set_title("Object motion; lift check: " + ("stable" if r.stable else "NOT stable"))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------------- write

def _scenario_copy(scn: Scenario, tmp: Path) -> dict:
    """The validated scenario with every default written out; referenced files copied next to it."""
    doc = scn.model_dump(mode="json", exclude={"sweep"})
    if scn.object.mesh is not None:
        src = scn.resolve(scn.object.mesh)
        shutil.copy2(src, tmp / src.name)
        doc["object"]["mesh"] = src.name
    if scn.material.file is not None:
        src = scn.resolve(scn.material.file)
        shutil.copy2(src, tmp / ("material-" + src.name))
        doc["material"]["file"] = "material-" + src.name
    return doc


def write_results(run: RunOptions, summary, obj, syn, grasp, plan, clo, out_dir: Path, *, exe=None, ranking=None) -> Path:
    """Write everything into a temporary sibling directory, then rename it to ``out_dir``."""
    import yaml

    from ..fmu.cosim import write_trace
    from ..files import atomic_directory

    out_dir = Path(out_dir)
    with atomic_directory(out_dir, field="name", source=run.source, command="run") as tmp:
        files = ["summary.json", "scenario.yaml"]
        doc = _scenario_copy(run.scenario, tmp)
        (tmp / "scenario.yaml").write_text(f"# scenario as run by softgrasp ({summary['created_utc']}), every default "
                                           f"written out\n" + yaml.safe_dump(doc, sort_keys=False))
        if run.plots:
            from ..grasp.plot import plot_grasp

            plot_grasp(tmp / "synthesis.png", obj.points, syn.synthesis, obj.label)
            files.append("synthesis.png")
        if plan is not None:
            from ..kinematics import trajectory

            trajectory.write_csv(plan.trajectory, tmp / "trajectory.csv")
            files.append("trajectory.csv")
            if run.plots:
                trajectory.plot_png(plan.trajectory, obj.base_T_obj, obj.points, tmp / "pregrasp.png",
                                    table_z=obj.table_z_base)
                files.append("pregrasp.png")
        if clo is not None:
            fmts = run.formats
            tr = clo.result.trace
            if "csv" in fmts:
                written = write_trace(tr, tmp, "closing_trace", parquet="parquet" in fmts)
            else:
                tr.to_parquet(tmp / "closing_trace.parquet", index=False)
                written = [tmp / "closing_trace.parquet"]
            files += [p.name for p in written]
            if run.plots:
                _plot_closing(tmp / "closing.png", clo, grasp)
                files.append("closing.png")
        if ranking is not None:
            from .ranking import write_ranking

            files += write_ranking(tmp, ranking, obj, obj.label, plots=run.plots)
        if clo is not None and run.animation:
            from .animation import write_animation

            files += [str(f.relative_to(tmp)) for f in write_animation(tmp, obj=obj, grasp=grasp, plan=plan, clo=clo)]
        if exe is not None:
            fmts = run.formats
            try:
                written = exe.write(tmp, csv="csv" in fmts, parquet="parquet" in fmts, plots=run.plots)
            except Exception as exc:  # the closing's results are kept; the summary says what failed
                written = []
                summary["execution"].update(status="error", write_error=f"{type(exc).__name__}: {exc}")
                summary["status"] = "execution_error"
            files += [p.name for p in written]
        summary["files"] = sorted(files)
        summary["complete"] = True
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return out_dir
