"""A second, independent FMI 3.0 importer: tests/fmi3_host/fmi3_host.c against fmpy (issue 17).

The C host dlopens the binary of an extracted FMU and drives it through the FMI 3.0 C API by itself
(see the comment at the top of fmi3_host.c for its job-file format). Here it is built with the system
C compiler (warnings are errors) and run on the committed FMUs and on the FMUs of this checkout's build
step (``current_fmu`` of tests/conftest.py: the post-processor included) with the *same* parameters and
the same inputs per communication step as :class:`orchestrator.fmu.cosim.CoSimulation`; the two traces
must agree.

Agreement measure, per output column j over the whole run (rows: the state after initialisation and
after every step)::

    err_j = max_i |c_ij - p_ij| / max(max_i |p_ij|, ABS_FLOOR)   <=  RTOL = 1e-9

with c the C host's values and p fmpy's: the largest difference relative to the output's max-abs
over the run, so a tiny value next to zero in one step does not blow up the measure. ABS_FLOOR
(1e-12, in the output's SI unit) only matters for an output that stays at (about) zero over the whole
run, where it turns the measure into an absolute one. Both importers run the same binary with the same
call sequence, so in practice the traces are identical bit for bit; 1e-9 leaves room for a harmless
difference in call order (e.g. setting values one by one or in one call) without hiding a wrong input,
parameter or step.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.fmu.cosim import CoSimulation, FMUModel

FMUS = Path(__file__).resolve().parent.parent / "fmus"
HOST_SOURCE = Path(__file__).resolve().parent / "fmi3_host" / "fmi3_host.c"
HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror"]
RTOL = 1e-9
ABS_FLOOR = 1e-12
DT = 1e-3


# ------------------------------------------------------------------------------------------------
# fixtures: extracted FMUs and the compiled host (built once per set of FMI headers)
# ------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def fmu_path(current_fmu):
    """fmu_path(name) -> fmus/<name>.fmu, or for "current:<name>" current_fmu(name) (this checkout's build)."""
    def get(name: str) -> Path:
        kind, _, short = name.rpartition(":")
        return current_fmu(short) if kind == "current" else FMUS / f"{name}.fmu"

    return get


@pytest.fixture(scope="module")
def extracted(tmp_path_factory, fmu_path):
    """extracted(name) -> directory of the FMU fmu_path(name) unzipped with zipfile (once per module)."""
    root = tmp_path_factory.mktemp("fmus")
    done: dict[str, Path] = {}

    def extract(name: str) -> Path:
        if name not in done:
            target = root / name.replace(":", "-")
            with zipfile.ZipFile(fmu_path(name)) as archive:
                archive.extractall(target)
            done[name] = target
        return done[name]

    return extract


@pytest.fixture(scope="module")
def c_host(tmp_path_factory):
    """c_host(extracted_dir) -> path of fmi3_host compiled with ``-I <extracted_dir>/sources``.

    Compiled once per distinct set of FMI headers (all committed FMUs ship the same ones)."""
    cc = shutil.which("cc")
    if cc is None:
        pytest.skip("no C compiler: `cc` is not on PATH, so the independent C importer cannot be built")
    out_dir = tmp_path_factory.mktemp("fmi3_host")
    built: dict[str, Path] = {}

    def build(fmu_dir: Path) -> Path:
        sources = fmu_dir / "sources"
        digest = hashlib.sha256(b"".join((sources / h).read_bytes() for h in HEADERS)).hexdigest()[:16]
        if digest not in built:
            exe = out_dir / f"fmi3_host-{digest}"
            cmd = [cc, *CFLAGS, "-I", str(sources), "-o", str(exe), str(HOST_SOURCE), "-ldl", "-lm"]
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
            assert proc.returncode == 0, f"building the C host failed:\n{' '.join(cmd)}\n{proc.stderr}"
            assert proc.stderr.strip() == "", f"the C host does not compile warnings-clean:\n{proc.stderr}"
            built[digest] = exe
        return built[digest]

    return build


# ------------------------------------------------------------------------------------------------
# running one scenario through both importers
# ------------------------------------------------------------------------------------------------

def token_of(model: FMUModel) -> str:
    md = model.description
    return getattr(md, "instantiationToken", None) or md.guid


def write_job(path: Path, model: FMUModel, init: dict[str, float], outputs: list[str],
              blocks: list[tuple[float, int, dict[str, float]]], *, token: str | None = None) -> Path:
    """A job file for fmi3_host: ``init`` set in Initialization Mode, then per block
    ``step dt n vr=value ...`` (the inputs are set once and held over the n steps)."""
    md = model.description
    vr = {name: model.variable(name).value_reference for name in [*init, *outputs]}
    lines = [f"# {model.path.name}",
             f"model_identifier {md.coSimulation.modelIdentifier}",
             f"instantiation_token {token if token is not None else token_of(model)}"]
    lines += [f"param {vr[n]} {float(v)!r}" for n, v in init.items()]
    lines += [f"output {vr[n]} {n}" for n in outputs]
    for dt, n, inputs in blocks:
        items = " ".join(f"{model.variable(k).value_reference}={float(v)!r}" for k, v in inputs.items())
        lines.append(f"step {dt!r} {n} {items}".rstrip())
    path.write_text("\n".join(lines) + "\n")
    return path


def run_host(exe: Path, fmu_dir: Path, job: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(exe), str(fmu_dir), str(job)], capture_output=True, text=True, timeout=300)


def parse_csv(text: str) -> tuple[list[str], np.ndarray]:
    """The host's CSV; parsed with Python's float() so that %.17g values round-trip exactly."""
    lines = text.strip().splitlines()
    header = lines[0].split(",")
    rows = [[float(x) for x in line.split(",")] for line in lines[1:]]
    return header, np.asarray(rows, dtype=float).reshape(len(rows), len(header))


def run_both(name: str, parameters: dict[str, float], blocks, extracted, c_host, tmp_path, fmu_path):
    """The scenario through CoSimulation (fmpy) and through the C host; returns (outputs, fmpy, c),
    both traces as arrays with the columns time, *outputs."""
    model = FMUModel.load(fmu_path(name))
    outputs = model.names("output")
    with CoSimulation(model, parameters, outputs=outputs) as sim:
        # exactly what CoSimulation set in Initialization Mode: checked parameters, then every input
        init = {**sim.parameters, **{n: sim.get([n])[0] for n in sim.input_names}}
        for dt, n, inputs in blocks:
            for k in range(n):
                sim.step(dt, inputs if k == 0 else None)
        reference = sim.trace()[["time", *outputs]].to_numpy()

    fmu_dir = extracted(name)
    job = write_job(tmp_path / f"{name.replace(':', '-')}.job", model, init, outputs, blocks)
    proc = run_host(c_host(fmu_dir), fmu_dir, job)
    assert proc.returncode == 0, f"fmi3_host failed ({proc.returncode}):\n{proc.stderr}"
    header, ours = parse_csv(proc.stdout)
    assert header == ["time", *outputs]
    assert ours.shape == reference.shape == (1 + sum(n for _dt, n, _u in blocks), 1 + len(outputs))
    return outputs, reference, ours


def relative_errors(reference: np.ndarray, ours: np.ndarray) -> np.ndarray:
    """err_j of the module docstring, per output column (time excluded)."""
    scale = np.maximum(np.max(np.abs(reference[:, 1:]), axis=0), ABS_FLOOR)
    return np.max(np.abs(ours[:, 1:] - reference[:, 1:]), axis=0) / scale


def assert_agree(outputs, reference, ours):
    # time is accumulated as t += dt by both hosts: identical
    np.testing.assert_array_equal(ours[:, 0], reference[:, 0])
    assert np.all(np.isfinite(ours))
    err = relative_errors(reference, ours)
    worst = int(np.argmax(err))
    assert err[worst] <= RTOL, (f"C host and fmpy differ: {outputs[worst]} by {err[worst]:.3g} of its max-abs "
                                f"(tolerance {RTOL:g}); all above: "
                                f"{ {o: float(e) for o, e in zip(outputs, err) if e > RTOL} }")


def column(outputs, trace, name):
    return trace[:, 1 + outputs.index(name)]


# ------------------------------------------------------------------------------------------------
# the tests
# ------------------------------------------------------------------------------------------------

def single_contact_blocks():
    """Press: deltaRef ramps to 0.5 mm over 100 ms and is held 50 ms; slide: uRef ramps to 2 mm over
    150 ms and is held 50 ms (1 ms steps, 350 in all)."""
    press, slide = 100, 150
    blocks = [(DT, 1, {"deltaRef": 0.5e-3 * (i + 1) / press, "uRef": 0.0}) for i in range(press)]
    blocks.append((DT, 50, {}))
    blocks += [(DT, 1, {"uRef": 2e-3 * (i + 1) / slide}) for i in range(slide)]
    blocks.append((DT, 50, {}))
    return blocks


@pytest.mark.parametrize("name", ["SingleContact", "current:SingleContact"])
def test_single_contact_press_and_slide_agrees_with_fmpy(name, extracted, c_host, tmp_path, fmu_path):
    # non-default parameters, so a host that dropped them would not agree
    params = {"mu": 0.3, "E2": 3.5e6, "gamma": 5.0}
    outputs, ref, ours = run_both(name, params, single_contact_blocks(), extracted, c_host, tmp_path, fmu_path)
    assert {"fn", "ft", "delta", "slipping", "u", "w"} <= set(outputs)
    # the scenario exercises what it should: the press loads the contact, the slide makes it slip
    fn, slipping, u = (column(outputs, ours, n) for n in ("fn", "slipping", "u"))
    assert fn.max() > 1.0 and column(outputs, ours, "delta").max() > 0.4e-3
    assert slipping[:150].max() == 0.0 and slipping.max() == 1.0
    assert u[-1] == pytest.approx(2e-3, rel=1e-3)
    assert np.abs(column(outputs, ours, "ft")).max() == pytest.approx(0.3 * fn[-1], rel=0.05)
    assert_agree(outputs, ref, ours)


def grasp_blocks(model: FMUModel, n_fast: int = 90, n_slow: int = 80, n_hold: int = 30,
                 fast: float = 0.02, slow: float = 0.005, toward_axis: bool = False):
    """The three fingertips move inward from their starts (the parameters c{f}{ax}0, 2 mm off the
    cube's faces) along their face normal (the dominant horizontal axis): 20 mm/s for 90 steps
    (1.8 mm), then 5 mm/s for 80 steps (0.4 mm more: contact after about 150 steps, ~0.15 mm of
    indentation, ~2 N per finger), then held for 30 steps; 200 steps of 1 ms. ``toward_axis``: inward
    horizontally toward the vertical axis through the origin instead (a body centred there whose contacts
    are not all on faces, e.g. on an edge: the start is then 2 mm off along the edge's normal)."""
    start = {f: np.array([model.variable(f"c{f}{ax}0").start for ax in "xyz"]) for f in range(3)}
    inward = {}
    for f, c in start.items():
        inward[f] = np.zeros(3)
        if toward_axis:
            inward[f][:2] = -c[:2] / np.hypot(c[0], c[1])
            continue
        axis = int(np.argmax(np.abs(c[:2])))
        inward[f][axis] = -np.sign(c[axis])
    blocks, s = [], 0.0
    for i in range(n_fast + n_slow):
        s += (fast if i < n_fast else slow) * DT
        blocks.append((DT, 1, {f"c{f}{ax}Ref": float(start[f][k] + s * inward[f][k])
                               for f in range(3) for k, ax in enumerate("xyz")}))
    blocks.append((DT, n_hold, {}))
    return blocks


@pytest.mark.parametrize("name", ["GraspBodyCube", "current:GraspBodySmall"])
def test_grasp_body_closing_agrees_with_fmpy(name, extracted, c_host, tmp_path, fmu_path):
    """The paper cube (committed) and a small cube of 40 mm built with the post-processor."""
    model = FMUModel.load(fmu_path(name))
    params = {"E": 4.0e6, "mu": 0.4}
    blocks = grasp_blocks(model, toward_axis=name == "current:GraspBodySmall")  # one of its contacts is on an edge
    outputs, ref, ours = run_both(name, params, blocks, extracted, c_host, tmp_path, fmu_path)
    named = [*(f"fn{f}" for f in range(3)), *(f"delta{f}" for f in range(3)), "comz", "kineticEnergy"]
    assert set(named) <= set(outputs)
    # every fingertip reaches the body and loads it; the body moves
    for f in range(3):
        assert column(outputs, ours, f"fn{f}").max() > 0.5, f"finger {f} never pressed the cube"
        assert column(outputs, ours, f"delta{f}").max() > 0.0
    assert column(outputs, ours, "kineticEnergy").max() > 0.0
    assert_agree(outputs, ref, ours)


@pytest.mark.parametrize("name", ["SingleContact", "current:SingleContact"])
def test_host_refuses_a_wrong_instantiation_token(name, extracted, c_host, tmp_path, fmu_path):
    model = FMUModel.load(fmu_path(name))
    fmu_dir = extracted(name)
    exe = c_host(fmu_dir)
    blocks = [(DT, 5, {"deltaRef": 1e-4})]
    good = run_host(exe, fmu_dir, write_job(tmp_path / "good.job", model, {}, ["fn"], blocks))
    assert good.returncode == 0, good.stderr  # the same job with the right token runs
    assert len(good.stdout.strip().splitlines()) == 1 + 1 + 5

    wrong = token_of(model) + "-not-this-one"
    bad = run_host(exe, fmu_dir, write_job(tmp_path / "bad.job", model, {}, ["fn"], blocks, token=wrong))
    assert bad.returncode != 0
    assert bad.stdout == ""
    # the host names the failed call and the token; the post-processed FMU says why through its logger
    # ("[fmu] ...": rumoca's code discards the logger)
    assert "fmi3InstantiateCoSimulation returned NULL" in bad.stderr
    assert wrong in bad.stderr
    if name.startswith("current:"):
        assert '[fmu] ' in bad.stderr and f'instantiationToken "{wrong}" does not match' in bad.stderr


def test_host_prints_the_fmus_refusal_of_an_out_of_range_parameter(extracted, c_host, tmp_path, fmu_path):
    """The bounds are checked by the (post-processed) FMU itself in fmi3SetFloat64, not by the importer:
    the independent host, which checks nothing, gets fmi3Error and the FMU's message."""
    model = FMUModel.load(fmu_path("current:SingleContact"))
    fmu_dir = extracted("current:SingleContact")
    job = write_job(tmp_path / "range.job", model, {"nu2": 0.7}, ["fn"], [(DT, 2, {"deltaRef": 1e-4})])
    proc = run_host(c_host(fmu_dir), fmu_dir, job)
    assert proc.returncode == 3 and proc.stdout == ""
    assert "[fmu] " in proc.stderr and "fmi3SetFloat64: nu2 = 0.7 refused: must be in [-1, 0.5)" in proc.stderr


def test_host_reports_a_failed_call_and_exits_non_zero(extracted, c_host, tmp_path):
    """Every status is checked: a SetFloat64 of a value reference the FMU does not have fails
    (fmi3Error) and the host names the call, the reference and the job line."""
    model = FMUModel.load(FMUS / "SingleContact.fmu")
    fmu_dir = extracted("SingleContact")
    job = write_job(tmp_path / "badvr.job", model, {}, ["fn"], [(DT, 3, {"deltaRef": 1e-4})])
    job.write_text(job.read_text() + "step 0.001 2 999999=1.0\n")
    proc = run_host(c_host(fmu_dir), fmu_dir, job)
    assert proc.returncode == 3, proc.stderr
    assert "fmi3SetFloat64 of vr 999999" in proc.stderr and "fmi3Error" in proc.stderr
    # the three good steps were written before the failure
    assert len(proc.stdout.strip().splitlines()) == 1 + 1 + 3
