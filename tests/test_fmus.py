"""Every FMU in fmus/ is valid FMI 3.0 and stands alone; the library's and the paper bodies simulate in CS and
ME, CS agrees with ME and their sources build with a plain C compiler; so do the FMUs of this
checkout's build step (``current_fmu``, tests/conftest.py), and with their nominals ME agrees with CS at the
importer's default tolerance too (issue 17)."""

import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from orchestrator.fmu.cosim import FMUModel, simulate_cs, simulate_me
from orchestrator.errors import FMUError

from conftest import CURRENT_FMUS

FMUS = sorted((Path(__file__).resolve().parent.parent / "fmus").glob("*.fmu"))
#: the ones simulated in CS and ME and rebuilt from sources below (minutes per body): the library models and
#: one grasp body, the paper cube. Every committed body is of the same generator and post-processor and is
#: validated and checked standing alone above; the sphere's and the cylinder's run in both interfaces in
#: tests/test_quasistatic.py (ME: the quasi-static closing, against the dynamic CS closing of the same
#: body), the bundled scenarios' in their scenarios' tests; every build compiles a body's sources/ with gcc
#: (fmu/build.py). 7-8 min of the suite were these checks repeated on the two larger paper bodies.
SIMULATED = [p for p in FMUS if not p.stem.startswith("GraspBody") or p.stem == "GraspBodyCube"]

# A smooth open-loop input per model family; CS holds inputs over a step, ME interpolates them.
def _inputs(model):
    names = model.names("input")
    if "deltaRef" in names:
        return lambda t: {"deltaRef": 0.6e-3 * min(t / 0.15, 1.0), "uRef": 1.5e-3 * max(0.0, min((t - 0.15) / 0.1, 1.0))}
    if "dRef" in names:
        return lambda t: {"dRef": 8e-3 * min(t / 0.15, 1.0)}
    # grasp bodies: fingertips held at their start positions, table in place
    held = {n: model.variables[n].start or 0.0 for n in names}
    return lambda t: held


def test_fmus_exist():
    assert {p.stem for p in FMUS} >= {"SingleContact", "CompressionTestCube", "CompressionTestCylinder"}


@pytest.mark.parametrize("fmu", FMUS, ids=lambda p: p.stem)
def test_model_description_is_valid(fmu):
    _check_valid(fmu)


@pytest.mark.parametrize("name", CURRENT_FMUS)
def test_current_builds_are_valid(current_fmu, name):
    _check_valid(current_fmu(name))


def _check_valid(fmu):
    problems = validate_fmu(str(fmu))
    assert problems == [], problems
    md = read_model_description(str(fmu), validate=True)
    assert md.fmiVersion.startswith("3.")
    assert md.coSimulation is not None and md.modelExchange is not None


@pytest.mark.parametrize("fmu", FMUS, ids=lambda p: p.stem)
def test_fmu_stands_alone(fmu):
    """sources/ with buildDescription.xml, a Linux binary, and no path of the building machine."""
    with zipfile.ZipFile(fmu) as zf:
        names = zf.namelist()
        assert "sources/buildDescription.xml" in names
        assert any(n.startswith("binaries/x86_64-linux/") and n.endswith(".so") for n in names)
        for n in names:
            data = zf.read(n)
            for marker in (b"/tmp/softgrasp", b"/work/", b"/root/", b"/home/"):
                assert marker not in data, f"{n} names a build-machine path ({marker!r})"
        for info in zf.infolist():
            assert info.date_time == (1980, 1, 1, 0, 0, 0)


@pytest.mark.parametrize("fmu", SIMULATED, ids=lambda p: p.stem)
def test_cs_and_me_agree(fmu):
    """CS (rumoca's RK45 per step) and ME (fmpy's CVode, relative tolerance 1e-8) give the same outputs
    within 2 % of range."""
    _check_cs_me(fmu, 1e-8)


def _closing_inputs(model):
    """A grasp body: the fingertips close on the body (tests/test_c_host.py's 200 ms closing: contact after
    about 150 ms, 1.5-2 N per finger), as piecewise-constant commands of 1 ms."""
    from test_c_host import grasp_blocks

    held = {n: model.variables[n].start or 0.0 for n in model.names("input")}
    commands = []
    for dt, n, u in grasp_blocks(model, toward_axis=True):
        held = {**held, **u}
        commands += [held] * n
    return lambda t: commands[min(int(round(t / 1e-3)), len(commands) - 1)]


@pytest.mark.parametrize("name", CURRENT_FMUS)
def test_cs_and_me_agree_at_the_importers_default_tolerance(current_fmu, name):
    """With the nominals of the post-processor, ME at what an importer does by default (fmpy: relative
    tolerance 1e-5 as the DefaultExperiment gives none, absolute 1e-5 x each state's nominal) agrees with
    CS within 2 % of range (with rumoca's nominals of 1.0 the contact of SingleContact and of the paper
    cube did not: issue 17, item 2). The grasp body is run through a closing, the contact the nominals are
    for; its contact normals (unit vectors, piecewise constant per facet: a facet switch a sample apart
    makes a jump) are not compared. Not covered: the first 20 ms of a body settling onto the table, whose
    table force at rtol 1e-5 is 2.6 % off (1.5 mN on a 6 g body; 0.03 % at rtol 1e-8): CVode's accuracy in a
    lightly damped oscillation, which the nominals do not change."""
    fmu = current_fmu(name)
    assert FMUModel.load(fmu).description.defaultExperiment.tolerance is None
    if name.startswith("GraspBody"):
        _check_cs_me(fmu, None, stem=name, closing=True)
    else:
        _check_cs_me(fmu, None, stem=name)


def _check_cs_me(fmu, relative_tolerance, stem=None, closing=False):
    stem = stem or fmu.stem
    model = FMUModel.load(fmu)
    outputs = [n for n in model.names("output")]
    inputs = _inputs(model)
    # grasp bodies are stiff (1000+ states): CVode needs short output intervals (it allows 500 steps
    # per interval); 20 ms of the body settling onto the table under gravity
    t_end, dt = (0.02, 2e-4) if stem.startswith("GraspBody") else (0.3, 1e-3)
    if closing:
        inputs, t_end, dt = _closing_inputs(model), 0.2, 1e-3
        outputs = [n for n in outputs if not re.fullmatch(r"n\d[xyz]", n)]
    cs = simulate_cs(model, {}, inputs, t_end, dt, outputs=outputs)
    me = simulate_me(model, {}, inputs, t_end, dt, outputs=outputs, relative_tolerance=relative_tolerance)
    assert len(cs) == len(me)
    for name in outputs:
        a, b = cs[name].to_numpy(), me[name].to_numpy()
        if set(np.unique(a)) <= {0.0, 1.0}:  # a flag (stick/slip): may switch one sample apart
            assert np.mean(a[10:] != b[10:]) < 0.02, f"{name}: flags differ on more than 2 % of samples"
            continue
        # bodies: forces below 1 mN and motions below 1 mm are noise-level (weight ~0.1 N, size 80 mm)
        floor = 1e-3 if stem.startswith("GraspBody") else 1e-12
        scale = max(np.ptp(a), np.abs(a).max(), floor)
        # compare after the first 10 ms: ME sees the inputs interpolated, CS zero-order held
        err = np.abs(a[10:] - b[10:]).max() / scale
        assert err < 0.02, f"{name}: CS vs ME differ by {err:.2%} of range"


def test_missing_and_invalid_fmus(tmp_path):
    with pytest.raises(FMUError, match="not found"):
        FMUModel.load(tmp_path / "nope.fmu")
    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip")
    with pytest.raises(FMUError, match="not an FMU"):
        FMUModel.load(bad)
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("modelDescription.xml", "<fmiModelDescription/>")
    with pytest.raises(FMUError, match="invalid"):
        FMUModel.load(empty)


def test_unknown_variable_names_nearest(single_contact_fmu):
    model = FMUModel.load(single_contact_fmu)
    with pytest.raises(FMUError, match="did you mean.*nu2"):
        model.variable("nu_2")


@pytest.mark.parametrize("fmu", SIMULATED, ids=lambda p: p.stem)
def test_sources_build_with_a_plain_c_compiler(fmu, tmp_path):
    """An importing tool rebuilds the binary from sources/ alone (buildDescription.xml), even at -O0,
    and the library loads with every symbol resolved."""
    import ctypes
    import re
    import subprocess

    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path)
    desc = (tmp_path / "sources" / "buildDescription.xml").read_text()
    sources = re.findall(r'<SourceFile name="([^"]+)"', desc)
    assert sources
    out = tmp_path / "rebuilt.so"
    subprocess.run(["gcc", "-shared", "-fPIC", "-O0", "-std=c99", "-o", str(out), *sources, "-lm"],
                   cwd=tmp_path / "sources", check=True, capture_output=True)
    ctypes.CDLL(str(out), mode=ctypes.RTLD_GLOBAL | 2)  # RTLD_NOW: fails on an undefined symbol
