"""The outputs of an identification: the summary lines, the fit plot and the material file
(``material.yaml``: the chosen law by :func:`orchestrator.model.material.law_document`, read by a
scenario's ``material.file``)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..model.material import law_document
from .fit import IdentificationResult, LawFit, _finite, _fmt

_UNIT = {"E": " Pa"}


def parameter_lines(f: LawFit) -> list[str]:
    """One line per parameter of a law fit: estimate, SE, 95 % interval (or how it was set)."""
    lines = []
    for name, v in f.estimates.items():
        unit = _UNIT.get(name, "")
        if name in f.structural:
            how = "exponent, held" if name in f.fixed or f.space.searched == 0 else "exponent, chosen by AIC"
            lines.append(f"  {name:6s} = {int(v)} ({how})")
        elif name in f.se:
            lo, hi = f.ci95[name]
            flag = "" if f.identifiable.get(name, True) else "  (not identifiable)"
            lines.append(f"  {name:6s} = {v:.6g}{unit} +- {_fmt(f.se[name])} (SE), 95 % CI [{lo:.6g}, {hi:.6g}]{flag}")
        else:
            lines.append(f"  {name:6s} = {v:.6g}{unit} (held)")
    return lines


def summary_lines(res: IdentificationResult) -> list[str]:
    """Human-readable report lines: the AIC table, the chosen law's parameters, fit quality per file."""
    lines = []
    if len(res.fits) > 1:
        lines.append("law comparison (lowest AIC chosen):")
        for row in res.aic_table():
            lines.append(f"  {row['law']:22s} k={row['k']}  AIC {row['aic']:10.1f}  dAIC {row['delta_aic']:8.1f}  "
                         f"R^2 {row['r2']:.5f}  NRMSE {row['nrmse'] * 100:.3g} %")
    f = res.fit
    lines.append(f"chosen law: {f.label} ({res.platens} platens)")
    lines += parameter_lines(f)
    lines.append(f"  nu: {res.nu_source}")
    if len(f.free) > 1:
        c = f.correlation
        worst = max(((abs(c[i, j]), f.free[i], f.free[j]) for i in range(len(f.free)) for j in range(i + 1, len(f.free))),
                    default=None)
        if worst is not None and math.isfinite(worst[0]):
            lines.append(f"  largest correlation |r({worst[1]}, {worst[2]})| = {worst[0]:.3f}; "
                         f"Jacobian condition number {f.condition_number:.3g}")
    lines.append(f"scale and start of E: E0 = {res.E0:.6g} Pa (from strains <= {res.E0_strain * 100:.3g} %)")
    lines.append(f"overall: RMSE {f.rmse:.4g} Pa, NRMSE {f.nrmse * 100:.3g} %, R^2 {f.r2:.6f} over "
                 f"{sum(t.n for t in res.tests)} points ({len(res.tests)} test{'s' if len(res.tests) > 1 else ''})"
                 + (f"; lateral strain RMSE {f.lateral_rmse:.3g}, R^2 {f.lateral_r2:.4f}" if f.lateral_rmse is not None else ""))
    if len(res.tests) > 1:
        for t in f.per_test:
            lines.append(f"  {Path(t['file']).name}: R^2 {t['r2']:.5f}, NRMSE {t['nrmse'] * 100:.3g} %, "
                         f"{t['n_points']} points to {t['max_strain'] * 100:.3g} %")
    lines.append(f"{res.evaluations} model evaluations, {res.wall_seconds:.1f} s in all")
    return lines


def plot_fit(res: IdentificationResult, path: str | Path) -> Path:
    """PNG: measured vs fitted stress-strain curves (the chosen law solid, the others dashed), the
    residuals of the chosen law, and the lateral strain when measured."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    has_lat = any(t.lateral is not None for t in res.tests)
    fig, axes = plt.subplots(1, 3 if has_lat else 2, figsize=(13.5 if has_lat else 10, 4.2))
    ax, axr = axes[0], axes[1]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    others = [f for f in res.fits.values() if f.name != res.best]
    for i, t in enumerate(res.tests):
        c = colors[i % len(colors)]
        s = np.linspace(0.0, float(np.max(t.strain)), 200)
        ax.plot(t.strain * 100, t.stress / 1e3, ".", ms=2.5, color=c, alpha=0.6, label=f"{t.name}")
        ax.plot(s * 100, res.model_stress(t, s) / 1e3, "-", lw=1.4, color=c)
        for f in others:
            ax.plot(s * 100, res.model_stress(t, s, law=f.law) / 1e3, "--", lw=0.8, color=c, alpha=0.6)
        axr.plot(t.strain * 100, (res.model_stress(t) - t.stress) / 1e3, ".", ms=2.5, color=c)
        if has_lat and t.lateral is not None:
            axes[2].plot(t.strain * 100, t.lateral * 100, ".", ms=2.5, color=c, alpha=0.6, label=t.name)
            axes[2].plot(s * 100, res.model_lateral(t, s) * 100, "-", lw=1.4, color=c)
    ax.plot([], [], "k-", label=f"{res.fit.label} (chosen)")
    if others:
        ax.plot([], [], "k--", lw=0.8, label=", ".join(f.label for f in others))
    est = res.fit.estimates
    ax.set(xlabel="nominal strain [%]", ylabel="nominal stress [kPa]",
           title=f"{res.fit.label}: E = {est['E'] / 1e3:.4g} kPa, nu = {est['nu']:.3g}")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    axr.axhline(0, color="k", lw=0.8)
    axr.set(xlabel="nominal strain [%]", ylabel="model - measured [kPa]",
            title=f"RMSE {res.fit.rmse / 1e3:.3g} kPa, NRMSE {res.fit.nrmse * 100:.2g} %, R² {res.fit.r2:.4f}")
    axr.grid(alpha=0.3)
    if has_lat:
        axes[2].set(xlabel="nominal strain [%]", ylabel="lateral strain [%]", title="lateral strain (nu fitted)"
                    if "nu" in res.fit.free else "lateral strain (nu held)")
        axes[2].legend(fontsize=7)
        axes[2].grid(alpha=0.3)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def material_document(res: IdentificationResult, name: str = "material") -> dict:
    """The material mapping scenario files read: ``name``, the chosen law's entries
    (:func:`law_document`: law, E_Pa, nu, shape parameters) and the provenance."""
    from datetime import datetime, timezone

    f = res.fit
    prov = {
        "method": "softgrasp identify: least squares of the nominal stress-strain loading curves by the law family "
                  "(neo_hookean, yeoh, hyperfoam), chosen by AIC; " + res.to_dict()["model"],
        "created_utc": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "files": [t.source for t in res.tests],
        "specimens": sorted({t.specimen.describe() for t in res.tests}),
        "platens": res.platens,
        "laws_compared": {row["name"]: {"label": row["law"], "aic": row["aic"], "delta_aic": row["delta_aic"],
                                        "r2": row["r2"]} for row in res.aic_table()},
        "fitted": list(f.free),
        "held": {k: v for k, v in f.fixed.items()},
        "estimates": {k: {"estimate": float(v), "se": _finite(f.se[k]), "ci95": [_finite(a) for a in f.ci95[k]]}
                      for k, v in f.estimates.items() if k in f.se},
        "nu": res.nu_source,
        "small_strain_modulus_E0_Pa": res.E0,
        "max_strain": max(float(np.max(t.strain)) for t in res.tests),
        "rmse_Pa": f.rmse, "nrmse": f.nrmse, "r2": f.r2, "n_points": sum(t.n for t in res.tests),
        "warnings": res.warnings,
    }
    return {"name": name, **law_document(res.law), "provenance": prov}


def write_material(res: IdentificationResult, path: str | Path, name: str = "material") -> Path:
    import yaml

    path = Path(path)
    doc = material_document(res, name)
    text = ("# softgrasp material identified from compression tests (softgrasp identify).\n"
            "# law, E_Pa, nu and the law's shape parameters drive the grasp bodies and the contact law;\n"
            "# a scenario reads them with  material: {file: material.yaml}\n")
    path.write_text(text + yaml.safe_dump(_plain(doc), sort_keys=False, width=100))
    return path


def _plain(obj):
    """numpy scalars and tuples to plain YAML types."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    return obj
