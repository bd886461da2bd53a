"""Each running node declares exactly the schema's parameters, with the schema's descriptors and defaults.

The five node executables are started as processes with no parameter file, so that what they declare
shows its defaults, and are asked over their ROS parameter services (``list_parameters``,
``describe_parameters``, ``get_parameter_types``, ``get_parameters``) what they declared. Against
:mod:`cnc_core.parameters` and :func:`cnc_ros.parameters.descriptor`:

1. the declared names are exactly :func:`~cnc_core.parameters.node_fields` of the kind and the shipped
   axes, plus the parameters rclpy declares by itself (read from a bare node of this process): no
   parameter declared by hand, none left out;
2. every descriptor equals the generated one (type, description, constraints, range, read-only): this
   catches a default whose Python type makes rclpy retype the parameter, too;
3. every value is the default of :func:`~cnc_core.parameters.node_defaults` with the shipped machine.yaml,
   with the ROS type of the schema; an empty-list default is declared by type and reads back NOT_SET.

That the shipped config/nodes.yaml holds only the schema's names (its ``/**`` section every machine key
with machine.yaml's values, each node section a subset of its run parameters) is checked by
tests/test_node_parameters.py; here, beside it, rcl's own parser must give every value of the file the
ROS type the schema declares, else a node started with the file would refuse it.

All node processes run on this file's ROS_DOMAIN_ID (101) with localhost discovery and are stopped by
the harness; none may be left.
"""

from __future__ import annotations

import array
import pprint
import time
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import DescribeParameters, GetParameters, GetParameterTypes, ListParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from cnc_core.config import load_config
from cnc_core.parameters import NODE_KINDS, is_read_only, node_defaults, node_fields
from cnc_ros.harness import NodeGraph, domain_processes
from cnc_ros.parameters import descriptor

DOMAIN = 101
NODES_YAML = Path(__file__).resolve().parents[1] / "src" / "cnc_bringup" / "config" / "nodes.yaml"
#: Each node kind: its fully qualified name and its extra arguments (the servo's axis from its namespace).
NODES = {
    "plant": ("/plant", ()),
    "servo": ("/axis_x/servo", ("-r", "__ns:=/axis_x")),
    "interpolator": ("/interpolator", ()),
    "monitor": ("/monitor", ()),
    "recorder": ("/recorder", ()),
}
#: Start-up of five Python node processes at once on a busy two-core machine (generous).
START_TIMEOUT_S = 120.0
CALL_TIMEOUT_S = 30.0
#: How long the stopped processes may take to disappear from /proc.
GONE_TIMEOUT_S = 20.0


def _plain(value):
    """A message as nested dicts and lists, so that a mismatch shows field by field."""
    if hasattr(value, "get_fields_and_field_types"):
        return {f: _plain(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if isinstance(value, list | tuple | array.array):
        return [_plain(v) for v in value]
    return value


def _ask(g: NodeGraph, fqn: str) -> dict:
    """The node's declared names, and each one's descriptor, type and value, from its parameter services.

    A parameter declared by type and never set has the type NOT_SET and no value: rclpy answers a
    ``get_parameters`` naming one with no values at all, so only the set ones are asked for.
    """

    def call(srv, service: str, request):
        return g.call(srv, f"{fqn}/{service}", request, CALL_TIMEOUT_S)

    names = list(call(ListParameters, "list_parameters", ListParameters.Request(depth=0)).result.names)
    descriptors = call(DescribeParameters, "describe_parameters", DescribeParameters.Request(names=names))
    types = call(GetParameterTypes, "get_parameter_types", GetParameterTypes.Request(names=names)).types
    assert len(descriptors.descriptors) == len(types) == len(names), fqn
    types = dict(zip(names, types, strict=True))
    is_set = [n for n in names if types[n] != ParameterType.PARAMETER_NOT_SET]
    values = call(GetParameters, "get_parameters", GetParameters.Request(names=is_set)).values
    assert len(values) == len(is_set), fqn
    return {
        "names": names,
        "descriptors": dict(zip(names, descriptors.descriptors, strict=True)),
        "types": types,
        "values": dict(zip(is_set, values, strict=True)),
    }


_SERVICES = (
    (ListParameters, "list_parameters"),
    (DescribeParameters, "describe_parameters"),
    (GetParameterTypes, "get_parameter_types"),
    (GetParameters, "get_parameters"),
)


@pytest.fixture(scope="module")
def declared(tmp_path_factory):
    """What every node declared, asked of the five nodes running at once; the processes stopped after."""
    tmp = tmp_path_factory.mktemp("nodes")
    g = NodeGraph(DOMAIN, tmp)
    answers: dict[str, dict] = {}
    try:
        # A bare node of this process: what rclpy declares by itself.
        builtins = set(g.node.list_parameters([], 0).names)
        with pytest.MonkeyPatch.context() as mp:
            mp.chdir(tmp)  # the recorder writes its output file into its working directory
            procs = {kind: g.start(kind, *args) for kind, (_, args) in NODES.items()}
        clients = {
            kind: [g.node.create_client(srv, f"{fqn}/{name}") for srv, name in _SERVICES]
            for kind, (fqn, _) in NODES.items()
        }

        def missing() -> list[str]:
            return [kind for kind, cs in clients.items() if not all(c.service_is_ready() for c in cs)]

        def exited() -> list[str]:
            return [kind for kind, proc in procs.items() if proc.poll() is not None]

        # A node that exits (refusing its parameters) will never answer: fail at once, with its output.
        if not g.spin_until(lambda: not missing() or exited(), START_TIMEOUT_S) or exited():
            logs = "\n".join(
                f"--- {k} (exit code {procs[k].poll()}):\n{procs[k].tail()}" for k in {*missing(), *exited()}
            )
            pytest.fail(f"no parameter services from {missing()}, exited: {exited()}\n{logs}")
        for kind, (fqn, _) in NODES.items():
            answers[kind] = _ask(g, fqn)
    finally:
        g.close()
    # The harness has waited for every process it started; a child of one would still show here.
    deadline = time.monotonic() + GONE_TIMEOUT_S
    while (left := domain_processes(DOMAIN)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return {"builtins": builtins, "nodes": answers, "left": left}


@pytest.mark.slow
@pytest.mark.parametrize("kind", NODE_KINDS)
def test_declares_exactly_the_schema(declared, kind):
    names = declared["nodes"][kind]["names"]
    schema = set(node_fields(kind, load_config().axis_names))
    builtins = declared["builtins"]
    # rclpy's own parameters (use_sim_time at least) are none of the schema's, or they would hide them.
    assert "use_sim_time" in builtins and not builtins & schema, sorted(builtins)
    assert len(names) == len(set(names)), kind
    expected = schema | builtins
    undeclared, extra = sorted(expected - set(names)), sorted(set(names) - expected)
    assert not undeclared and not extra, (
        f"{kind}: not declared: {undeclared}; declared, but not the schema's (nor rclpy's): {extra}"
    )


@pytest.mark.slow
@pytest.mark.parametrize("kind", NODE_KINDS)
def test_descriptors_are_generated_from_the_schema(declared, kind):
    got = declared["nodes"][kind]["descriptors"]
    wrong = {}
    for name, field in node_fields(kind, load_config().axis_names).items():
        if name not in got:
            continue  # test_declares_exactly_the_schema names it
        expected = _plain(descriptor(name, field, is_read_only(kind, name, field)))
        actual = _plain(got[name])
        differ = {
            key: {"declared": actual[key], "schema": value}
            for key, value in expected.items()
            if actual[key] != value
        }
        if differ:
            wrong[name] = differ
    assert not wrong, (
        f"{kind}: descriptor fields that differ from the schema's\n{pprint.pformat(wrong, width=110)}"
    )


@pytest.mark.slow
@pytest.mark.parametrize("kind", NODE_KINDS)
def test_values_are_the_defaults(declared, kind):
    answer = declared["nodes"][kind]
    defaults = node_defaults(kind, load_config())
    wrong = {}
    for name, field in node_fields(kind, load_config().axis_names).items():
        if name not in answer["types"]:
            continue  # test_declares_exactly_the_schema names it
        if defaults[name] == []:
            # Declared by type (rclpy cannot type []): NOT_SET, no value, until a file or -p gives one.
            expected = (ParameterType.PARAMETER_NOT_SET, None)
        else:
            expected = (descriptor(name, field, False).type, defaults[name])
        value = answer["values"].get(name)
        if value is None:
            actual = (answer["types"][name], None)
        else:
            actual = (value.type, _plain(parameter_value_to_python(value)))
        if actual != expected:
            wrong[name] = {"declared": actual, "schema": expected}
    assert not wrong, (
        f"{kind}: (ROS type, value) declared, and the schema's\n{pprint.pformat(wrong, width=110)}"
    )


@pytest.mark.slow
def test_no_node_process_is_left(declared):
    assert declared["left"] == []


def test_shipped_nodes_yaml_reads_with_the_schema_types():
    axes = load_config().axis_names
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "--params-file", str(NODES_YAML)], context=context, domain_id=DOMAIN)
    wrong = {}
    try:
        sections = {"/plant": "plant", "/interpolator": "interpolator", "/monitor": "monitor"}
        sections |= {"/recorder": "recorder", **{f"/axis_{a}/servo": "servo" for a in axes}}
        for fqn, kind in sections.items():
            namespace, _, name = fqn.rpartition("/")
            node = Node(
                name,
                namespace=namespace or "/",
                context=context,
                automatically_declare_parameters_from_overrides=True,
            )
            fields = node_fields(kind, axes)
            for p in node.get_parameters(node.list_parameters([], 0).names):
                # Which names the file may hold is tests/test_node_parameters.py's; here their types.
                if p.name in fields:
                    schema_type = descriptor(p.name, fields[p.name], False).type
                    if p.type_.value != schema_type:
                        wrong[f"{fqn} {p.name}"] = (p.type_.value, schema_type)
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    assert not wrong, (
        f"(rcl's type, the schema's type) of values of nodes.yaml\n{pprint.pformat(wrong, width=110)}"
    )
