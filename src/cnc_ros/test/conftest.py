"""The tests of cnc_ros in one process: a ROS context of the test module's own ``DOMAIN``."""

import pytest
import rclpy
from rclpy.context import Context


@pytest.fixture
def context(monkeypatch, request):
    """An initialised rclpy context on the module's ``DOMAIN``, localhost discovery; shut down after."""
    domain = request.module.DOMAIN
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
