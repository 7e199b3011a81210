"""The export with the oldest pyarrow uhp-py[dataset] allows (the lower bound
of crates/uhp-py/pyproject.toml): a second venv with exactly that pyarrow
writes the dataset, the test suite's newest pyarrow and DuckDB read it. The
suite's own venv runs the same export with the newest pyarrow
(test_dataset_export.py). The venv is $UHP_PYARROW_FLOOR_PYTHON's
(tools/test-all.sh makes it once), else one made here from wheels; when pip
cannot install that pyarrow the test is skipped and says NOT CHECKED."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import uhp
from mcap_rewrite import copy_log
from uhp.clinic import duckdb_connect

REPO = Path(__file__).resolve().parents[2]
#: Bounds on the second venv's set-up (seconds).
VENV_TIMEOUT = 120
PIP_TIMEOUT = 600


def pyarrow_floor() -> str:
    """The version after ``pyarrow>=`` in the ``dataset`` extra."""
    text = (REPO / "crates" / "uhp-py" / "pyproject.toml").read_text()
    line = re.search(r"^dataset = \[(.*)\]$", text, re.M)
    assert line, "no dataset extra in crates/uhp-py/pyproject.toml"
    m = re.search(r'"pyarrow>=([0-9.]+)"', line.group(1))
    assert m, f"the dataset extra pins pyarrow as {line.group(1)}: expected \"pyarrow>=X\""
    return m.group(1)


def test_the_requirements_file_asks_the_same_floor():
    reqs = (REPO / "tests" / "python" / "requirements-dataset.txt").read_text()
    assert f"pyarrow>={pyarrow_floor()}\n" in reqs


@pytest.fixture(scope="module")
def old_pyarrow_python(tmp_path_factory) -> str:
    """A python with exactly the floor's pyarrow (and what pip picks for it):
    $UHP_PYARROW_FLOOR_PYTHON, or a venv made now."""
    given = os.environ.get("UHP_PYARROW_FLOOR_PYTHON")
    if given:
        return given
    venv = tmp_path_factory.mktemp("pyarrow-floor") / "venv"
    version = pyarrow_floor()
    try:
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=VENV_TIMEOUT,
                       capture_output=True)
        py = str(venv / "bin" / "python")
        pip = subprocess.run([py, "-m", "pip", "install", "-q", "--disable-pip-version-check", "--only-binary",
                              ":all:", f"pyarrow=={version}", "numpy>=1.21"],
                             capture_output=True, text=True, timeout=PIP_TIMEOUT)
    except (subprocess.SubprocessError, OSError) as e:
        why = f"cannot make a venv with pyarrow {version}: {e}"
        print(f"NOT CHECKED: {why}")
        pytest.skip(why)
    if pip.returncode != 0:
        why = f"pip cannot install pyarrow=={version}: {pip.stderr.strip()[-300:]}"
        print(f"NOT CHECKED: {why}")
        pytest.skip(why)
    return py


def test_the_oldest_allowed_pyarrow_exports_a_log_without_a_patient(old_pyarrow_python, small_fleet, tmp_path):
    good = sorted((small_fleet / "r01").glob("*.mcap"))[0]
    src = tmp_path / "logs"
    src.mkdir()
    copy_log(good, src / "anonymous.mcap", drop=("patient_id",), session="anonymous")
    shutil.copy(good, src)
    # The installed uhp package (with its compiled extension), and only it.
    site = tmp_path / "site"
    shutil.copytree(Path(uhp.__file__).parent, site / "uhp")
    env = dict(os.environ, PYTHONPATH=str(site))
    probe = subprocess.run([old_pyarrow_python, "-c", "import pyarrow, uhp; print(pyarrow.__version__)"],
                           env=env, capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    assert probe.stdout.strip() == pyarrow_floor()
    dst = tmp_path / "ds"
    run = subprocess.run([old_pyarrow_python, "-m", "uhp.dataset", "export", str(src), str(dst)], env=env,
                         capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout + run.stderr
    con = duckdb_connect(dst)
    got = dict(con.execute("SELECT session, patient_id FROM sessions").fetchall())
    assert got == {"anonymous": None, good.stem: "p001"}
    for table in ("estimates", "diagnostics", "estimates_decimated"):
        n = con.execute(f"SELECT count(*) FROM {table} WHERE session = 'anonymous' AND patient_id IS NULL"
                        ).fetchone()[0]
        assert n > 0, table
