"""analysis.py: a recording read back into per-tick arrays gives the in-process engine's metrics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cnc_interpolator.build import interpolator_settings
from cnc_interpolator.interpolator import Interpolator
from contour_monitor.analysis import metrics_from_arrays, read_recording, recording_metrics
from contour_monitor.mcap_writer import Ros2McapWriter

engine_mod = pytest.importorskip("cnc_bringup.engine")
config_mod = pytest.importorskip("cnc_core.config")
rclpy_serialization = pytest.importorskip("rclpy.serialization")

from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from contour_monitor.recorder_node import CdrCanonicalizer  # noqa: E402


@pytest.fixture(scope="module")
def run():
    config = config_mod.load_config()
    result = engine_mod.Engine(config, "circle", "zpetc+ppc+dc+ffric").run()
    return config, result


def _record_before(config) -> int | None:
    before = config.simulation.get("record_before_s")
    return None if before is None else round(before / config.sample_period_s)


def test_metrics_from_arrays_equal_the_engine(run):
    config, result = run
    rec = result.record
    metrics = metrics_from_arrays(
        result.toolpath,
        rec.reference_mm,
        rec.feedback_position_mm,
        rec.true_position_mm,
        result.delay_steps,
        result.motion_start_tick,
        result.motion_end_tick,
        _record_before(config),
    )
    assert metrics == result.metrics


def _write(path, config, result) -> None:
    """The engine's run as the graph publishes it: metres = mm * 1e-3, stamps k · Ts."""
    rec = result.record
    canon = CdrCanonicalizer(JointState)
    serialize = rclpy_serialization.serialize_message
    interp = Interpolator(result.toolpath, None, interpolator_settings(config))
    ref_m = (interp.position_mm * 1e-3).tolist()
    with Ros2McapWriter(path, compression=None) as w:
        for topic in ("/cnc/reference", "/drive/feedback", "/drive/true_state", "/axis_x/command"):
            w.add_topic(topic, "sensor_msgs/msg/JointState")
        w.add_topic("/cnc/program_info", "std_msgs/msg/String")
        info = {
            "path": "circle",
            "sample_period_s": result.sample_period_s,
            "motion_start_tick": result.motion_start_tick,
            "motion_end_tick": result.motion_end_tick,
            "num_samples": result.ticks,
        }
        w.write("/cnc/program_info", serialize(String(data=json.dumps(info))), 0)
        fb_m = (rec.feedback_position_mm * 1e-3).tolist()
        true_m = (rec.true_position_mm * 1e-3).tolist()
        for k in range(result.ticks):
            t = k * 1_000_000
            msg = JointState(name=["x", "y"])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
            msg.position = ref_m[k]
            w.write("/cnc/reference", canon.canonical(serialize(msg)), t)
            msg.position = fb_m[k]
            msg.velocity = rec.feedback_velocity_rad_s[k].tolist()
            w.write("/drive/feedback", canon.canonical(serialize(msg)), t)
            msg.position = true_m[k]
            msg.effort = rec.disturbance_torque_nm[k].tolist()
            w.write("/drive/true_state", canon.canonical(serialize(msg)), t)
            cmd = JointState(name=["x"], effort=[float(rec.command_v[k, 0])])
            cmd.header = msg.header
            w.write("/axis_x/command", canon.canonical(serialize(cmd)), t)


@pytest.mark.slow
def test_recording_round_trip_gives_the_engine_metrics(run, tmp_path):
    config, result = run
    path = tmp_path / "engine.mcap"
    _write(path, config, result)
    rec = read_recording(path)
    assert rec.ticks == result.ticks
    assert rec.program_info["motion_start_tick"] == result.motion_start_tick
    np.testing.assert_array_equal(rec.reference_mm, result.record.reference_mm)
    # The record holds the encoder after the engine's mm -> m -> mm; a second round trip moves some values
    # by an ulp (the plant publishes the unconverted value, which the record does not keep).
    np.testing.assert_allclose(
        rec.feedback_position_mm, result.record.feedback_position_mm, rtol=0, atol=1e-13
    )
    np.testing.assert_allclose(rec.true_position_mm, result.record.true_position_mm, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(rec.command_v[:, 0], result.record.command_v[:, 0])
    assert np.isnan(rec.command_v[:, 1]).all()

    metrics = recording_metrics(
        path, result.toolpath, result.delay_steps, record_before_ticks=_record_before(config)
    )
    assert metrics.keys() == result.metrics.keys()
    _assert_close(metrics, result.metrics)


def _assert_close(a, b, where=""):
    if isinstance(b, dict):
        assert a.keys() == b.keys(), where
        for key in b:
            _assert_close(a[key], b[key], f"{where}/{key}")
    else:
        assert a == pytest.approx(b, abs=1e-9), where  # µm


def test_recording_metrics_needs_motion_ticks(tmp_path):
    path = tmp_path / "empty.mcap"
    with Ros2McapWriter(path) as w:
        w.add_topic("/drive/feedback", "sensor_msgs/msg/JointState")
    with pytest.raises(ValueError, match="motion ticks unknown"):
        recording_metrics(path, None, 0)
