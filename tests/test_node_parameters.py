"""The nodes' parameter file: generated from the schema alone, and the shipped config/nodes.yaml is it.

The file has one ``/**`` section holding every machine key (what every node declares) with
machine.yaml's values (read here with plain YAML), the strategy as the three controller switches, and
one section per node with that node's run parameters only. The shipped nodes.yaml is the file for the
circle with the default strategy, for nodes started by hand: the plant stops after the circle's ticks.
"""

import contextlib
import io
import math
import py_compile
from pathlib import Path

import pytest
import yaml

from cnc_bringup.cli import main
from cnc_core.config import default_config_path, machine_fields
from cnc_core.parameters import RUN_PARAMETERS

from repository import dotted_leaves

CONFIG = Path(__file__).resolve().parents[1] / "src" / "cnc_bringup" / "config"
MACHINE = yaml.safe_load(default_config_path().read_text())
NODES = {"plant": "plant", "/axis_x/servo": "servo", "/axis_y/servo": "servo"}
NODES |= {"interpolator": "interpolator", "monitor": "monitor", "recorder": "recorder"}


def _cnc_params(*args: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["params", *args]) == 0
    return out.getvalue()


def test_shipped_nodes_yaml_is_what_cnc_params_writes():
    expected = _cnc_params()
    assert (CONFIG / "nodes.yaml").read_text() == expected, (
        "regenerate with: cnc params --output src/cnc_bringup/config/nodes.yaml"
    )


def test_sections_come_from_the_schema():
    params = yaml.safe_load(_cnc_params())
    assert list(params) == ["/**", *NODES]
    for node, body in params.items():
        assert list(body) == ["ros__parameters"], node
    machine = params["/**"]["ros__parameters"]
    assert set(machine) == set(machine_fields(["x", "y"]))  # every machine key, nothing else
    for node, kind in NODES.items():
        values = params[node]["ros__parameters"]
        assert set(values) <= set(RUN_PARAMETERS[kind]), node  # only the node's own run parameters
        # rcl cannot type an empty list: only an empty default may be left out.
        assert {k for k, f in RUN_PARAMETERS[kind].items() if f.default != []} <= set(values), node


def test_machine_section_holds_machine_yaml():
    machine = yaml.safe_load(_cnc_params())["/**"]["ros__parameters"]
    assert machine["axis_names"] == ["x", "y"]  # strings: a bare y would be a YAML 1.1 boolean
    for key, value in dotted_leaves(MACHINE):
        assert machine[key] == value, key


def test_shipped_run_is_the_circle_to_its_end():
    params = yaml.safe_load((CONFIG / "nodes.yaml").read_text())
    plant = params["plant"]["ros__parameters"]
    # The circle (README): 3200 ticks; the plant then stops by itself.
    assert plant["ticks"] == 3200 and plant["seed"] == 0 and plant["clock_mode"] == "lockstep"
    # Two servos, the monitor and the recorder read /drive/feedback before tick 0.
    assert plant["wait_for_subscribers"] == 4
    # The table starts initial_offset_mm short of the circle's start (0, -35 mm), in metres.
    offset = MACHINE["simulation"]["initial_offset_mm"]
    assert plant["initial_positions_m"] == pytest.approx([-offset * 1e-3, (-35.0 - offset) * 1e-3], abs=1e-15)
    for axis in ("x", "y"):
        assert params[f"/axis_{axis}/servo"]["ros__parameters"]["axis"] == axis
    assert params["interpolator"]["ros__parameters"]["path"] == "circle"
    monitor = params["monitor"]["ros__parameters"]
    # The shipped controller has the ZPETC on, whose causal form needs 2 samples of preview (Eq. 31).
    assert monitor["path"] == "circle" and monitor["delay_steps"] == 2
    assert params["recorder"]["ros__parameters"]["output"] == "circle.mcap"
    switches = {
        k: params["/**"]["ros__parameters"][f"controller.{k}"] for k in ("zpetc", "friction_feedforward")
    }
    assert switches == {"zpetc": True, "friction_feedforward": True}


@pytest.mark.parametrize(
    ("strategy", "dc", "zpetc", "ffric", "delay"),
    [
        ("ppc", False, False, False, 0),
        ("ppc+dc", True, False, False, 0),
        ("zpetc+ppc+dc", True, True, False, 2),
        ("zpetc+ppc+dc+ffric", True, True, True, 2),
    ],
)
def test_strategy_travels_as_the_controller_switches(strategy, dc, zpetc, ffric, delay):
    params = yaml.safe_load(_cnc_params("--strategy", strategy, "--path", "diamond", "--seed", "7"))
    machine = params["/**"]["ros__parameters"]
    got = tuple(
        machine[f"controller.{k}"] for k in ("disturbance_cancellation", "zpetc", "friction_feedforward")
    )
    assert got == (dc, zpetc, ffric)
    assert params["monitor"]["ros__parameters"]["delay_steps"] == delay
    assert params["plant"]["ros__parameters"]["seed"] == 7
    assert params["recorder"]["ros__parameters"]["output"] == "diamond.mcap"
    # The diamond of Section 5 (side 49.497 mm) starts at its bottom vertex.
    y0 = -49.497 / math.sqrt(2) - MACHINE["simulation"]["initial_offset_mm"]
    assert params["plant"]["ros__parameters"]["initial_positions_m"][1] == pytest.approx(y0 * 1e-3, rel=1e-9)


def test_rcl_reads_the_file_with_the_right_types(tmp_path):
    """rcl's own parser (not PyYAML) reads every value with the type the schema gives it."""
    import rclpy
    from rclpy.node import Node

    context = rclpy.Context()
    rclpy.init(
        args=["--ros-args", "--params-file", str(CONFIG / "nodes.yaml")], context=context, domain_id=99
    )
    try:
        servo = Node(
            "servo",
            namespace="/axis_y",
            context=context,
            automatically_declare_parameters_from_overrides=True,
        )
        plant = Node("plant", context=context, automatically_declare_parameters_from_overrides=True)
        assert servo.get_parameter("axis").value == "y"
        assert servo.get_parameter("axis_names").value == ["x", "y"]
        assert servo.get_parameter("controller.zpetc").value is True
        assert servo.get_parameter("axes.y.inertia_kg_m2").value == MACHINE["axes"]["y"]["inertia_kg_m2"]
        assert plant.get_parameter("ticks").value == 3200
        assert plant.get_parameter("axes.x.dac_bits").value == 16
        assert len(plant.get_parameter("initial_positions_m").value) == 2
        assert plant.get_parameter("cutting.material").value == MACHINE["cutting"]["material"]
        servo.destroy_node()
        plant.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_params_options_reach_the_file(tmp_path):
    out = tmp_path / "wall.yaml"
    code = main(["params", "--clock", "wall", "--cutting", "--record", "/data/w.mcap", "--output", str(out)])
    assert code == 0
    params = yaml.safe_load(out.read_text())
    plant = params["plant"]["ros__parameters"]
    assert (plant["clock_mode"], plant["cutting"]) == ("wall", True)
    assert params["recorder"]["ros__parameters"]["output"] == "/data/w.mcap"


def test_launch_file_is_valid_python():
    py_compile.compile(str(CONFIG.parent / "launch" / "cnc.launch.py"), doraise=True)
