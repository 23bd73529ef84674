"""Bundled scenarios whose grasp-body FMUs are committed in ``fmus/`` besides the paper objects' (built by
``softgrasp build-fmus --paper-bodies``).

A body FMU is found by the content hash of its generated Modelica (``sim.body.body_fmu``), so a committed
one serves every run whose mesh and contacts generate the same text: these scenarios then run without a
build (minutes of codegen and gcc, up to 9 GB), and so do the tests that run them. A change of the mesh,
the synthesis or the generator changes the text; the run then builds into the cache as before and
``build-fmus --check`` names the stale file.
"""

from __future__ import annotations

from pathlib import Path

from ..paths import FMU_DIR, SCENARIOS_DIR

#: committed FMU name -> bundled scenario (its single grasp, or with ``synthesis.rank_by: closing`` the
#: shared body of its candidates)
SCENARIO_BODIES = {"GraspBodyPeanut": "peanut.yaml", "GraspBodyCylinderRanked": "cylinder_ranked.yaml",
                   "GraspBodyNoisySphere": "noisy_sphere.yaml", "GraspBodyStarPrism": "star_prism.yaml"}


def scenario_body_inputs(name: str):
    """What the run of the bundled scenario ``SCENARIO_BODIES[name]`` generates its body from: (run options,
    mesh, contacts: one GraspContacts, or the ranking candidates' list)."""
    from ..grasp.liftable import GraspContacts
    from .pipeline import _options, prepare_object, synthesize_grasp
    from .ranking import prepare_candidates
    from .scenario import load_scenario

    run = _options(load_scenario(SCENARIOS_DIR / SCENARIO_BODIES[name]))
    obj = prepare_object(run)
    if run.synthesis.rank_by == "closing":
        cands, _skipped = prepare_candidates(run, obj, run.synthesis.candidates)
        return run, obj.mesh, [c.contacts for c in cands]
    syn = synthesize_grasp(run, obj)
    return run, obj.mesh, GraspContacts(syn.points, syn.normals)


def build_scenario_body(name: str, out_dir: Path = FMU_DIR):
    """Build the body FMU of the bundled scenario ``SCENARIO_BODIES[name]`` as its run takes it into
    ``out_dir/<name>.fmu`` -> BodyFMU (``cached``: a valid build of the same text was in the cache)."""
    from ..sim.body import body_fmu

    run, mesh, contacts = scenario_body_inputs(name)
    return body_fmu(mesh, contacts, R=run.fingertip_radius, options=run.closing, law=run.law,
                    out=Path(out_dir) / f"{name}.fmu")
