"""The README's commands and examples are the ones that work: .ci/run runs the two set-up commands as the
README writes them, the worked fmpy and C examples of "Using the FMUs in other tools" run and print what
the README says, and its table names every input, output and parameter of the committed FMUs."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import pytest

from orchestrator.model import interface

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text()


def section(title: str) -> str:
    start = README.index(f"## {title}")
    end = README.find("\n## ", start + 1)
    return README[start:end if end > 0 else None]


def blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", text, re.S)


def test_ci_runs_the_readmes_two_commands():
    (setup,) = blocks(section("Set-up: two commands"), "bash")
    commands = [line for line in setup.strip().splitlines()]
    ci = [line for line in (REPO / ".ci" / "run").read_text().splitlines()
          if line.strip() and not line.startswith("#") and not line.startswith(("set ", "cd "))]
    assert ci == commands and len(commands) == 2
    assert "pip install -e . &&" in commands[0] and "softgrasp run scenarios/cube.yaml" in commands[0]
    assert "[build" not in commands[0]  # the first command installs the runtime only


def test_the_table_names_every_port_and_parameter():
    text = section("Using the FMUs in other tools")
    named = set(re.findall(r"`([A-Za-z]\w*)`", text))
    for fmu in sorted((REPO / "fmus").glob("*.fmu")):
        with zipfile.ZipFile(fmu) as zf:
            root = ET.fromstring(zf.read("modelDescription.xml"))
        for v in root.find("ModelVariables"):
            name, caus = v.get("name"), v.get("causality")
            if caus not in ("input", "output", "parameter"):
                continue
            if fmu.stem.startswith("GraspBody"):
                continue  # the families, below
            assert name in named, f"{fmu.stem}: {caus} {name} is not in the README's table"
    assert {p.stem for p in interface.GRASP_BODY_OUTPUTS.values()} <= named
    assert {v.name for v in interface.COMPRESSION_PARAMETERS} <= named
    assert {interface.TABLE_HEIGHT} <= named


def test_the_fmpy_example_runs(tmp_path):
    (code,) = blocks(section("Using the FMUs in other tools"), "python")
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert sum(line.startswith("input ") for line in lines) == 2 and sum(line.startswith("output") for line in lines) == 9
    fn, ft = (float(x) for x in lines[-1].split())
    assert fn == pytest.approx(13.0, abs=0.01) and ft == pytest.approx(-6.5, abs=0.01)  # as its comment says


def test_the_c_example_runs(tmp_path):
    if shutil.which("cc") is None or shutil.which("bash") is None:
        pytest.skip("no C compiler or bash")
    (script,) = blocks(section("Using the FMUs in other tools"), "bash")
    script = script.replace("/tmp/", f"{tmp_path}/")
    proc = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    t, delta, fn = (float(x) for x in proc.stdout.strip().split(","))
    assert t == pytest.approx(0.1) and delta == pytest.approx(5e-4, rel=1e-6) and fn == pytest.approx(12.9957, abs=1e-4)
