"""The three-axis graph (machine_xyz.yaml: three servo processes) against the engine, bit for bit.

The engraving of tests/programs (letters cut one after another, Z plunges and rapids between them)
runs through the node graph over DDS (ROS_DOMAIN_ID 88, localhost
discovery) and in the in-process engine with the same seed; the recording must hold the engine's
reference, feedback and commands of all three axes exactly, and the monitor node's 3-D contour error.
"""

from pathlib import Path

import numpy as np
import pytest
from test_graph_bag_equals_sim_bag import read_bag

from cnc_bringup.engine import Engine
from cnc_bringup.graph import GraphRunner
from cnc_bringup.sim_record import record_engine_run
from cnc_core.config import load_config
from cnc_ros.harness import domain_processes

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
XYZ_MACHINE = ROOT / "src/cnc_bringup/config/machine_xyz.yaml"
ENGRAVING = str(ROOT / "tests/programs/engraved_text.ngc")
DOMAIN = 88


@pytest.fixture(scope="module")
def engraving_runs(tmp_path_factory):
    config = load_config(XYZ_MACHINE)
    out = tmp_path_factory.mktemp("graph_xyz")
    runner = GraphRunner(
        config,
        ENGRAVING,
        "zpetc+ppc+dc+ffric",
        seed=5,
        record=out / "engraving.mcap",
        progress=False,
        domain_id=DOMAIN,
    )
    try:
        graph = runner.run()
    finally:
        runner.stop_all()
    servos = [p.name for p in runner.processes if p.name.startswith("servo_")]
    engine = Engine(config, ENGRAVING, "zpetc+ppc+dc+ffric", seed=5)
    result = engine.run()
    record_engine_run(engine, result, out / "sim.mcap", wall_s=1.0)
    return graph, servos, result


def test_three_servo_processes_and_nothing_left(engraving_runs):
    _, servos, _ = engraving_runs
    assert sorted(servos) == ["servo_x", "servo_y", "servo_z"]
    assert domain_processes(DOMAIN) == []


def test_the_sim_bag_of_the_xyz_machine_equals_the_graph_bag(engraving_runs):
    """`cnc sim --record` writes what the graph's nodes publish, z included (issue #10, point 1)."""
    graph, _, _ = engraving_runs
    (run_topics, run_msgs), (sim_topics, sim_msgs) = (
        read_bag(p) for p in (graph.recording, graph.recording.with_name("sim.mcap"))
    )
    assert run_topics == sim_topics and "/axis_z/command" in run_topics
    for topic in run_msgs:
        if topic != "/diagnostics":  # the plant's closing status holds the wall time
            assert run_msgs[topic] == sim_msgs[topic], topic


def test_the_xyz_graph_equals_the_engine_bit_for_bit(engraving_runs):
    from contour_monitor.analysis import read_recording

    graph, _, engine = engraving_runs
    rec = read_recording(graph.recording)
    assert rec.axes == ("x", "y", "z")
    np.testing.assert_array_equal(rec.reference_mm, engine.record.reference_mm)
    np.testing.assert_array_equal(rec.feedback_position_mm, engine.record.feedback_position_mm)
    np.testing.assert_array_equal(rec.feedback_velocity_rad_s, engine.record.feedback_velocity_rad_s)
    np.testing.assert_array_equal(rec.command_v, engine.record.command_v)
    # The monitor node's live 3-D contour error, published in metres: the engine's within rounding.
    np.testing.assert_allclose(rec.contour_error_mm[:, 0], engine.record.contour_error_mm, rtol=1e-12, atol=0)
    summary, expected = graph.summary, engine.summary()
    assert summary["contour_error_um"] == expected["contour_error_um"]
    assert summary["tracking_error_um"] == expected["tracking_error_um"]
