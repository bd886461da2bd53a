"""Full ros2msg definitions: layout as rosbag2 writes it, checked with rosbags' parser and mcap_ros2."""

from __future__ import annotations

import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from contour_monitor.message_definitions import (
    DEFINITION_DELIMITER,
    MessageDefinitionNotFoundError,
    _msg_text,
    full_message_definition,
    message_dependencies,
    normalize_type_name,
    package_share_directories,
    type_description_hash,
)

# type -> the nested types, in the order rosbag2 appends them (depth first, sorted names, each once)
EXPECTED_ORDER = {
    "sensor_msgs/msg/JointState": ["std_msgs/Header", "builtin_interfaces/Time"],
    "rosgraph_msgs/msg/Clock": ["builtin_interfaces/Time"],
    "std_msgs/msg/Float64MultiArray": ["std_msgs/MultiArrayLayout", "std_msgs/MultiArrayDimension"],
    "diagnostic_msgs/msg/DiagnosticArray": [
        "diagnostic_msgs/DiagnosticStatus",
        "diagnostic_msgs/KeyValue",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ],
    "geometry_msgs/msg/PointStamped": ["geometry_msgs/Point", "std_msgs/Header", "builtin_interfaces/Time"],
}

JAZZY = get_typestore(Stores.ROS2_JAZZY)


def _sections(text: str) -> list[tuple[str | None, str]]:
    """Split a full definition into (name, text) sections; the root has name None."""
    chunks = text.split(f"\n{DEFINITION_DELIMITER}\n")
    out: list[tuple[str | None, str]] = [(None, chunks[0])]
    for chunk in chunks[1:]:
        head, _, body = chunk.partition("\n")
        assert head.startswith("MSG: ")
        out.append((head[len("MSG: ") :], body))
    return out


def _fields(store, typename: str) -> list[tuple[str, object]]:
    return [(name, desc) for name, desc in store.get_msgdef(typename).fields]


def test_share_directory_found_without_ament_prefix_path(monkeypatch):
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    dirs = package_share_directories("sensor_msgs")
    assert dirs and (dirs[0] / "msg" / "JointState.msg").is_file()


@pytest.mark.parametrize("type_name", sorted(EXPECTED_ORDER))
def test_layout_matches_rosbag2(type_name):
    text = full_message_definition(type_name)
    sections = _sections(text)
    # Root: the type's own .msg text, verbatim.
    assert sections[0] == (None, _msg_text(type_name))
    # Nested types: in rosbag2's order, each once, each verbatim.
    assert [name for name, _ in sections[1:]] == EXPECTED_ORDER[type_name]
    for name, body in sections[1:]:
        assert body == _msg_text(normalize_type_name(name))
    # Exactly the delimiter rosbag2 writes: a newline, 80 '=', a newline, 'MSG: pkg/Type', a newline.
    assert text.count("=" * 80) == len(EXPECTED_ORDER[type_name])
    assert "=" * 81 not in text
    for name in EXPECTED_ORDER[type_name]:
        assert f"\n{'=' * 80}\nMSG: {name}\n" in text


def test_both_name_forms_accepted():
    assert full_message_definition("sensor_msgs/JointState") == full_message_definition(
        "sensor_msgs/msg/JointState"
    )


@pytest.mark.parametrize(
    "type_name",
    sorted(EXPECTED_ORDER)
    + [
        # bounded strings, bounded arrays, constants, default values, comments
        "type_description_interfaces/msg/IndividualTypeDescription",
        "shape_msgs/msg/SolidPrimitive",
        "rcl_interfaces/msg/ParameterDescriptor",
        "rcl_interfaces/msg/Log",
        "sensor_msgs/msg/BatteryState",
    ],
)
def test_rosbags_parser_reads_same_types_as_its_jazzy_store(type_name):
    types = get_types_from_msg(full_message_definition(type_name), type_name)
    assert type_name in types
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    for name in types:
        assert _fields(store, name) == _fields(JAZZY, name), name
        assert store.get_msgdef(name).cls.__annotations__ == JAZZY.get_msgdef(name).cls.__annotations__


def test_primitives_bounds_constants_and_defaults_are_not_dependencies():
    assert message_dependencies("shape_msgs/msg/SolidPrimitive") == [
        "geometry_msgs/Polygon"
    ]  # float64[<=3] dimensions, uint8 constants
    assert message_dependencies("rcl_interfaces/msg/Log") == ["builtin_interfaces/Time"]
    assert message_dependencies("builtin_interfaces/msg/Time") == []
    deps = message_dependencies("type_description_interfaces/msg/IndividualTypeDescription")
    assert deps == ["type_description_interfaces/Field"]  # unqualified name gets its package


def _decode(type_name: str, msg) -> object:
    schema = Schema(
        id=1, name=type_name, encoding="ros2msg", data=full_message_definition(type_name).encode()
    )
    decoder = DecoderFactory().decoder_for("cdr", schema)
    assert decoder is not None
    return decoder(serialize_message(msg))


def test_mcap_ros2_decodes_rclpy_messages_with_these_schemas():
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import Point, PointStamped
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

    stamp = Time(sec=3, nanosec=7_000_000)

    js = _decode(
        "sensor_msgs/msg/JointState",
        JointState(name=["x", "y"], position=[0.035, -0.001], velocity=[0.17, 0.0], effort=[1.5, -2.5]),
    )
    assert js.name == ["x", "y"] and list(js.position) == [0.035, -0.001]
    assert list(js.velocity) == [0.17, 0.0] and list(js.effort) == [1.5, -2.5]

    clock = _decode("rosgraph_msgs/msg/Clock", Clock(clock=stamp))
    assert (clock.clock.sec, clock.clock.nanosec) == (3, 7_000_000)

    arr = _decode(
        "std_msgs/msg/Float64MultiArray",
        Float64MultiArray(
            layout=MultiArrayLayout(dim=[MultiArrayDimension(label="axis", size=2, stride=2)], data_offset=1),
            data=[1.0, 2.0],
        ),
    )
    assert arr.layout.dim[0].label == "axis" and arr.layout.data_offset == 1 and list(arr.data) == [1.0, 2.0]

    diag = _decode(
        "diagnostic_msgs/msg/DiagnosticArray",
        DiagnosticArray(
            status=[
                DiagnosticStatus(
                    level=DiagnosticStatus.WARN,
                    name="axis_x",
                    message="deadline",
                    values=[KeyValue(key="misses", value="2")],
                )
            ]
        ),
    )
    status = diag.status[0]
    assert status.level == 1 and status.name == "axis_x" and status.values[0].value == "2"

    ps = _decode(
        "geometry_msgs/msg/PointStamped",
        PointStamped(point=Point(x=1.0, y=2.0, z=3.0)),
    )
    assert (ps.point.x, ps.point.y, ps.point.z) == (1.0, 2.0, 3.0)
    assert (ps.header.stamp.sec, ps.header.frame_id) == (0, "")


def test_unknown_type_raises_naming_it():
    with pytest.raises(MessageDefinitionNotFoundError, match="sensor_msgs/msg/NoSuchType"):
        full_message_definition("sensor_msgs/msg/NoSuchType")
    with pytest.raises(MessageDefinitionNotFoundError, match="no_such_pkg/msg/Thing"):
        full_message_definition("no_such_pkg/msg/Thing")
    # It is a ValueError as well, and malformed names are ValueErrors naming the input.
    with pytest.raises(ValueError, match="not a type"):
        full_message_definition("not a type")
    with pytest.raises(ValueError, match="sensor_msgs/srv/X"):
        full_message_definition("sensor_msgs/srv/X")


def test_type_description_hash():
    assert type_description_hash("sensor_msgs/msg/JointState").startswith("RIHS01_")
    assert type_description_hash("sensor_msgs/msg/JointState") != type_description_hash(
        "rosgraph_msgs/msg/Clock"
    )
    assert type_description_hash("sensor_msgs/msg/NoSuchType") == ""
