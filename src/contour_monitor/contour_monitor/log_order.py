"""The recorder's log times and write order, without ROS: the same messages give the same file.

Messages reach the recorder in an order that depends on the middleware's scheduling (each subscription
is taken in turn, and the topics' publishers run in different processes). :class:`LogOrder` gives each
message its log time in simulated time and writes them in order of (log time, channel, arrival) once
the clock is ``window_ns`` past them (a message that arrives later than that, of a topic that lags, at
once), so two runs that publish the same messages, in time, write the same file:

- a message whose payload starts with a stamp (a ``std_msgs/Header`` first, see
  :func:`cnc_ros.canonical.starts_with_stamp`) is logged at that stamp; a negative stamp at the clock;
- ``/clock`` at its value, which also advances the clock; so does a message of a topic published at its
  own tick (the recorder's per-tick topics), through :meth:`LogOrder.clock` as well, so that what arrived
  is written even while ``/clock`` itself is late;
- any other message (``/cnc/program_info``, ``/rosout`` ...) at the latest clock value (0 before the
  first).

No wall-clock time is involved. Nothing here imports rclpy.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable

__all__ = ["LogOrder"]


class LogOrder:
    """Buffer of messages, written in (log time, channel order, arrival) order once the clock has passed.

    Parameters
    ----------
    write
        Called as ``write(topic, payload, log_time_ns)`` for each message, in order.
    window_ns
        A message is written once the clock is this far past its log time (and all at :meth:`flush`).
    check_every_ns
        The buffer is checked for what can be written at most once per this much clock time.
    """

    def __init__(self, write: Callable[..., None], window_ns: int, check_every_ns: int) -> None:
        self._write = write
        self.window_ns = int(window_ns)
        self._check_every_ns = int(check_every_ns)
        self._next_check_ns = 0
        self.clock_ns = 0  #: the latest /clock value (ns)
        self._heap: list[tuple[int, int, int, str, bytes, int | None]] = []
        self._arrival = 0
        self._written_to_ns = -1  #: every message logged before this has been written

    def clock(self, t_ns: int, order: int, topic: str, data: bytes, sequence: int | None = None) -> None:
        """A ``/clock`` message of value ``t_ns`` (or one of a topic published at its own tick, stamped
        ``t_ns``): logged at it, and the clock advances to it. ``sequence``, when given, is written
        with it (the recorder's order of arrival on the topic)."""
        if t_ns < 0:
            t_ns = self.clock_ns
        elif t_ns > self.clock_ns:
            self.clock_ns = t_ns
        if t_ns >= self._next_check_ns:
            self._next_check_ns = t_ns + self._check_every_ns
            self.flush(t_ns - self.window_ns)
        self._push(t_ns, order, topic, data, sequence)

    def stamped(self, t_ns: int, order: int, topic: str, data: bytes, sequence: int | None = None) -> None:
        """A message stamped ``t_ns`` (logged at the clock if negative)."""
        self._push(t_ns if t_ns >= 0 else self.clock_ns, order, topic, data, sequence)

    def unstamped(self, order: int, topic: str, data: bytes, sequence: int | None = None) -> None:
        """A message without a stamp: logged at the latest clock value."""
        self._push(self.clock_ns, order, topic, data, sequence)

    def _push(self, t_ns: int, order: int, topic: str, data: bytes, sequence: int | None) -> None:
        if t_ns < self._written_to_ns:
            # Late (its topic lags the clock): holding it back would order nothing, only risk it.
            self._emit(topic, data, t_ns, sequence)
            return
        self._arrival += 1
        heapq.heappush(self._heap, (t_ns, order, self._arrival, topic, data, sequence))

    def _emit(self, topic: str, data: bytes, t_ns: int, sequence: int | None) -> None:
        if sequence is None:
            self._write(topic, data, t_ns)
        else:
            self._write(topic, data, t_ns, sequence=sequence)

    def flush(self, up_to_ns: int | None = None) -> None:
        """Write the buffered messages logged at or before ``up_to_ns`` (all when None), in order."""
        if up_to_ns is not None:
            self._written_to_ns = max(self._written_to_ns, up_to_ns)
        heap, emit, pop = self._heap, self._emit, heapq.heappop
        while heap and (up_to_ns is None or heap[0][0] <= up_to_ns):
            t, _, _, topic, data, sequence = pop(heap)
            emit(topic, data, t, sequence)

    def __len__(self) -> int:
        """Messages buffered, not yet written."""
        return len(self._heap)
