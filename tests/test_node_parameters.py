"""The shipped parameter file and launch file describe the graph machine.yaml defines."""

import py_compile
from pathlib import Path

import yaml

from cnc_bringup.engine import Engine
from cnc_bringup.node_parameters import node_parameters, parameter_file_text
from cnc_core.config import load_config

CONFIG = Path(__file__).resolve().parents[1] / "src" / "cnc_bringup" / "config"


def test_shipped_nodes_yaml_is_generated_from_machine_yaml():
    config = load_config()
    start = Engine(config, "circle", config.default_strategy().name).interpolator.position_mm[0]
    expected = parameter_file_text(node_parameters(config, path="circle", start_mm=tuple(map(float, start))))
    assert (CONFIG / "nodes.yaml").read_text() == expected, "regenerate with: cnc params --output ..."


def test_parameters_carry_machine_yaml_values():
    config = load_config()
    params = yaml.safe_load(parameter_file_text(node_parameters(config, start_mm=(0.0, -35.0))))
    plant = params["plant"]["ros__parameters"]
    assert plant["axes"] == ["x", "y"]  # quoted in the file: rcl reads a bare y as a boolean
    assert plant["y.inertia_kg_m2"] == config.axis("y")["inertia_kg_m2"]
    assert plant["x.friction.static_negative_nm"] == config.axis("x")["friction"]["static_negative_nm"]
    offset = config.simulation["initial_offset_mm"]
    assert plant["y.initial_position_m"] == (-35.0 - offset) * 1e-3
    servo = params["/axis_x/servo"]["ros__parameters"]
    assert servo["kalman.disturbance_variance_v2"] == config.controller["kalman"]["disturbance_variance_v2"]
    assert servo["friction_compensation_alpha"] == config.axis("x")["friction_compensation_alpha"]
    assert params["monitor"]["ros__parameters"]["delay_steps"] == 2  # the ZPETC preview of Eq. 31
    text = parameter_file_text(node_parameters(config))
    assert '- "y"' in text


def test_launch_file_is_valid_python():
    py_compile.compile(str(CONFIG.parent / "launch" / "cnc.launch.py"), doraise=True)
