"""The tutorial example runs and writes its figure."""
from __future__ import annotations

import subprocess
import sys


def test_plot_simulation_writes_a_png(tmp_path, repo_root):
    out = tmp_path / "fig.png"
    proc = subprocess.run(
        [sys.executable, str(repo_root / "examples" / "python" / "plot_simulation.py"), "--seconds", "3", "--out", str(out)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "x_Cn RMSE" in proc.stdout and "F_Cn RMSE" in proc.stdout
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000
