"""The Foxglove layout shipped for recordings (issue #10, point 7): config/foxglove_layout.json.

Foxglove itself cannot run here. What is checked is what the layout asks of a recording: every panel is
placed once in the window, and every plotted message path (``/topic.field[index]``, Foxglove's syntax)
names a recorded topic of the contract and reads a number out of a real recording's messages, decoded
by mcap_ros2 (not by the project's code): of an XY machine's bag, and of a three-axis machine's for the
z series.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from numbers import Real

import pytest
from mcap_ros2.reader import read_ros2_messages

from cnc_ros.contract import contract_topics

from repository import REPO

LAYOUT = REPO / "src/cnc_bringup/config/foxglove_layout.json"
XYZ_MACHINE = REPO / "src/cnc_bringup/config/machine_xyz.yaml"
HELICAL_BORE = REPO / "tests/programs/helical_bore.ngc"
_FIELD = re.compile(r"(?P<name>[A-Za-z_]\w*)(?:\[(?P<index>\d+)\])?")


def _layout() -> dict:
    return json.loads(LAYOUT.read_text())


def _placed(tree) -> list[str]:
    """The panel ids of a mosaic tree (a leaf is an id, a split has ``first`` and ``second``)."""
    return [tree] if isinstance(tree, str) else _placed(tree["first"]) + _placed(tree["second"])


def _message_paths(layout: dict) -> list[str]:
    out = []
    for panel_id, config in layout["configById"].items():
        if panel_id.startswith("Plot!"):
            out += [p["value"] for p in config["paths"]]
            if config.get("xAxisVal") in ("custom", "currentCustom"):
                out.append(config["xAxisPath"]["value"])
    return out


def _read(message, fields: str):
    """The value at ``fields`` (``vector.x``, ``position[1]``) of a decoded message."""
    for part in fields.split("."):
        match = _FIELD.fullmatch(part)
        assert match, f"not a field of Foxglove's message path syntax: {part!r}"
        message = getattr(message, match["name"])
        if match["index"] is not None:
            message = message[int(match["index"])]
    return message


def _first_messages(bag) -> dict:
    first = {}
    for item in read_ros2_messages(bag):
        first.setdefault(item.channel.topic, item.ros_msg)
    return first


def _record(tmp_path, name: str, *args: str):
    bag = tmp_path / f"{name}.mcap"
    cmd = [sys.executable, "-m", "cnc_bringup.cli", "sim", *args, "--record", str(bag)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return bag


def test_every_panel_is_placed_once():
    layout = _layout()
    placed = _placed(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"]) and len(set(placed)) == len(placed)


def test_every_plotted_path_names_a_recorded_topic_of_the_contract():
    recorded = {name for name, spec in contract_topics(("x", "y", "z")).items() if spec.recorded}
    paths = _message_paths(_layout())
    assert len(paths) >= 9
    for path in paths:
        assert path.split(".", 1)[0] in recorded, path


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("foxglove")
    xy = _record(tmp, "circle", "--path", "circle", "--strategy", "ppc+dc")
    xyz = _record(tmp, "helix", "--config", str(XYZ_MACHINE), "--path", str(HELICAL_BORE))
    return _first_messages(xy), _first_messages(xyz)


def test_every_plotted_path_reads_a_number_from_a_recording(bags):
    xy, xyz = bags
    for path in _message_paths(_layout()):
        topic, fields = path.split(".", 1)
        assert isinstance(_read(xyz[topic], fields), Real), path
        if fields.endswith("[2]"):  # the z series: the XY machine's messages hold two axes
            assert len(_read(xy[topic], fields[:-3])) == 2, path
        else:
            assert isinstance(_read(xy[topic], fields), Real), path
