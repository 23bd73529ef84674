"""The paper's Figure 9 as an image sequence: arm approach, hand pregrasp, finger closing on the deforming
object and the lift check (``outputs.animation: true``).

Frames ``animation/frame_NNN.png`` (and ``animation/animation.mp4`` when ffmpeg is on PATH), with
``animation/animation.json`` listing each frame's stage and, for the closing frames, the object's largest
node deformation (node displacement minus the mean displacement: the rigid translation removed). The
approach frames sample the planned arm + hand trajectory (base frame, whole scene); the closing frames
are the settled states of the closing (node positions from its snapshots; the quasi-static path keeps
every solved state, the dynamic path every equilibrium), drawn in the object frame around the grasp
with the deformation exaggerated so that 0.1 mm is visible (the factor is in each title).
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np

#: approach frames sampled from the arm trajectory
APPROACH_FRAMES = 10
#: at most this many closing frames (snapshots are thinned evenly, the first and the last kept)
CLOSING_FRAMES = 16
#: the largest deformation is drawn this long (m) in the closing frames
SHOWN_DEFORMATION = 0.004


def _thin(items: list, n: int) -> list:
    if len(items) <= n:
        return list(items)
    idx = np.unique(np.round(np.linspace(0, len(items) - 1, n)).astype(int))
    return [items[i] for i in idx]


def write_animation(directory: Path, *, obj, grasp, plan, clo, dpi: int = 80) -> list[Path]:
    """Write the frames (and the MP4) under ``directory / 'animation'``; returns the files written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..kinematics import arm, hand
    from ..kinematics.frames import transform_points
    from ..kinematics.trajectory import _equal_axes, _hand_joints

    out = Path(directory) / "animation"
    out.mkdir(parents=True, exist_ok=True)
    frames, info = [], []
    surf = np.asarray(obj.mesh.surface_faces)
    rest = np.asarray(obj.mesh.nodes, float)  # object frame
    obj_base = transform_points(obj.base_T_obj, rest)
    chain = ("base_link", "link2", "link3", "link4", "link5", "link6", "flange", "tcp")

    def save(fig, stage, **extra):
        path = out / f"frame_{len(frames):03d}.png"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        frames.append(path)
        info.append({"frame": path.name, "stage": stage, **extra})

    # -- arm approach and hand pregrasp (the planned trajectory)
    if plan is not None:
        traj = plan.trajectory
        tcp_path = np.array([arm.fk(q).translation for q in traj.q_arm[:: max(1, len(traj.t) // 60)]])
        lo = np.minimum(obj_base.min(0), tcp_path.min(0)) - 0.25
        hi = np.maximum(obj_base.max(0), tcp_path.max(0)) + 0.25
        for i in np.unique(np.round(np.linspace(0, len(traj.t) - 1, APPROACH_FRAMES)).astype(int)):
            fig = plt.figure(figsize=(6.4, 5.4))
            ax = fig.add_subplot(projection="3d")
            ax.plot_trisurf(*obj_base.T, triangles=surf, color="tab:orange", alpha=0.6, lw=0)
            qa, qh = traj.q_arm[i], traj.q_hand[i] if hasattr(traj, "q_hand") else None
            ax.plot(*arm.frame_origins(qa, chain).T, "-o", color="tab:blue", ms=3)
            if qh is not None:
                fp = transform_points(arm.fk(qa, "tcp"), hand.finger_points_tcp(_hand_joints(qh)).reshape(-1, 3))
                for k in range(3):
                    ax.plot(*fp.reshape(3, 4, 3)[k].T, "-", color="tab:green", lw=2)
            ax.plot(*tcp_path.T, ":", color="k", lw=1)
            gx, gy = np.meshgrid([lo[0], hi[0]], [lo[1], hi[1]])
            ax.plot_surface(gx, gy, np.full_like(gx, obj.table_z_base), alpha=0.15, color="tab:brown")
            _equal_axes(ax)
            ax.set_title(f"approach: t = {traj.t[i]:.2f} s (arm and hand trajectory)")
            save(fig, "approach", t_s=float(traj.t[i]))

    # -- finger closing on the deforming object, then the lift check (object frame)
    snaps = _thin(list(clo.result.snapshots), CLOSING_FRAMES) if clo is not None else []
    if snaps:
        shift = np.array([0.0, 0.0, clo.fmu.z_shift])
        deform = [u - u.mean(axis=0) for _, u, _, _ in snaps]
        peak = max(float(np.linalg.norm(d, axis=1).max()) for d in deform)
        scale = max(1.0, SHOWN_DEFORMATION / peak) if peak > 0 else 1.0
        fingers = transform_points(grasp.tcp, hand.finger_points_tcp(grasp.joints).reshape(-1, 3)).reshape(3, 4, 3)
        centre = rest.mean(axis=0)
        half = 0.6 * float(np.ptp(rest, axis=0).max()) + 0.02
        for (step, u, tips, z_table), d in zip(snaps, deform):
            shown = rest + u.mean(axis=0) + scale * d
            mag = np.linalg.norm(d, axis=1)
            fig = plt.figure(figsize=(6.4, 5.4))
            ax = fig.add_subplot(projection="3d")
            tri = ax.plot_trisurf(*shown.T, triangles=surf, cmap="viridis", lw=0.1, edgecolor="0.4", alpha=0.9)
            tri.set_array(mag[surf].mean(axis=1) * 1e3)
            tri.set_clim(0.0, peak * 1e3)
            for k in range(3):
                ax.plot(*fingers[k].T, "-", color="0.3", lw=2)
            tips_obj = np.asarray(tips) - shift
            ax.scatter(*tips_obj.T, s=120, color="tab:red", depthshade=False)
            gx, gy = np.meshgrid(centre[0] + np.array([-half, half]), centre[1] + np.array([-half, half]))
            ax.plot_surface(gx, gy, np.full_like(gx, obj.table_z_obj + z_table), alpha=0.15, color="tab:brown")
            _equal_axes(ax, centre, half)
            fig.colorbar(tri, ax=ax, shrink=0.6, label="deformation [mm]")
            ax.set_title(f"{'lift check' if step == 'lift' else 'closing'} ({step}): deformation x{scale:.0f}, "
                         f"largest {mag.max() * 1e3:.3f} mm", fontsize=9)
            save(fig, "lift" if step == "lift" else "closing", step=step, max_deformation_mm=float(mag.max() * 1e3),
                 exaggeration=scale)
    files = list(frames)
    mp4 = None
    if frames and shutil.which("ffmpeg"):
        mp4 = out / "animation.mp4"
        proc = subprocess.run(["ffmpeg", "-y", "-loglevel", "error", "-framerate", "4", "-i", str(out / "frame_%03d.png"),
                               "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-pix_fmt", "yuv420p", str(mp4)],
                              capture_output=True, text=True)
        if proc.returncode == 0:
            files.append(mp4)
        else:
            mp4 = None
    (out / "animation.json").write_text(json.dumps({"frames": info, "mp4": None if mp4 is None else mp4.name}, indent=2)
                                        + "\n")
    files.append(out / "animation.json")
    return files
