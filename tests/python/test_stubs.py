"""The type stubs of the compiled module (crates/uhp-py/python/uhp/_uhp.pyi)
against the module itself: mypy's stubtest fails on a name, parameter,
default or class property that differs."""
from __future__ import annotations

import subprocess
import sys


def test_stubs_match_the_compiled_module(tmp_path):
    # No allowlist: every difference is an error. cwd: a fresh directory, so
    # that mypy's cache and configuration are not the repository's.
    proc = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "uhp._uhp"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, f"stubtest found differences:\n{proc.stdout[-6000:]}\n{proc.stderr[-2000:]}"
    assert "Success" in proc.stdout, proc.stdout
