"""Shared pytest fixtures for tests/python (uhp-py and daemon tests).

Nothing here is autouse: each fixture runs only for the tests that ask for it.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository's root directory."""
    return REPO


def _cargo() -> str:
    exe = shutil.which("cargo") or str(Path.home() / ".cargo" / "bin" / "cargo")
    if not Path(exe).exists():
        raise RuntimeError("cargo not found: the Rust reference values need the Rust toolchain")
    return exe


@pytest.fixture(scope="session")
def uhp_rust_reference(tmp_path_factory) -> dict:
    """Reference values computed by the Rust crates directly (not through the
    Python bindings): crates/uhp-py/examples/reference_values.rs, or the file
    $UHP_RUST_REFERENCE it wrote (a test of the installed wheel runs without
    a Rust toolchain)."""
    given = os.environ.get("UHP_RUST_REFERENCE")
    if given:
        with open(given) as f:
            return json.load(f)
    out = tmp_path_factory.mktemp("uhp_reference") / "reference_values.json"
    cmd = [_cargo(), "run", "--release", "-q", "-p", "uhp-py", "--example", "reference_values", "--", str(out)]
    proc = subprocess.run(cmd, cwd=REPO, env=os.environ.copy(), capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-4000:]}")
    with open(out) as f:
        return json.load(f)


#: Seconds of each tuning patient's trace for the force floor's tests (the docs' are 120 s): the rest linearisation needs little.
FORCE_TRACE_SECONDS = "5"


@pytest.fixture(scope="session")
def force_traces(tmp_path_factory) -> Path:
    """The simulated truth of every tuning patient (one per class) with the
    robot's linearisation (crates/uhp-validate/examples/force_traces.rs),
    written once to a temporary directory. The dev profile is optimised and
    `cargo test` has built it."""
    out = tmp_path_factory.mktemp("force_traces")
    cmd = [_cargo(), "run", "-q", "-p", "uhp-validate", "--example", "force_traces", "--", str(out),
           FORCE_TRACE_SECONDS, "tuning"]
    proc = subprocess.run(cmd, cwd=REPO, env=os.environ.copy(), capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-4000:]}")
    return out


@pytest.fixture(scope="session")
def uhp_daemon_bin() -> str:
    """The uhp-daemon binary: $UHP_DAEMON_BIN, target/release/uhp-daemon, or
    built now with cargo (release) when neither exists."""
    env = os.environ.get("UHP_DAEMON_BIN")
    if env:
        if not Path(env).exists():
            raise RuntimeError(f"UHP_DAEMON_BIN={env} does not exist")
        return env
    default = REPO / "target" / "release" / "uhp-daemon"
    if default.exists() and "CARGO_TARGET_DIR" not in os.environ:
        return str(default)
    return _cargo_build("uhp-daemon")


def _cargo_build(package: str) -> str:
    """Build the release binary named like its package; its path."""
    cmd = [_cargo(), "build", "--release", "-q", "-p", package, "--bin", package, "--message-format=json"]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=1800)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-4000:]}")
    for line in proc.stdout.splitlines():
        msg = json.loads(line)
        if msg.get("reason") == "compiler-artifact" and msg.get("executable") and msg["target"]["name"] == package:
            return msg["executable"]
    raise RuntimeError(f"cargo built no {package} executable")


@pytest.fixture(scope="session")
def uhp_fleet_bin() -> str:
    """The uhp-fleet generator: $UHP_FLEET_BIN, or built now with cargo (release)."""
    env = os.environ.get("UHP_FLEET_BIN")
    if env:
        if not Path(env).exists():
            raise RuntimeError(f"UHP_FLEET_BIN={env} does not exist")
        return env
    return _cargo_build("uhp-fleet")


#: The test suite's fleet: 2 robots, 3 patients, 3 weekly sessions of 8 s each
#: (9 sessions, 72,000 cycles; a few seconds to simulate).
SMALL_FLEET = ["--robots", "2", "--patients", "3", "--weeks", "3", "--sessions-per-week", "1", "--seconds", "8"]


@pytest.fixture(scope="session")
def small_fleet(uhp_fleet_bin, tmp_path_factory) -> Path:
    """A synthetic fleet of daemon logs (uhp-fleet) with its manifest.jsonl."""
    out = tmp_path_factory.mktemp("fleet")
    cmd = [uhp_fleet_bin, "--out", str(out), "--config", str(REPO / "config" / "sim.toml"), *SMALL_FLEET]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-4000:]}")
    return out


@pytest.fixture(scope="session")
def fleet_dataset(small_fleet, tmp_path_factory) -> Path:
    """The small fleet exported once (uhp.dataset.export), shared read-only by the query tests."""
    from uhp.dataset import export

    dst = tmp_path_factory.mktemp("dataset")
    export(small_fleet, dst)
    return dst
