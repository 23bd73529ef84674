"""Reliability (issue 12): no command deletes or poisons data, interrupts stop everything, and every
bad input gets one line (exit 2, nothing written).

Each numbered item of the issue has a regression test here, written as the issue states the case;
plus a property test of the output paths of every command, a two-process build of one new body FMU,
and the batch interrupt tests (SIGINT, kill -9 of the parent).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import zipfile
from pathlib import Path

import pytest

from orchestrator import cli

REPO = Path(__file__).resolve().parent.parent
PY = sys.executable
COMPRESSION = REPO / "scenarios" / "compression"


# ------------------------------------------------------------------------------------------ helpers

def run_cli(argv, capsys, cwd: Path | None = None) -> tuple[int, list[str], str]:
    """``softgrasp ARGV`` in this process (from ``cwd``): (exit code, stderr lines, stdout)."""
    import warnings

    old = Path.cwd()
    shown = warnings.showwarning
    capsys.readouterr()
    try:
        if cwd is not None:
            os.chdir(cwd)
        code = cli.main([str(a) for a in argv])
    finally:
        os.chdir(old)
        warnings.showwarning = shown
    out, err = capsys.readouterr()
    return code, [ln for ln in err.splitlines() if ln.strip()], out


def assert_one_line_error(code, err, *needles):
    assert code == 2, (code, err)
    errors = [ln for ln in err if not ln.startswith("softgrasp: warning")]
    assert len(errors) == 1, err
    assert "Traceback" not in errors[0]
    for n in needles:
        assert n in errors[0], (n, errors[0])


def tree_state(root: Path, exclude: tuple[Path, ...] = ()) -> dict:
    """Every file and folder under ``root`` (not under ``exclude``): path -> content hash or 'dir'."""
    state = {}
    excl = [Path(os.path.realpath(e)) for e in exclude]
    for dirpath, dirnames, filenames in os.walk(root):
        d = Path(dirpath)
        if any(d == e or e in d.parents for e in excl):
            dirnames[:] = []
            continue
        state[str(d.relative_to(root))] = "dir"
        for f in filenames:
            p = d / f
            if any(p == e or e in p.parents for e in excl):
                continue
            try:
                state[str(p.relative_to(root))] = hashlib.sha256(p.read_bytes()).hexdigest()
            except OSError:
                state[str(p.relative_to(root))] = "unreadable"
    return state


@pytest.fixture()
def scratch_folder(tmp_path):
    """A user's folder with earlier results and a repository in it (what a bad name must not touch)."""
    (tmp_path / "results" / "old").mkdir(parents=True)
    (tmp_path / "results" / "old" / "summary.json").write_text("{}\n")
    (tmp_path / ".git").mkdir()
    (tmp_path / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (tmp_path / "notes.txt").write_text("keep me\n")
    return tmp_path


CONTACT_FAST = ["--depth-mm", "0.2", "--slide-mm", "0.5", "--dt", "0.01"]


# ---------------------------------------------------------------------- 1. names and output paths

@pytest.mark.parametrize("name", ["..", "", "../../x", "/tmp/x", "a/b", ".", ".hidden"])
def test_contact_bad_names_touch_nothing(scratch_folder, capsys, name):
    before = tree_state(scratch_folder.parent)
    code, err, _ = run_cli(["contact", "--name", name, *CONTACT_FAST], capsys, cwd=scratch_folder)
    assert_one_line_error(code, err, "--name")
    assert tree_state(scratch_folder.parent) == before


def test_contact_replaces_its_own_result_and_refuses_a_foreign_folder(scratch_folder, capsys):
    code, err, _ = run_cli(["contact", "--name", "press", *CONTACT_FAST], capsys, cwd=scratch_folder)
    assert code == 0, err
    out = scratch_folder / "results" / "press"
    first = json.loads((out / "summary.json").read_text())
    code, err, _ = run_cli(["contact", "--name", "press", "--depth-mm", "0.3", "--slide-mm", "0.5", "--dt", "0.01"],
                           capsys, cwd=scratch_folder)
    assert code == 0, err
    second = json.loads((out / "summary.json").read_text())
    assert second["profile"]["depth_mm"] == pytest.approx(0.3) != first["profile"]["depth_mm"]
    assert not [p for p in (scratch_folder / "results").iterdir() if p.name.startswith(".")]  # no temporaries left
    # "old" has a summary.json but was not written by softgrasp: it is refused and left alone
    before = tree_state(scratch_folder)
    code, err, _ = run_cli(["contact", "--name", "old", *CONTACT_FAST], capsys, cwd=scratch_folder)
    assert_one_line_error(code, err, "not a softgrasp result")
    assert tree_state(scratch_folder) == before


def test_output_dir_refuses_cwd_home_and_foreign_folders(scratch_folder):
    from orchestrator.errors import InputError
    from orchestrator.files import check_output_dir

    old = Path.cwd()
    os.chdir(scratch_folder)
    try:
        for bad in (".", "..", str(Path.home()), "/", "results"):
            with pytest.raises(InputError):
                check_output_dir(bad, field="--out")
        assert check_output_dir("results/new", field="--out") == scratch_folder / "results" / "new"
    finally:
        os.chdir(old)


def test_atomic_directory_keeps_the_old_result_on_failure(tmp_path):
    from orchestrator.files import MARKER, atomic_directory

    out = tmp_path / "res"
    with atomic_directory(out) as tmp:
        (tmp / "a.txt").write_text("first")
    assert (out / MARKER).is_file()
    with pytest.raises(RuntimeError):
        with atomic_directory(out) as tmp:
            (tmp / "a.txt").write_text("second, half-written")
            raise RuntimeError("disk full, say")
    assert (out / "a.txt").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_stale_temporaries_of_dead_processes_are_cleaned(tmp_path):
    from orchestrator.files import atomic_directory

    dead = subprocess.run([PY, "-c", "import os; print(os.getpid())"], capture_output=True, text=True).stdout.strip()
    stale = tmp_path / f".res.tmp-{dead}-abc123"
    stale.mkdir()
    (stale / "junk").write_text("x")
    foreign = tmp_path / ".res.tmp-notapid"
    foreign.mkdir()
    with atomic_directory(tmp_path / "res"):
        pass
    assert not stale.exists() and foreign.exists()


def test_result_folders_follow_the_umask(tmp_path):
    from orchestrator.files import atomic_directory

    old = os.umask(0o022)
    try:
        with atomic_directory(tmp_path / "res"):
            pass
    finally:
        os.umask(old)
    assert (tmp_path / "res").stat().st_mode & 0o777 == 0o755


# ------------------------------------------------------------------------- 2. the FMU build cache

TINY = textwrap.dedent("""\
    package SoftGrasp
      model Tiny "x' = -x/tau"
        parameter Real tau(unit = "s", min = 0) = 0.5;
        Real x(start = 1, fixed = true);
        output Real y;
      equation
        der(x) = -x/tau;
        y = x;
      end Tiny;
    end SoftGrasp;
    """)


@pytest.mark.slow
def test_poisoned_cache_entry_is_rebuilt(tmp_path):
    from orchestrator.fmu.build import build_fmu, valid_fmu_file

    cache = tmp_path / "cache"
    first = build_fmu(TINY, "SoftGrasp.Tiny", tmp_path / "a.fmu", cache_dir=cache)
    assert not first.cached
    entry = next(cache.glob("*/Tiny.fmu"))
    data = entry.read_bytes()
    entry.write_bytes(b"\0\0\0\0" + data[4:])  # the poisoning seen in the issue
    second = build_fmu(TINY, "SoftGrasp.Tiny", tmp_path / "b.fmu", cache_dir=cache)
    assert not second.cached, "a corrupt cache entry was reused"
    assert valid_fmu_file(entry) and valid_fmu_file(tmp_path / "b.fmu")
    third = build_fmu(TINY, "SoftGrasp.Tiny", tmp_path / "c.fmu", cache_dir=cache)
    assert third.cached and (tmp_path / "c.fmu").read_bytes() == (tmp_path / "b.fmu").read_bytes()


@pytest.mark.slow
def test_two_processes_build_the_same_new_body(tmp_path):
    """Two runs of a new (small) body at once: both succeed, the cache holds one valid FMU, and only
    one of them built it (the other waited on the lock and reused it)."""
    script = textwrap.dedent(f"""
        import json, sys
        from pathlib import Path
        from orchestrator.grasp.liftable import liftable_grasp
        from orchestrator.sim.body import body_fmu
        from orchestrator.geometry.meshing import mesh_primitive
        mesh = mesh_primitive("cube", {{"edge": 0.04}}, target_nodes=40)
        contacts = liftable_grasp(mesh)
        b = body_fmu(mesh, contacts, R=0.01, cache_dir=Path(sys.argv[1]))
        print(json.dumps({{"cached": b.cached, "path": str(b.path)}}))
    """)
    cache = tmp_path / "cache"
    procs = [subprocess.Popen([PY, "-c", script, str(cache)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    results = []
    for p in procs:
        out, err = p.communicate(timeout=900)
        assert p.returncode == 0, err[-2000:]
        results.append(json.loads(out.strip().splitlines()[-1]))
    from orchestrator.fmu.build import valid_fmu_file

    entries = list(cache.glob("*/*.fmu"))
    assert len(entries) == 1 and valid_fmu_file(entries[0])
    assert sorted(r["cached"] for r in results) == [False, True]
    for r in results:
        assert valid_fmu_file(Path(r["path"]))
    assert not list(cache.rglob(".*.tmp-*"))


# ------------------------------------------------------------------------------ 3. batch interrupts

BATCH_SCENARIO = textwrap.dedent("""\
    name: interrupt
    object: {shape: cube, dimensions: {edge: 80 mm}, nodes: 120}
    stop_after: arm
    sweep:
      material.mu: [0.40, 0.45, 0.50, 0.55]
    """)


def _children(pid: int) -> set[int]:
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(pid)
    return alive


def _start_batch(tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    (tmp_path / "sweep.yaml").write_text(BATCH_SCENARIO)
    # SIGINT at its default in the batch, as in a terminal: a suite started in the background (`pytest &`)
    # has SIGINT ignored, and an ignored SIGINT stays ignored in Python children
    proc = subprocess.Popen([PY, "-m", "orchestrator.cli", "batch", "sweep.yaml", "--jobs", "2", "--out", "res",
                             "--no-progress"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    return proc, tmp_path / "res"


def _wait_for_workers(proc, n: int = 2, timeout: float = 120) -> set[int]:
    """Wait until the batch has ``n`` worker processes running a scenario (a stage line on stderr)."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        workers = {c for c in _children(proc.pid) if "spawn_main" in _cmdline(c)}
        if len(workers) >= n:
            time.sleep(3.0)  # inside their runs
            return workers
        time.sleep(0.2)
    raise AssertionError("the batch started no workers")


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_batch_interrupt_stops_at_once_and_writes_the_summary(tmp_path, sig):
    proc, out = _start_batch(tmp_path)
    workers = _wait_for_workers(proc)
    t0 = time.monotonic()
    proc.send_signal(sig)
    _out, err = proc.communicate(timeout=60)
    assert time.monotonic() - t0 < 20, "the batch did not stop at once"
    assert proc.returncode == 130, err
    assert "interrupted" in err
    time.sleep(0.5)
    assert not _alive(workers), "worker processes outlived the batch"
    table = (out / "batch_summary.csv").read_text().splitlines()
    assert len(table) == 1 + 4 and sum("interrupted" in row for row in table[1:]) >= 1
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no half-written results left
    # the rerun resumes: it finishes everything, skipping what was complete
    rerun = subprocess.run([PY, "-m", "orchestrator.cli", "batch", "sweep.yaml", "--jobs", "2", "--out", "res",
                            "--no-progress"], cwd=tmp_path, capture_output=True, text=True, timeout=600,
                           env={**os.environ, "PYTHONPATH": str(REPO)})
    assert rerun.returncode == 0, rerun.stderr
    rows = (out / "batch_summary.csv").read_text().splitlines()[1:]
    assert len(rows) == 4 and all(",partial," in r for r in rows)


def test_batch_workers_die_with_a_killed_parent(tmp_path):
    proc, out = _start_batch(tmp_path)
    workers = _wait_for_workers(proc)
    proc.kill()  # kill -9: no clean-up in the parent at all
    proc.communicate(timeout=30)
    t0 = time.monotonic()
    while _alive(workers) and time.monotonic() - t0 < 30:
        time.sleep(0.2)
    assert not _alive(workers), "workers went on after their parent was killed"
    # what they were writing is gone, or cleaned at the next start
    from orchestrator.files import clean_stale

    clean_stale(out)
    assert not [p for p in out.iterdir() if p.name.startswith(".")] if out.exists() else True


# ------------------------------------------------------------------------- 4. non-atomic outputs

def test_identify_failing_while_writing_leaves_nothing(tmp_path, capsys, monkeypatch):
    import orchestrator.identification.report as ident

    def broken_plot(*a, **k):
        raise OSError(28, "No space left on device", str(tmp_path / "out" / "fit.png"))

    monkeypatch.setattr(ident, "plot_fit", broken_plot)
    out = tmp_path / "out"
    code, err, _ = run_cli(["identify", COMPRESSION / "synthetic_cylinder_1.csv", "--columns",
                            COMPRESSION / "columns.yaml", "--law", "neo_hookean", "--out", out], capsys)
    assert_one_line_error(code, err, "no space left")
    assert not out.exists() and not list(tmp_path.glob(".*"))


def test_execute_bad_scales_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "exe"
    code, err, _ = run_cli(["execute", "--margin", "--scales", "-1", "--out", out], capsys)
    assert_one_line_error(code, err, "--scales")
    assert not out.exists()


# --------------------------------------------------------------------- 5. silently accepted input

def _scenario(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.yaml"
    p.write_text(textwrap.dedent(text))
    return p


def test_duplicate_yaml_key_is_refused(tmp_path, capsys):
    p = _scenario(tmp_path, """\
        name: dup
        object: {shape: cube, dimensions: {edge: 80 mm}}
        material: {E: 3 MPa}
        material: {mu: 0.4}
        """)
    code, err, _ = run_cli(["run", p, "--out", tmp_path / "res"], capsys)
    assert_one_line_error(code, err, "duplicate key 'material'", "line 3", str(p))
    assert not (tmp_path / "res").exists()


@pytest.mark.parametrize("value", ["yes", "no", "on", "true"])
def test_yaml_booleans_are_not_numbers(tmp_path, capsys, value):
    p = _scenario(tmp_path, f"""\
        name: boolmu
        object: {{shape: cube, dimensions: {{edge: 80 mm}}}}
        material: {{mu: {value}}}
        """)
    code, err, _ = run_cli(["run", p, "--out", tmp_path / "res"], capsys)
    assert_one_line_error(code, err, "material.mu", "boolean")


def test_contact_dt_is_bounded_by_the_experiment(tmp_path, capsys):
    code, err, _ = run_cli(["contact", "--dt", "1e6", "--results", tmp_path], capsys)
    assert_one_line_error(code, err, "--dt", "at most")
    assert not list(tmp_path.iterdir())


# ------------------------------------------------------------------------------------- 6. hangs

def test_huge_sweep_is_refused_before_expansion(tmp_path, capsys):
    values = ", ".join(str(v) for v in range(10))
    sweep = "\n".join(f"  {f}: [{values}]" for f in ("material.E", "material.nu", "material.c2", "material.mu",
                                                      "material.k_t", "material.c_t", "object.density",
                                                      "fingertip.radius"))
    p = _scenario(tmp_path, "name: big\nobject: {shape: cube, dimensions: {edge: 80 mm}}\nmaterial: {law: yeoh}\nsweep:\n"
                  + sweep + "\n")
    t0 = time.perf_counter()
    code, err, out = run_cli(["batch", p, "--out", tmp_path / "res", "--no-progress"], capsys)
    assert time.perf_counter() - t0 < 10
    assert code == 1 and any("100,000,000 runs" in ln and "--max-runs" in ln for ln in out.splitlines()), out
    code, err, _ = run_cli(["run", p], capsys)
    assert_one_line_error(code, err, "sweep of 100,000,000 runs")


def test_yaml_alias_bomb_is_refused(tmp_path, capsys):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [*a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, *a{i - 1}, "
              f"*a{i - 1}, *a{i - 1}]" for i in range(1, 9)]
    p = _scenario(tmp_path, "name: bomb\nobject: {shape: cube, dimensions: {edge: 80 mm}}\nsweep:\n  material.mu: *a8\n"
                  .replace("sweep:", "\n".join(lines) + "\nsweep:"))
    t0 = time.perf_counter()
    code, err, _ = run_cli(["run", p], capsys)
    assert time.perf_counter() - t0 < 10
    assert_one_line_error(code, err, "aliases")


# ------------------------------------------------------------------- 7. tracebacks instead of a line

@pytest.fixture()
def a_file(tmp_path):
    f = tmp_path / "plain.txt"
    f.write_text("I am a file\n")
    return f


def test_output_under_a_regular_file(tmp_path, capsys, a_file):
    scn = _scenario(tmp_path, "name: cube\nobject: {shape: cube, dimensions: {edge: 80 mm}}\nstop_after: synthesis\n")
    before = tree_state(tmp_path)
    cases = [["run", scn, "--out", a_file / "sub"],
             ["batch", scn, "--out", a_file / "sub", "--no-progress"],
             ["contact", "--results", a_file / "sub", *CONTACT_FAST],
             ["identify", COMPRESSION / "synthetic_cylinder_1.csv", "--columns", COMPRESSION / "columns.yaml",
              "--out", a_file / "sub"]]
    for argv in cases:
        code, err, _ = run_cli(argv, capsys)
        assert_one_line_error(code, err, "is a file")
    assert tree_state(tmp_path) == before


def test_identify_empty_csv_and_broken_workbooks(tmp_path, capsys):
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    fake_xlsx = tmp_path / "fake.xlsx"
    fake_xlsx.write_bytes(b"\x00\x01garbage that is not a zip" * 10)
    csv_as_xlsx = tmp_path / "really_a_csv.xlsx"
    shutil.copyfile(COMPRESSION / "synthetic_cylinder_1.csv", csv_as_xlsx)
    common = ["--columns", COMPRESSION / "columns.yaml", "--out", tmp_path / "out"]
    code, err, _ = run_cli(["identify", empty, *common], capsys)
    assert_one_line_error(code, err, str(empty), "empty")
    code, err, _ = run_cli(["identify", fake_xlsx, *common], capsys)
    assert_one_line_error(code, err, str(fake_xlsx), "not a .xlsx workbook")
    code, err, _ = run_cli(["identify", csv_as_xlsx, *common], capsys)
    assert_one_line_error(code, err, str(csv_as_xlsx), ".csv extension")
    assert not (tmp_path / "out").exists()


def test_full_disk_is_one_line_and_nothing_written(tmp_path, capsys, monkeypatch):
    import orchestrator.fmu.cosim as cosim

    def full(frame, directory, stem="trace", *, parquet=True):
        raise OSError(28, "No space left on device", str(Path(directory) / f"{stem}.csv"))

    monkeypatch.setattr("orchestrator.sim.indentation.write_trace", full)
    del cosim
    code, err, _ = run_cli(["contact", "--results", tmp_path / "res", *CONTACT_FAST], capsys)
    assert_one_line_error(code, err, "no space left on the device", "trace.csv")
    assert not list((tmp_path / "res").iterdir())


# ----------------------------------------------------------------------------- 8. unclear messages

def test_garbage_and_fake_count_stl(tmp_path, capsys):
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(os.urandom(3000))
    fake = tmp_path / "fake.stl"
    fake.write_bytes(b"\0" * 80 + (1000).to_bytes(4, "little") + b"\0" * 500)
    for f in (garbage, fake):
        code, err, _ = run_cli(["synth", "--mesh", f, "--no-plot"], capsys)
        assert_one_line_error(code, err, str(f), "not a valid STL")
        assert "charset" not in err[0]


def test_zero_volume_stl_prints_no_runtime_warnings(tmp_path, capsys):
    import numpy as np
    import trimesh

    flat = trimesh.Trimesh(vertices=np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float),
                           faces=np.array([[0, 1, 2], [1, 3, 2], [2, 1, 0], [2, 3, 1]]), process=False)
    p = tmp_path / "flat.stl"
    flat.export(p)
    code, err, _ = run_cli(["synth", "--mesh", p, "--no-plot"], capsys)
    assert_one_line_error(code, err, str(p))
    assert "RuntimeWarning" not in "\n".join(err)


def test_broken_material_yaml_is_one_line(tmp_path, capsys):
    (tmp_path / "mat.yaml").write_text("E_Pa: [1, 2\nnu: 0.3\n")
    p = _scenario(tmp_path, "name: m\nobject: {shape: cube, dimensions: {edge: 80 mm}}\nmaterial: {file: mat.yaml}\n")
    code, err, _ = run_cli(["run", p, "--out", tmp_path / "res"], capsys)
    assert_one_line_error(code, err, "mat.yaml", "invalid YAML at line", "material.file")


def test_fmi3_file_relabelled_2_is_one_line(tmp_path, capsys):
    src = REPO / "fmus" / "SingleContact.fmu"
    bad = tmp_path / "Relabelled.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == "modelDescription.xml":
                data = data.replace(b'fmiVersion="3.0"', b'fmiVersion="2.0"')
            zout.writestr(item, data)
    code, err, _ = run_cli(["contact", "--fmu", bad, "--results", tmp_path / "res", *CONTACT_FAST], capsys)
    assert_one_line_error(code, err, "FMI 2.0 FMU", "expected FMI 3.0")


def test_all_zero_force_names_the_file(tmp_path, capsys):
    f = tmp_path / "zero_force.csv"
    f.write_text("Time (s),Crosshead (mm),Load (N)\n" + "".join(f"{i},{-0.1 * i},0\n" for i in range(20)))
    code, err, _ = run_cli(["identify", f, "--columns", COMPRESSION / "columns.yaml", "--out", tmp_path / "o"], capsys)
    assert_one_line_error(code, err, str(f), "Load (N)", "no compressive load")


@pytest.mark.parametrize("option", ["--depth-mm", "--E-MPa", "--mu", "--dt"])
def test_contact_nan_names_the_option(tmp_path, capsys, option):
    code, err, _ = run_cli(["contact", option, "nan", "--results", tmp_path / "r"], capsys)
    assert_one_line_error(code, err, option, "finite")


def test_argparse_errors_are_one_line(capsys):
    code, err, _ = run_cli(["contact", "--depth-mm", "deep"], capsys)
    assert_one_line_error(code, err, "--depth-mm")


# ------------------------------------------------------------------ property: names and output paths

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

#: path pieces a hostile but honest user types: parents, the current folder, hidden names, existing
#: files and folders of the sandbox, spaces, empty components
_PIECES = st.sampled_from(["..", ".", "", "new", "res", "a b", ".hidden", "plain.txt", "results", "old", "x=1", "-"])


@st.composite
def _user_paths(draw):
    pieces = draw(st.lists(_PIECES, min_size=0, max_size=4))
    anchor = draw(st.sampled_from(["", "", "", "SANDBOX/", "SANDBOX/a/", "SANDBOX//"]))
    # stay inside the sandbox (the working folder is SANDBOX/a/b/work): at most as many '..' as levels
    depth = {"": 3, "SANDBOX/": 0, "SANDBOX/a/": 1, "SANDBOX//": 0}[anchor]
    level, kept = depth, []
    for p in pieces:
        if p == "..":
            if level == 0:
                continue
            level -= 1
        elif p not in ("", "."):
            level += 1
        kept.append(p)
    text = "/".join(kept)
    return anchor + ("." + text if not anchor and text.startswith("/") else text)


_SCN = "name: cube\nobject: {shape: cube, dimensions: {edge: 80 mm}}\nstop_after: synthesis\n"


def _command(kind: str, path: str, work: Path):
    """(argv, the outputs the command may create or replace) for a user-typed ``path``."""
    p = Path(path) if path else Path("")
    if kind == "contact-name":
        return ["contact", "--name", path, *CONTACT_FAST], [work / "results" / path] if path else []
    if kind == "contact-results":
        return ["contact", "--results", path, "--name", "press", *CONTACT_FAST], [work / p / "press"]
    if kind == "synth":
        return ["synth", "--shape", "cube", "--points-from", "surface", "--nodes", "40", "--no-plot", "--out", path], [work / p]
    if kind == "run":
        return ["run", work / "s.yaml", "--out", path, "--quiet"], [work / p / "cube"]
    if kind == "identify":
        return (["identify", COMPRESSION / "synthetic_cylinder_1.csv", "--columns", COMPRESSION / "columns.yaml",
                 "--law", "neo_hookean", "--out", path], [work / p])
    if kind == "pregrasp":
        return ["pregrasp", "--points=40,0,0;-20,34.64,0;-20,-34.64,0", "--out", path], [work / p]
    if kind == "execute":
        return ["execute", "--thresholds", "0.9", "0.6", "0.9", "--out", path], [work / p]
    if kind == "batch":
        return ["batch", work / "s.yaml", "--out", path, "--no-progress"], [work / p / "cube", work / p / "batch_summary.csv"]
    raise AssertionError(kind)


def _check_outputs_only(kind: str, path: str, capsys):
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="softgrasp-prop-"))
    try:
        work = root / "a" / "b" / "work"
        (work / "results" / "old").mkdir(parents=True)
        (work / "results" / "old" / "summary.json").write_text("{}\n")
        (work / ".git").mkdir()
        (work / ".git" / "HEAD").write_text("ref\n")
        (work / "plain.txt").write_text("a file\n")
        (work / "s.yaml").write_text(_SCN)
        (root / "outside.txt").write_text("outside\n")
        path = path.replace("SANDBOX", str(root))
        target = Path(os.path.normpath(work / path))
        assert target == root or root in target.parents, path  # the strategy never leaves the sandbox
        argv, outputs = _command(kind, path, work)
        from orchestrator.files import is_result_dir

        # an output may be replaced only if it is new or an earlier softgrasp result
        allowed = [Path(os.path.normpath(o)) for o in outputs
                   if not os.path.lexists(o) or (Path(o).is_dir() and is_result_dir(Path(o)))]
        before = tree_state(root, exclude=tuple(allowed))
        code, err, _ = run_cli(argv, capsys, cwd=work)
        assert code in (0, 1, 2), (argv, code, err)
        assert not any("Traceback" in ln or "internal error" in ln for ln in err), err
        after = tree_state(root, exclude=tuple(allowed))
        ancestors = {str(a.relative_to(root)) for o in allowed for a in o.parents if root in a.parents or a == root}
        for key in set(before) | set(after):
            if before.get(key) != after.get(key):
                assert key in ancestors and after.get(key) == "dir" and key not in before, \
                    f"{argv}: {key} changed ({before.get(key)} -> {after.get(key)})"
        if code == 2:
            assert len([ln for ln in err if "warning" not in ln]) == 1, err
    finally:
        shutil.rmtree(root, ignore_errors=True)


@pytest.mark.parametrize("kind,examples", [("contact-name", 16), ("contact-results", 8), ("synth", 10), ("run", 8),
                                           ("identify", 6), ("pregrasp", 6), ("batch", 4),
                                           ("execute", 2)])
def test_property_commands_write_only_their_own_output(kind, examples, capsys):
    names = st.one_of(st.sampled_from(["press", "a=1", "x.y+z", "new"]), _user_paths(),
                      st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=12))
    strategy = names.filter(lambda t: "\0" not in t) if kind == "contact-name" else _user_paths()

    @settings(max_examples=examples, deadline=None, derandomize=True,
              suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
    @given(strategy)
    def check(path):
        _check_outputs_only(kind, path, capsys)

    check()


# ---------------------------------------------------------- the bad-input sweep: found later, one line each

_PTS = "--points=40,0,0;-20,34.6,0;-20,-34.6,0"


@pytest.mark.parametrize("argv,needle", [
    (["contact", "--depth-mm", "1e9"], "--depth-mm"),
    (["contact", "--radius-mm", "1e9"], "--radius-mm"),
    (["contact", "--E-MPa", "1e20"], "--E-MPa"),
    (["contact", "--slide-mm", "1e9"], "--slide-mm"),
    (["synth", "--nodes", "100000000", "--points-from", "surface", "--no-plot"], "--nodes"),
    (["pregrasp", _PTS, "--q-start", "nan", "0", "0", "0", "0", "0", "--out", "OUT"], "--q-start"),
    (["batch", "no_such_scenario.yaml", "--out", "OUT"], "scenario file not found"),
    (["batch", "GLOB", "--scheduler", "tcp://localhost:1", "--out", "OUT"], "--scheduler"),
    (["identify", COMPRESSION / "synthetic_cylinder_1.csv", "--columns", COMPRESSION / "columns.yaml", "--nu", "0.6",
      "--out", "OUT"], "--nu"),
    (["identify", COMPRESSION / "synthetic_cylinder_1.csv", "--columns", COMPRESSION / "columns.yaml", "--max-nfev",
      "0", "--out", "OUT"], "--max-nfev"),
])
def test_more_bad_values_are_one_line(tmp_path, capsys, argv, needle):
    (tmp_path / "s.yaml").write_text(_SCN)
    argv = [str(tmp_path / "OUT") if a == "OUT" else str(tmp_path / "*.yaml") if a == "GLOB" else a for a in argv]
    before = tree_state(tmp_path)
    code, err, _ = run_cli(argv, capsys, cwd=tmp_path)
    assert_one_line_error(code, err, needle)
    assert tree_state(tmp_path) == before


def test_a_zombie_process_counts_as_gone():
    """An exited child not yet reaped (what orphaned workers become under an init that does not reap)
    holds no files open: its temporary siblings are stale (files.pid_alive)."""
    from orchestrator.files import pid_alive

    child = subprocess.Popen(["sleep", "0"])
    t0 = time.monotonic()
    while Path(f"/proc/{child.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
        assert time.monotonic() - t0 < 10, "the child did not exit"
        time.sleep(0.05)
    assert not pid_alive(child.pid)
    child.wait()
    assert pid_alive(os.getpid())
