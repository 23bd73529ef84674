"""Issue 15: the fingers close as a BH8-280 does. The breakaway pregrasps of the paper's objects (the
scenarios' own grasps), the motors' closing paths reaching static equilibrium on the three paper objects,
the thresholds as motor counts and strain-gauge torques, and the Figure-9 frames."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from orchestrator.errors import InputError  # noqa: E402
from orchestrator.kinematics import hand  # noqa: E402
from orchestrator.kinematics import torque_switch as ts  # noqa: E402
from orchestrator.kinematics.finger_paths import _FingerMotor, closing_motion, finger_reach  # noqa: E402
from orchestrator.kinematics.frames import transform_points  # noqa: E402
from orchestrator.model.interface import out  # noqa: E402
from orchestrator.run import pipeline as P  # noqa: E402
from orchestrator.run.scenario import load_scenario  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
DEG = math.pi / 180.0
PAPER = ("sphere", "cube", "cylinder")


@pytest.fixture(scope="module")
def planned():
    """Per paper object: (run options, object, synthesis, pregrasp) of the bundled scenario with the default
    clutch (cube.yaml keeps the pregrasp's breakaway state for its execution: README "Hand paths")."""
    out = {}
    for name in PAPER:
        scn = load_scenario(REPO / "scenarios" / f"{name}.yaml")
        scn = scn.model_copy(update={"hand": scn.hand.model_copy(update={"closing_clutch": "torque"})})
        run = P._options(scn)
        obj = P.prepare_object(run)
        syn = P.synthesize_grasp(run, obj)
        out[name] = (run, obj, syn, P.plan_hand(run, obj, syn))
    return out


@pytest.mark.parametrize("name", PAPER)
def test_breakaway_reaches_every_paper_pregrasp_with_the_coupling_respected(planned, name):
    run, obj, syn, g = planned[name]
    assert run.finger_model == "breakaway" and g.details["finger_model"] == "breakaway"
    assert g.ok, g.reason
    assert max(g.joint_error) < 2 * DEG
    assert any(g.details["breakaway"])  # the coupled solution misses 2 deg on these grasps (2.6-4.7 deg)
    for k in range(3):
        drive = g.details["finger_drive"][k]
        assert g.q_m[k] == pytest.approx(drive.counts)
        # the motor from the open hand to the pregrasp counts: 1:3 until the breakaway, inner fixed after
        q = np.linspace(0.0, drive.counts, 2001)
        inner, outer = ts.finger_joints(q, drive.breakaway_counts)
        qb = drive.breakaway_counts if drive.broke_away else np.inf
        before, after = q <= qb, q > qb
        assert np.allclose(outer[before], inner[before] / 3.0, atol=1e-12)
        if g.details["breakaway"][k]:
            assert after.any() and np.allclose(inner[after], g.details["breakaway_inner"][k], atol=1e-12)
            assert np.all(np.diff(outer[after]) > 0)
        else:
            assert not after.any()
        assert (inner[-1], outer[-1]) == pytest.approx((g.joints.inner[k], g.joints.outer[k]), abs=1e-9)
    # the tips the counts give are on their contacts within the pregrasp's tip error
    assert np.linalg.norm(g.tips() - g.targets, axis=1) == pytest.approx(g.tip_error, abs=1e-9)


def _angle_to_normal(m, g):
    """Per hand finger, the angle (deg) between its last closing step (past the contact) and the inward
    contact normal."""
    d = m.positions[-1] - m.positions[-2]
    cos = np.einsum("kj,kj->k", d / np.linalg.norm(d, axis=1, keepdims=True), -g.normals)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def test_closing_paths_turn_the_motors_through_the_torque_switch(planned):
    run, obj, syn, g = planned["cube"]
    t = np.linspace(0.0, 1.0, 101)
    broke = g.details["breakaway"]
    assert any(broke) and not all(broke)
    # clutch "pregrasp": the fingers keep the pregrasp's breakaway state
    m = closing_motion(g, t, depth=0.001, start_gap=0.002, clutch="pregrasp")
    assert m.breakaway == tuple(broke) and all(m.driven) and m.miss == pytest.approx(g.tip_error, abs=1e-9)
    along = np.einsum("tkj,kj->tk", m.positions - g.tips(), g.normals)
    assert along[0] == pytest.approx([0.002] * 3, abs=1e-7) and along[-1] == pytest.approx([-0.001] * 3, abs=1e-7)
    for k in range(3):
        qk = g.details["finger_drive"][k]
        if m.breakaway[k]:  # the inner joint held, the outer alone at the distal ratio
            closing = m.counts[:, k] > qk.breakaway_counts
            assert np.allclose(m.inner[closing, k], qk.inner)
            assert np.allclose(np.diff(m.outer[closing, k]), np.diff(m.counts[closing, k]) * ts.RATE_AFTER_BREAKAWAY)
        else:
            assert np.allclose(np.diff(m.outer[:, k]) * 3, np.diff(m.inner[:, k]))
        assert m.counts[0, k] < qk.counts < m.counts[-1, k]  # opened before the pregrasp counts, closed past them
    fd = np.gradient(m.positions, t, axis=0)
    for k in range(3):  # analytic velocities, away from the kink where a broken-away finger re-engages
        qb = g.details["finger_drive"][k].breakaway_counts
        smooth = np.ones(len(t), bool) if qb is None else np.abs(m.counts[:, k] - qb) > 3 * np.diff(m.counts[:, k]).max()
        smooth[:2] = smooth[-2:] = False
        assert np.max(np.abs(fd[smooth, k] - m.velocities[smooth, k])) < 1e-5 * np.abs(m.velocities[:, k]).max()
    pregrasp_angle = _angle_to_normal(m, g)
    # the oblique paths: fingers 1 and 2 close in planes that miss the object's centre, and a broken-away
    # finger's outer joint alone moves its tip 45-80 deg off the normal
    assert pregrasp_angle.max() > 20 and np.all(pregrasp_angle[list(broke)] > 40)

    # clutch "torque" (default): nothing slips the clutch in free motion, so every finger closes 1:3 from the
    # open hand; a finger whose pregrasp relies on a breakaway misses its contact by the coupled joint error
    m = closing_motion(g, t, depth=0.001, start_gap=0.002)
    assert m.breakaway == (False, False, False) and all(m.driven)
    assert np.allclose(np.diff(m.outer, axis=0) * 3, np.diff(m.inner, axis=0))
    assert np.allclose(m.outer, m.inner / 3.0)  # engaged from the open hand: outer = inner / 3 all along
    fd = np.gradient(m.positions, t, axis=0)
    assert np.max(np.abs(fd[1:-1] - m.velocities[1:-1])) < 1e-5 * np.abs(m.velocities).max()
    # the tips pass the contacts' tangent planes (the broken-away fingers' references: 4-6 mm off their
    # contacts) and the others their pregrasp tips, as before
    ref = np.where(np.array(broke)[:, None], g.targets, g.tips())
    along = np.einsum("tkj,kj->tk", m.positions - ref, g.normals)
    assert along[0] == pytest.approx([0.002] * 3, abs=1e-7) and along[-1] == pytest.approx([-0.001] * 3, abs=1e-7)
    miss = np.array(m.miss)
    assert np.all(miss[list(broke)] > 1e-3) and np.all(miss[[not b for b in broke]] == pytest.approx(
        np.array(g.tip_error)[[not b for b in broke]], abs=1e-9))
    # the tip centre at the reference: on the tangent plane, the miss away from the target, on the 1:3 curve
    for k in np.flatnonzero(broke):
        motor = _FingerMotor(k, g)
        inner, outer = ts.finger_joints(motor.q0)
        joints = hand.coupling.HandJoints(g.joints.spread, tuple(inner if i == k else 0.0 for i in range(3)),
                                          tuple(outer if i == k else 0.0 for i in range(3)))
        tip = transform_points(g.tcp, hand.tips_tcp(joints))[k]
        assert (tip - g.targets[k]) @ g.normals[k] == pytest.approx(0.0, abs=1e-9)
        assert np.linalg.norm(tip - g.targets[k]) == pytest.approx(miss[k], abs=1e-9)
    torque_angle = _angle_to_normal(m, g)
    assert np.all(torque_angle[list(broke)] < pregrasp_angle[list(broke)] - 10)
    with pytest.raises(InputError, match="clutch"):
        closing_motion(g, t, depth=0.001, clutch="slipping")


@pytest.mark.parametrize("clutch", ["pregrasp", "torque"])
def test_finger_reach_is_where_the_motor_stalls_or_the_tip_turns_away(planned, clutch):
    """finger_reach against a brute-force scan of the tip's advance along the contact normal over the counts,
    with the tips from the hand's forward kinematics (hand.tips_tcp)."""
    run, obj, syn, g = planned["cube"]
    reach = finger_reach(g, clutch)
    broke = g.details["breakaway"]
    for k in range(3):
        motor = _FingerMotor(k, g, clutch)
        q = np.linspace(motor.q0, ts.COUNTS_MAX, 40001)
        qb = motor.drive.breakaway_counts if motor.broke_away else None
        inner, outer = ts.finger_joints(q, qb)
        tips = []
        for i, o in zip(inner, outer):
            j = hand.coupling.HandJoints(g.joints.spread, tuple(i if x == k else 0.0 for x in range(3)),
                                         tuple(o if x == k else 0.0 for x in range(3)))
            tips.append(hand.tips_tcp(j)[k])
        along = (np.array(tips) - motor.p0) @ -(g.tcp.rotation.T @ g.normals[k])
        assert reach[k] == pytest.approx(along.max(), abs=2e-7)
        i = int(np.argmax(along))
        if clutch == "pregrasp" and broke[k]:
            # the outer joint alone: 1-10 mm, then its tip turns away from the object (or the outer joint stops)
            assert reach[k] < 0.015 and (0 < i < len(q) - 1 or outer[i] > ts.OUTER_MAX - 1e-3)
        else:
            assert reach[k] > 0.02
    # the closing paths end where each finger's own reach does (not the least of the three)
    depth = np.minimum(0.02, reach - 1e-6)
    m = closing_motion(g, np.linspace(0.0, 1.0, 51), depth, start_gap=0.002, clutch=clutch)
    ref = np.array([_FingerMotor(k, g, clutch).p0 for k in range(3)])
    along = np.einsum("kj,kj->k", np.array([g.tcp.actInv(p) for p in m.positions[-1]]) - ref,
                      -(g.tcp.rotation.T @ g.normals.T).T)
    assert along == pytest.approx(depth, abs=1e-7)


def _track(arc_pen):
    """A FingerPaths of three oblique hand paths: finger f's tip moves along (1, 0, 0) tilted so that each
    metre of arc gains arc_pen[f] m along its inward normal (-z), 10 mm of penetration, then its path ends."""
    from orchestrator.grasp.liftable import GraspContacts
    from orchestrator.sim.closing import FingerPaths

    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    wp = np.zeros((101, 3, 3))
    for f, r in enumerate(arc_pen):
        length = 0.01 / r
        wp[:, f, 0] = np.linspace(0.0, length, 101) * math.sqrt(1 - r * r)
        wp[:, f, 2] = 0.05 - np.linspace(0.0, length, 101) * r
    return FingerPaths(GraspContacts(np.zeros((3, 3)), normals), np.zeros(3), 0.01, 0.002, wp,
                       counts=np.tile(np.linspace(0, 1000, 101)[:, None], (1, 3)))


def test_finger_paths_advance_by_penetration_and_stall_at_their_ends():
    from orchestrator.grasp.liftable import GraspContacts
    from orchestrator.sim.closing import FingerPaths, at_max_depth
    from orchestrator.sim.options import ClosingOptions

    track = _track([1.0, 0.5, 0.2])            # 0, 60 and 78 deg off the normal
    assert track.kind == "hand" and track.length == pytest.approx([0.01, 0.02, 0.05])
    s = np.zeros(3)
    s1 = track.advance(s, 1e-3)                # the same penetration for every finger: the arc it takes
    assert track.penetration(s1) == pytest.approx([1e-3] * 3) and s1 == pytest.approx([1e-3, 2e-3, 5e-3])
    end = track.advance(s1, 0.1)               # past every path's end: each stops on its end
    assert end == pytest.approx(track.length) and np.all(track.at_end(end))
    assert track.advance(end, 1e-3) == pytest.approx(end)      # a stalled finger stays
    assert track.centres(end) == pytest.approx(track.centres(track.length * (1 + 1e-3)))
    o = ClosingOptions(max_depth=0.02)
    assert at_max_depth(track, end, s, o)      # all three stalled
    part = np.array([track.length[0], 0.004, 0.01])
    assert not at_max_depth(track, part, s, o)  # one stalled, the others close on
    straight = FingerPaths(GraspContacts(np.zeros((3, 3)), np.tile([0.0, 0.0, 1.0], (3, 1))), np.zeros(3), 0.01, 0.002)
    assert straight.penetration(part) == pytest.approx(part) and not straight.at_end(part).any()
    assert at_max_depth(straight, np.array([0.0, 0.0, 0.02]), np.zeros(3), o)


def test_the_approach_slows_down_along_the_contact_normal_not_the_arc():
    """The dynamic approach and its emulation on the quasi-static path: over the last slow_zone before the
    expected touch along the normal, whatever the path's obliquity; the first hold is then the filter's lag
    at touch_speed past the touch on every finger (an oblique finger on the arc rule crawled 4x longer)."""
    from orchestrator.sim.closing import _Closing
    from orchestrator.sim.options import ClosingOptions
    from orchestrator.sim.quasistatic import _filter_overshoot

    o = ClosingOptions()
    track = _track([1.0, 0.5, 0.25])
    st = _Closing()
    speeds = []
    for _ in range(400):
        before = st.s.copy()
        st.approach(np.zeros(3), 0.0, o, track)
        speeds.append((track.penetration(before), (st.s - before) / o.step))
    for pen, v in speeds:
        slow = pen >= o.approach_gap - o.slow_zone
        assert v == pytest.approx(np.where(slow, o.touch_speed, o.approach_speed))
    s_touch = np.array([0.002, 0.004, 0.008])  # the tips touch 2 mm along the normal: arcs 2, 4, 8 mm
    seen = _filter_overshoot(s_touch, o, 50.0, track)
    lag = 2 * o.touch_speed / (2 * math.pi * 50.0)
    assert np.all(seen > s_touch) and np.all(seen - s_touch < 1.5 * lag)
    straight = _filter_overshoot(s_touch[:1].repeat(3), o, 50.0)
    assert seen[0] == pytest.approx(straight[0])


def test_body_candidates_are_checked_against_the_hand_paths():
    """uncovered_facets names the facets a path brings a fingertip near that the body's candidates (from the
    straight paths) miss; body_spec with the hand paths adds them (no build here)."""
    from orchestrator.geometry.meshing import mesh_primitive
    from orchestrator.grasp.liftable import liftable_grasp
    from orchestrator.sim.body import (BodyFMU, body_spec, facets_near, on_table, point_triangle_distance,
                                       straight_paths, uncovered_facets)

    mesh = mesh_primitive("cube", {"edge": 0.08}, target_nodes=100)
    contacts = liftable_grasp(mesh)
    R, gap, depth = 0.01, 0.002, 0.004
    spec, shift = body_spec(mesh, contacts, R=R, gap=gap, max_depth=depth)
    fmu = BodyFMU(Path("unused.fmu"), "", False, spec.model_name, shift, 0.0, 0.0, spec.contact_facets, 0.0, 0.0)
    along = straight_paths(contacts, R, gap, depth)  # object frame, as the candidates were chosen
    assert all(m == () for m in uncovered_facets(fmu, mesh, along, R))
    # slide finger 1's tip 30 mm across its face (80 mm): facets beyond the candidates' 6 mm margin
    n = contacts.normals[0]
    side = np.cross(n, [0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    slide = contacts.points[0] + (R - 1e-4) * n + np.outer(np.linspace(0.0, 0.03, 61), side)
    missing = uncovered_facets(fmu, mesh, [slide, along[1], along[2]], R)
    assert missing[0] and missing[1] == () and missing[2] == ()
    # brute force: the facets within R + 1 mm of the slide, less the candidates
    nodes, _ = on_table(np.asarray(mesh.nodes))
    brute = {t for t, face in enumerate(np.asarray(mesh.surface_faces))
             if min(point_triangle_distance(q + [0, 0, shift], nodes[face]) for q in slide) <= R + 1e-3}
    assert set(missing[0]) == brute - set(spec.contact_facets[0])
    wider, _ = body_spec(mesh, contacts, R=R, gap=gap, max_depth=depth, paths=[slide, along[1], along[2]])
    assert set(spec.contact_facets[0]) < set(wider.contact_facets[0]) and set(missing[0]) <= set(wider.contact_facets[0])
    assert wider.contact_facets[1] == spec.contact_facets[1]
    assert facets_near(nodes, np.asarray(mesh.surface_faces), slide + [0, 0, shift], R + 1e-3) == brute


@pytest.mark.parametrize("name", PAPER)
def test_hand_paths_reach_equilibrium_on_the_paper_objects(planned, name):
    """The default hand paths (clutch "torque") reach a static equilibrium that holds the weight in the lift
    check on the three paper objects, on the quasi-static path itself (no fallback), with the fingertips
    where the motors' counts put them and no clutch slipping at the thresholds. Before (clutch "pregrasp"),
    the cylinder's broken-away finger 1 slid 79 deg off its normal and the lift found no equilibrium."""
    run, obj, syn, g = planned[name]
    clo = P.run_closing(run, obj, syn, g)
    r = clo.result
    assert run.paths == "hand" and r.path == "hand" and run.closing_clutch == "torque"
    assert r.method == "quasistatic", r.fallback_reason
    assert r.equilibrium and r.stable, r.reason
    assert r.residuals["node_force_rel"] < 1e-5 and not r.residuals["at_max_depth"]
    assert np.all(r.thresholds > 0)
    assert "rebuilt_for_hand_paths" not in r.stats  # the committed body's candidates cover the hand paths
    # the motors advanced from the touch to the thresholds, by increments of counts
    assert np.all(r.threshold_counts > r.touch_counts)
    close = r.trace[r.trace.step.isin(["touch", "close"])]
    counts = close[[f"counts{f}" for f in range(3)]].to_numpy()
    assert len(close) == r.increments and np.all(np.diff(counts, axis=0) > 0)
    # the fingertips the FMU saw are where the motors' counts put them
    motors = {f: _FingerMotor(k, g, run.closing_clutch) for k, f in enumerate(g.assignment)}
    shift = np.array([0.0, 0.0, clo.fmu.z_shift])
    for f in range(3):
        tip, _ = motors[f].tip(np.array(r.threshold_counts[f]))
        tip_obj = transform_points(g.tcp, tip.reshape(1, 3))[0]
        c = np.array([close.iloc[-1][out("c", f, ax)] for ax in "xyz"])
        assert np.linalg.norm(c - shift - tip_obj) < 2e-6
    # the clutch stays engaged: the clutch torque at the thresholds is far below the breakaway torque
    loads = ts.threshold_loads(g, np.array([[close.iloc[-1][out("f", f, ax)] for ax in "xyz"] for f in g.assignment]),
                               tips=np.array([[close.iloc[-1][out("c", f, ax)] for ax in "xyz"] for f in g.assignment]) - shift,
                               normals=np.array([[close.iloc[-1][out("n", f, ax)] for ax in "xyz"] for f in g.assignment]))
    assert all(not ld.slips and abs(ld.clutch_torque) < 0.5 * ts.BREAKAWAY_TORQUE for ld in loads)
    check_hand_touches(clo, obj, run)


def check_hand_touches(clo, obj, run):
    """The contacts the thresholds belong to are where the hand paths meet the surface: on it, each the
    surface point nearest the tip centre at the path's first touch (brute force over every facet), the
    normal from it to that centre. The execution stage drives the fingers along the same hand paths."""
    from orchestrator.sim import execution
    from orchestrator.sim.body import first_touch, point_triangle_distance

    R = run.fingertip_radius
    t = clo.touched
    assert t is not None
    tri = np.asarray(obj.mesh.nodes)[np.asarray(obj.mesh.surface_faces)]
    for f in range(3):
        i = first_touch(obj.mesh, clo.paths.positions[:, f], R)
        q = clo.paths.positions[i, f]
        brute = min(point_triangle_distance(q, x) for x in tri)
        assert abs(np.linalg.norm(q - t.points[f]) - brute) < 1e-12          # the nearest surface point
        assert R - 1e-4 < brute <= R                                         # at the first touch
        assert np.allclose(t.normals[f], (q - t.points[f]) / brute, atol=1e-12)
        assert t.normals[f] @ clo.contacts.normals[f] > 0.8                   # the same side of the object
    if run.execution is None:  # the sphere and cylinder scenarios have no execution section; the cube's has
        return
    seen = {}
    real = execution.stage.run_execution
    try:
        execution.stage.run_execution = lambda fmu, contacts, *a, **k: seen.update(contacts=contacts, paths=k["paths"])
        P.run_execution_stage(run, clo)
    finally:
        execution.stage.run_execution = real
    assert seen["contacts"] is clo.contacts and seen["paths"] is clo.paths  # the fingers follow the closing's paths


def test_threshold_torques_are_the_virtual_work_about_the_inner_joint(sphere_scenario_run):
    s = sphere_scenario_run.summary
    g = sphere_scenario_run.stages["pregrasp"]
    clo = sphere_scenario_run.stages["closing"]
    rows = s["closing"]["thresholds_hand"]
    assert [r["hand_finger"] for r in rows] == [1, 2, 3]
    tr = clo.result.trace[clo.result.trace.phase == "close"].iloc[-1]
    shift = np.array([0.0, 0.0, clo.fmu.z_shift])
    R = g.tcp.rotation
    for k, row in enumerate(rows):
        f = row["fmu_finger"]
        assert row["threshold_N"] == pytest.approx(s["closing"]["thresholds_N"][f])
        assert row["counts"] == pytest.approx(float(clo.result.threshold_counts[f]))
        assert row["counts_from"] == "motor path" and 0 < row["counts"] < 17500
        force = R.T @ np.array([tr[out("f", f, ax)] for ax in "xyz"])
        centre = g.tcp.actInv(np.array([tr[out("c", f, ax)] for ax in "xyz"]) - shift)
        point = centre - g.tip_radius * (R.T @ np.array([tr[out("n", f, ax)] for ax in "xyz"]))
        # finite differences: turn the distal link (with the contact point on it) about the inner axis
        j = ts.drive_for_joints(row["inner_deg"] * DEG, row["outer_deg"] * DEG)
        joints = hand.coupling.HandJoints(g.joints.spread, tuple(j.inner if i == k else 0.0 for i in range(3)),
                                          tuple(j.outer if i == k else 0.0 for i in range(3)))
        w, knuckle, _ = ts.finger_axes(k, joints)
        h = 1e-6

        def turned(a):
            v = point - knuckle
            return knuckle + v * math.cos(a) + np.cross(w, v) * math.sin(a) + w * np.dot(w, v) * (1 - math.cos(a))

        tau_fd = float(force @ (turned(h) - turned(-h)) / (2 * h))
        assert row["tau_inner_Nm"] == pytest.approx(tau_fd, rel=1e-5, abs=1e-9)
        assert row["tau_inner_Nm"] > 0 and not row["clutch_slips"]  # 0.2 N is far below the 0.5 N m breakaway
        assert row["lever_inner_mm"] == pytest.approx(abs(row["tau_inner_Nm"]) / row["force_norm_N"] * 1e3)
    assert s["pregrasp"]["breakaway"] == list(g.details["breakaway"]) and any(s["pregrasp"]["breakaway"])
    # the closing says how its hand paths ran: the clutch, how far each goes and how far its reference is from
    # the planned tip centre (the sphere's broken-away finger 3 touches about 4 mm off; no clutch slips)
    c = s["closing"]
    assert c["hand_path_clutch"] == "torque" and c["hand_path_depth_mm"] == pytest.approx([20.0] * 3)
    broken = [f for k, f in enumerate(g.assignment) if g.details["breakaway"][k]]
    assert all(c["hand_path_miss_mm"][f] > 1.0 for f in broken)
    assert all(c["hand_path_miss_mm"][f] < 1.0 for f in range(3) if f not in broken)
    assert not any("clutch" in w for w in s["warnings"])


def test_animation_frames_show_the_object_deforming(sphere_scenario_run):
    out = sphere_scenario_run.out_dir / "animation"
    meta = json.loads((out / "animation.json").read_text())
    stages = [f["stage"] for f in meta["frames"]]
    assert stages[0] == "approach" and "closing" in stages and stages[-1] == "lift"
    assert stages.index("closing") > stages.index("approach")
    import matplotlib.image as mpimg
    for f in meta["frames"]:
        img = mpimg.imread(out / f["frame"])
        assert img.shape[0] > 100 and img.std() > 0.01
    closing = [f for f in meta["frames"] if f["stage"] == "closing"]
    # the object deforms as the fingers close: the largest node deformation grows from the touch on
    assert closing[-1]["max_deformation_mm"] > 0.005
    assert closing[-1]["max_deformation_mm"] > 2 * closing[0]["max_deformation_mm"]
    snaps = sphere_scenario_run.stages["closing"].result.snapshots
    last = [u for step, u, _, _ in snaps if step == "close"][-1]
    assert np.linalg.norm(last - last.mean(axis=0), axis=1).max() * 1e3 == pytest.approx(closing[-1]["max_deformation_mm"])
    assert (out / "frame_000.png").exists() and ("animation/frame_000.png" in sphere_scenario_run.summary["files"])


def test_finger_model_and_paths_in_the_scenario(tmp_path):
    scn = load_scenario(REPO / "scenarios" / "cube.yaml")
    assert scn.hand.finger_model == "breakaway" and scn.simulation.paths == "hand" and scn.outputs.animation is False
    assert scn.hand.closing_clutch == "pregrasp"  # the cube keeps the pregrasp's breakaway state (its comment)
    cyl = load_scenario(REPO / "scenarios" / "cylinder.yaml")
    assert cyl.simulation.paths == "hand" and cyl.hand.closing_clutch == "torque"  # the default
    text = (REPO / "scenarios" / "sphere.yaml").read_text()
    (tmp_path / "old.yaml").write_text(text + "hand: {coupled: false}\n")
    assert load_scenario(tmp_path / "old.yaml").hand.finger_model == "independent"
    (tmp_path / "clutch.yaml").write_text(text + "hand: {closing_clutch: slipping}\n")
    with pytest.raises(InputError, match=r"clutch\.yaml.*hand\.closing_clutch"):
        load_scenario(tmp_path / "clutch.yaml")
    (tmp_path / "bad.yaml").write_text(text + "hand: {coupled: true, finger_model: breakaway}\n")
    with pytest.raises(InputError, match=r"bad\.yaml.*hand.*contradicts"):
        load_scenario(tmp_path / "bad.yaml")
