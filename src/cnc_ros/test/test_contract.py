"""cnc_ros.contract's /recorder/progress: what the recorder writes is what the plant and runner read."""

from __future__ import annotations

import json

import pytest

from cnc_ros.contract import decode_recorder_progress, encode_recorder_progress


def test_a_progress_reads_back_as_written():
    counts = {"/drive/feedback": 3200, "/clock": 3201, "/cnc/program_info": 1}
    publishers = {"/drive/feedback": 1, "/monitor/contour_error": 0}
    progress = decode_recorder_progress(encode_recorder_progress(counts, publishers))
    assert progress.counts == counts and progress.publishers == publishers
    assert json.loads(encode_recorder_progress(counts, publishers)) == {
        "counts": counts,
        "publishers": publishers,
    }


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ("{", "not JSON"),
        ("[1, 2]", "'counts'"),
        ('{"counts": {}}', "'publishers'"),
        ('{"counts": {"/clock": -1}, "publishers": {}}', "'counts'"),
        ('{"counts": {"/clock": 1.5}, "publishers": {}}', "'counts'"),
        ('{"counts": {"/clock": true}, "publishers": {}}', "'counts'"),
        ('{"counts": {}, "publishers": {"/clock": "1"}}', "'publishers'"),
        ('{"counts": [], "publishers": {}}', "'counts'"),
    ],
)
def test_anything_else_is_refused_naming_what_is_wrong(text, names):
    with pytest.raises(ValueError, match="not the recorder's progress") as refused:
        decode_recorder_progress(text)
    assert names in str(refused.value)


def test_a_serialized_progress_reads_back_and_one_that_is_not_utf8_is_a_value_error():
    import rclpy.serialization as rclpy_serialization
    from std_msgs.msg import String

    from cnc_ros.contract import read_recorder_progress

    text = encode_recorder_progress({"/clock": 7}, {"/clock": 1})
    data = rclpy_serialization.serialize_message(String(data=text))
    assert read_recorder_progress(data) == decode_recorder_progress(text)
    bad = bytearray(data)
    bad[8] = 0xFF  # the first character of the text: no UTF-8 sequence starts with it
    with pytest.raises(ValueError):
        read_recorder_progress(bytes(bad))
