import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FMU_DIR = REPO / "fmus"


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    return FMU_DIR


@pytest.fixture(scope="session")
def single_contact_fmu() -> Path:
    path = FMU_DIR / "SingleContact.fmu"
    assert path.exists(), "fmus/SingleContact.fmu is missing: run `softgrasp build-fmus`"
    return path
