"""What a node waits for, said every few seconds: the inputs that have no publisher yet.

A node started by hand without one of its peers otherwise sits silent (issue #8); this names the
missing topics in the log every :data:`PEER_REPORT_PERIOD_S` for as long as any is missing.
"""

from __future__ import annotations

from collections.abc import Sequence

from rclpy.node import Node
from rclpy.subscription import Subscription
from rclpy.timer import Timer

__all__ = ["PEER_REPORT_PERIOD_S", "missing_publishers", "report_missing_publishers"]

#: Seconds between two reports of the missing publishers.
PEER_REPORT_PERIOD_S = 3.0


def missing_publishers(subscriptions: Sequence[Subscription]) -> list[str]:
    """The topics of ``subscriptions`` that no publisher matches, in the given order."""
    return [s.topic_name for s in subscriptions if s.get_publisher_count() == 0]


def report_missing_publishers(
    node: Node, subscriptions: Sequence[Subscription], period_s: float = PEER_REPORT_PERIOD_S
) -> Timer:
    """Log, every ``period_s`` while one is missing, which of ``subscriptions`` have no publisher."""

    def report() -> None:
        missing = missing_publishers(subscriptions)
        if missing:
            node.get_logger().info(f"waiting for a publisher of {', '.join(missing)}")

    return node.create_timer(period_s, report)
