"""A `cnc run --record` bag and a `cnc sim --record` bag of one program, strategy and seed (issue #10).

The two hold the same topics with the same types and offered QoS, the same per-tick payloads at the
same log times, and the same metadata record but for who wrote it; `cnc analyze` of either prints the
metrics `cnc run` printed, to 0.01 µm. The only payload that differs is the plant's closing
``/diagnostics``, which carries the run's wall time. ROS_DOMAIN_ID 212.
"""

from __future__ import annotations

import pytest
from mcap.reader import make_reader

from cnc_bringup.analyze import analyze
from cnc_bringup.engine import Engine
from cnc_bringup.graph import GraphRunner
from cnc_bringup.sim_record import record_engine_run
from cnc_core.config import load_config

pytestmark = pytest.mark.slow

RUN = ("circle", "zpetc+ppc+dc+ffric")
SEED = 3


def read_bag(path):
    """({topic: (schema, encoding, channel metadata)}, {topic: [(log time, payload), ...]}) of a bag."""
    topics, messages = {}, {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            topics[channel.topic] = (schema.name, channel.message_encoding, dict(channel.metadata))
            messages.setdefault(channel.topic, []).append((message.log_time, message.data))
    return topics, messages


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    out = tmp_path_factory.mktemp("bags")
    config = load_config()
    runner = GraphRunner(config, *RUN, seed=SEED, record=out / "run.mcap", progress=False, domain_id=212)
    try:
        run = runner.run()
    finally:
        runner.stop_all()
    engine = Engine(config, *RUN, seed=SEED)
    record_engine_run(engine, engine.run(), out / "sim.mcap", wall_s=1.0)
    return run.summary, out / "run.mcap", out / "sim.mcap"


def test_same_topics_types_qos_and_per_tick_payloads(bags):
    _, run_bag, sim_bag = bags
    (run_topics, run_msgs), (sim_topics, sim_msgs) = read_bag(run_bag), read_bag(sim_bag)
    assert run_topics == sim_topics
    for topic in run_msgs:
        if topic != "/diagnostics":  # the plant's closing status holds the wall time
            assert run_msgs[topic] == sim_msgs[topic], topic
    assert len(run_msgs["/drive/feedback"]) == 3200


def test_analyze_of_either_bag_prints_the_run_metrics(bags):
    printed, run_bag, sim_bag = bags
    for bag in (run_bag, sim_bag):
        report = analyze(bag).report
        assert report["problems"] == [], bag
        for key in ("ticks", "duration_s", "delay_steps", "path", "strategy", "seed", "cutting"):
            assert report[key] == printed[key], key
        for key in ("contour_error_um", "contour_error_true_um"):
            for stat in ("max", "rms"):
                assert report[key][stat] == pytest.approx(printed[key][stat], abs=0.01), key
        for axis, stats in printed["tracking_error_um"].items():
            for stat, value in stats.items():
                assert report["tracking_error_um"][axis][stat] == pytest.approx(value, abs=0.01)


def test_both_bags_describe_the_same_run(bags):
    _, run_bag, sim_bag = bags
    run_meta, sim_meta = (analyze(b).recording.run_metadata for b in (run_bag, sim_bag))
    assert run_meta.pop("written_by") == "recorder node" and sim_meta.pop("written_by") == "cnc sim --record"
    assert run_meta == sim_meta
