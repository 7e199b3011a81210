"""uhp.identify: the daemon's parameter identification from Python
(docs/identification.md), on a log the real daemon records from the
simulated robot with the identification excitation."""
import math
import subprocess
import uuid

import pytest
import uhp


@pytest.fixture(scope="module")
def excitation_log(tmp_path_factory, repo_root, uhp_daemon_bin):
    """36 s of config/ident-excitation.toml through the daemon, fast (the fit uses the
    first two thirds, the last third checks it)."""
    tmp = tmp_path_factory.mktemp("ident")
    text = (repo_root / "config" / "ident-excitation.toml").read_text()
    text = text.replace('dbc = "uhp.dbc"', f'dbc = "{repo_root / "config" / "uhp.dbc"}"')
    text = text.replace('pacing = "realtime"', 'pacing = "fast"')
    text = text.replace('service = "uhp/estimate"', f'service = "uhp-pytest/{uuid.uuid4().hex}"')
    text = text.replace('mcap_dir = "logs"', f'mcap_dir = "{tmp / "logs"}"')
    cfg = tmp / "ident.toml"
    cfg.write_text(text)
    subprocess.run([uhp_daemon_bin, "run", "--config", str(cfg), "--duration", "36", "-q"], check=True, timeout=600)
    files = sorted((tmp / "logs").glob("*.mcap"))
    assert len(files) == 1
    return cfg, files[0], tmp


def test_identify_finds_the_simulated_robots_parameters(excitation_log, repo_root):
    cfg, log, tmp = excitation_log
    out, png = tmp / "robot-params.toml", tmp / "fit.png"
    r = uhp.identify(log, cfg, out=out, plot=png)
    by = {p["name"]: p for p in r["parameters"]}
    # The simulated robot is Table 1 itself: what is identified is within 2 %.
    truth = uhp.Params().to_dict()
    for name in ["f_c[0]", "f_c[1]", "k_s[0]", "k_s[2]"]:
        p = by[name]
        key, i = name[:-3], int(name[-2])
        assert p["identified"], p
        assert abs(p["value"] - truth[key][i]) <= 0.02 * truth[key][i], p
        assert 0 < p["sigma"] < 0.01 * truth[key][i]
    for name in ["b_m[0]", "beta[1]", "m_et"]:
        assert not by[name]["identified"] and by[name]["value"] == by[name]["prior"]
    assert math.isinf(by["m_et"]["sigma"])
    assert isinstance(r["params"], uhp.Params)
    assert r["seconds"] > 30 and r["samples"] >= 36000
    h = r["held_out"]
    assert h["verdict"] == "no worse than the prior", h
    assert 10 < h["seconds"] < 14 and not any(f["worse"] for f in h["figure"])
    for g in r["residuals"]:
        assert g["rms_fit"] <= g["rms_prior"] + 1e-12
    # The file is the daemon's: load_config accepts it through params_file.
    assert out.read_text().startswith("# Robot parameters fitted by `uhp-ident`")
    daemon_cfg = tmp / "uses-fit.toml"
    daemon_cfg.write_text(f'params_file = "{out}"\n[bus]\ndbc = "{repo_root / "config" / "uhp.dbc"}"\n')
    assert uhp.load_config(daemon_cfg)["params"].to_dict() == r["params"].to_dict()
    assert png.stat().st_size > 10_000


def test_identify_errors(excitation_log, tmp_path):
    cfg, log, _ = excitation_log
    with pytest.raises(FileNotFoundError):
        uhp.identify(tmp_path / "none.mcap", cfg)
    with pytest.raises(ValueError, match="not a fitted parameter"):
        uhp.identify(log, cfg, hold=["m_e7"])
    with pytest.raises(ValueError, match="holdout"):
        uhp.identify(log, cfg, holdout=0.9)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(ValueError):
        uhp.identify(empty, cfg)
