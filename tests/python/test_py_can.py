"""python-can: the simulated robot on a virtual bus, through uhp.Decoder /
uhp.run to estimates; logs; malformed frames."""
from __future__ import annotations

import threading
import uuid

import can
import numpy as np
import pytest

import uhp

HEADER_COMPARED = ["layout_version", "cycle_flags", "sequence", "sync_counter", "frames",
                   "missing_messages", "stale_messages", "t_first_frame_ns"]
N = 600


@pytest.fixture(scope="module")
def robot_frames():
    robot = uhp.SimulatedRobot(seed=5, human={"enabled": True})
    assert robot.frames_per_cycle == 7
    frames = robot.frames(N)
    assert frames.dtype == uhp.CAN_FRAME_DTYPE and len(frames) == 7 * N
    assert robot.encode_clamped == 0
    return frames


@pytest.fixture(scope="module")
def direct(robot_frames):
    """Frames straight into the Decoder, no bus."""
    dec = uhp.Decoder()
    s1, m1 = dec.feed(robot_frames)
    s2, m2 = dec.finish()
    assert len(s2) == 0, "every cycle closed as soon as it was complete"
    assert dec.counters["cycles"] == N and dec.counters["frames"] == 7 * N
    return s1, m1


def _same_cycles(a_samples, a_msgs, b_samples, b_msgs):
    assert len(a_msgs) == len(b_msgs)
    assert a_samples.tobytes() == b_samples.tobytes()
    assert a_msgs["estimate"].tobytes() == b_msgs["estimate"].tobytes()
    for name in HEADER_COMPARED:
        np.testing.assert_array_equal(a_msgs["header"][name], b_msgs["header"][name], err_msg=name)


def test_decoded_samples_are_the_simulated_ones(direct):
    samples, msgs = direct
    sim_samples, truth = uhp.Simulator(seed=5, human={"enabled": True}).run(N)
    np.testing.assert_allclose(samples["t"], sim_samples["t"] - sim_samples["t"][0], atol=1e-9, rtol=0)
    # Within the DBC's resolution (encoder increments, 1 mV = 1 um, 1 mA = 1e-3 N m, 0.01 deg).
    np.testing.assert_allclose(samples["q_m"], sim_samples["q_m"], atol=1e-12, rtol=0)
    np.testing.assert_allclose(samples["d_ab"], sim_samples["d_ab"], atol=0.51e-6, rtol=0)
    np.testing.assert_allclose(samples["tau_m"], sim_samples["tau_m"], atol=0.51e-3, rtol=0)
    np.testing.assert_allclose(samples["inclinometer"], sim_samples["inclinometer"], atol=np.radians(0.0051), rtol=0)
    assert np.isfinite(samples["f_cn"]).all()
    # Estimates from the bus track the true contact point.
    est = msgs["estimate"]
    assert np.all(msgs["header"]["sequence"] == np.arange(N))
    assert np.all(msgs["header"]["layout_version"] == uhp.live.LAYOUT_VERSION)
    err = np.abs(est["x_cn"][200:] - truth["x_cn"][200:])
    assert err.max() < 2e-3, err.max()


def test_virtual_bus_round_trip_through_run(robot_frames, direct):
    channel = f"uhp-{uuid.uuid4().hex}"
    with can.Bus(interface="virtual", channel=channel) as rx, can.Bus(
        interface="virtual", channel=channel, preserve_timestamps=True
    ) as tx:
        messages = uhp.canbus.to_messages(robot_frames)
        sender = threading.Thread(target=lambda: [tx.send(m) for m in messages])
        sender.start()
        cycles = list(uhp.run(rx, cycles=N, duration=60.0))
        sender.join()
    assert len(cycles) == N
    samples = np.array([c.sample for c in cycles], dtype=uhp.SAMPLE_DTYPE)
    msgs = np.array([c.message for c in cycles], dtype=uhp.MESSAGE_DTYPE)
    _same_cycles(samples, msgs, *direct)
    assert cycles[-1].estimate.dtype == uhp.ESTIMATE_DTYPE


def test_play_onto_a_bus(direct):
    channel = f"uhp-{uuid.uuid4().hex}"
    with can.Bus(interface="virtual", channel=channel) as rx, can.Bus(
        interface="virtual", channel=channel, preserve_timestamps=True
    ) as tx:
        robot = uhp.SimulatedRobot(seed=5, human={"enabled": True})
        sent = uhp.play(tx, robot, cycles=50, realtime=False)
        assert sent == 350
        got = []
        while len(got) < sent:
            m = rx.recv(timeout=1.0)
            assert m is not None
            got.append(m)
    samples, msgs = uhp.canbus.decode_all(got)
    # The same seed gives the same samples (timestamps differ: wall clock at creation).
    assert samples[1:].tobytes() == direct[0][1:50].tobytes()


def test_play_in_real_time_paces_frames():
    channel = f"uhp-{uuid.uuid4().hex}"
    with can.Bus(interface="virtual", channel=channel) as rx, can.Bus(interface="virtual", channel=channel) as tx:
        sent = uhp.play(tx, cycles=20, realtime=True)
        got = [rx.recv(timeout=1.0) for _ in range(sent)]
    assert all(m is not None for m in got)
    # Receive stamps span the 20 ms the frames cover (ordering, not a timing limit).
    assert got[-1].timestamp > got[0].timestamp
    with pytest.raises(ValueError, match="cycles or duration"):
        uhp.play(tx)


@pytest.mark.parametrize("suffix", [".log", ".blf", ".asc"])
def test_log_files_round_trip(tmp_path, robot_frames, direct, suffix):
    path = tmp_path / f"run{suffix}"
    msgs = uhp.canbus.to_messages(robot_frames[: 7 * 100])
    with can.Logger(str(path)) as log:
        for m in msgs:
            log.on_message_received(m)
    back = list(can.LogReader(str(path)))
    assert len(back) == len(msgs)
    cycles = list(uhp.decode(back))
    assert len(cycles) == 100
    dec_samples = np.array([c.sample for c in cycles], dtype=uhp.SAMPLE_DTYPE)
    if suffix == ".log":  # candump keeps whole microseconds: bit for bit
        assert dec_samples.tobytes() == direct[0][:100].tobytes()
    else:  # other formats round time; the values are the same
        np.testing.assert_array_equal(dec_samples["q_m"], direct[0]["q_m"][:100])
        np.testing.assert_allclose(dec_samples["t"], direct[0]["t"][:100], atol=1e-5)


def test_malformed_and_unknown_frames_are_counted_not_fatal(robot_frames, direct):
    msgs = uhp.canbus.to_messages(robot_frames[: 7 * 20])
    t = msgs[10].timestamp
    bad = [
        can.Message(timestamp=t, arbitration_id=0x7FF, is_extended_id=False, data=b"\x01\x02"),  # not in the DBC
        can.Message(timestamp=t, arbitration_id=0x190, is_extended_id=False, data=b"\x01\x02"),  # wrong DLC (inclinometer)
        can.Message(timestamp=t, arbitration_id=0x181, is_fd=True, data=bytes(12)),  # CAN FD
        can.Message(timestamp=t, is_error_frame=True, arbitration_id=0x040, data=bytes(8)),
        can.Message(timestamp=float("nan"), arbitration_id=0x181, data=bytes(8)),
    ]
    dec = uhp.Decoder()
    s, m = dec.feed(msgs[:11] + bad + msgs[11:])
    c = dec.counters
    assert c["unknown_id"] == 1 and c["wrong_dlc"] == 1 and c["malformed_input"] == 2 and c["error_frames"] == 1
    assert len(s) == 20
    flagged = m["header"]["cycle_flags"][1]
    for name in ("unknown_id", "wrong_dlc", "malformed_input", "error_frame"):
        assert flagged & uhp.CYCLE_FLAGS[name], name
    # The other cycles are untouched.
    assert m["estimate"][2:].tobytes() == direct[1]["estimate"][2:20].tobytes()
    with pytest.raises(ValueError, match="expected can.Message"):
        dec.feed([1, 2, 3])
    with pytest.raises(ValueError, match="CAN_FRAME_DTYPE"):
        dec.feed(np.zeros(3))
    with pytest.raises(ValueError, match="now must be"):
        dec.idle(-1.0)


def test_missing_messages_close_on_timeout_and_are_flagged(robot_frames):
    dec = uhp.Decoder()
    inc = 385  # DRIVE1_TPDO1: drum 1 position and current
    kept = robot_frames[robot_frames["id"] != inc][: 6 * 30]
    s, m = dec.feed(kept)
    s2, m2 = dec.idle(now=(int(kept["t_ns"][-1]) + 10_000_000) * 1e-9)
    s, m = np.concatenate([s, s2]), np.concatenate([m, m2])
    assert len(s) == 30
    est = m["estimate"]
    assert np.all(est["flags"][5:] & uhp.FLAGS["MISSING_INPUT"])
    assert np.all(est["flags"] & uhp.FLAGS["INCOMPLETE_CYCLE"])
    assert np.isnan(s["q_m"][5:, 0]).all()


def test_decoder_config_file(tmp_path, repo_root):
    cfg = tmp_path / "uhp.toml"
    cfg.write_text(f'[bus]\ndbc = "{repo_root / "config" / "uhp.dbc"}"\n[estimator]\npose_source = "sea"\n[params]\nm_e3 = 1.3\n')
    dec = uhp.Decoder(cfg)
    assert dec.estimator_config["pose_source"] == "sea" and dec.params.m_e3 == 1.3
    loaded = uhp.load_config(cfg)
    assert loaded["params"] == dec.params and loaded["estimator"] == dec.estimator_config
    cfg.write_text("[bus]\nperiod_us = 1000\nperiod_ms = 1\n")
    with pytest.raises(ValueError, match="uhp.toml:3: `period_ms`"):
        uhp.Decoder(cfg)
    cfg.write_text('[bus]\ndbc = "missing.dbc"\n')
    with pytest.raises(ValueError, match="missing.dbc"):
        uhp.Decoder(cfg)
    with pytest.raises(FileNotFoundError):
        uhp.Decoder(tmp_path / "nope.toml")
    with pytest.raises(ValueError, match="unknown field `sead`"):
        uhp.SimulatedRobot(sead=1)
