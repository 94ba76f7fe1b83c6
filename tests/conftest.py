import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
DBC = ROOT / "dbc" / "hev.dbc"
HEV = ROOT / "target" / "release" / "hev"


@pytest.fixture(scope="session")
def hev():
    if not HEV.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "hev"], cwd=ROOT, check=True)
    return str(HEV)


@pytest.fixture(scope="session")
def db():
    import cantools

    return cantools.database.load_file(str(DBC), strict=True)
