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
