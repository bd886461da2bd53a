"""The plant's managed (lifecycle) states and enable requests, without rclpy.

The plant node is a lifecycle node, as ros2_control's hardware components are; what each transition
does to the drives and to the enable latch (:mod:`drive_plant_sim.enable`) is decided here, so that the
node's callbacks only log, publish and answer:

*configure*
    Build the drives from the machine configuration (refused once tick 0 went out: a run does not
    start twice in one process).
*activate*
    Enable the amplifiers (refused while the latch holds an e-stop or a fault); tick 0 may go out.
*deactivate*
    Disable the amplifiers without latching (the axes coast, the ticks go on); a new activate turns
    them on again.
*cleanup*
    Drop the drives (refused while a run is ticking).
*shutdown*
    Amplifiers off.

An enable request (``~/estop``, ``~/reset``, ``~/start``, a servo's trip, the plant's own fault) goes
to the latch; ``start`` needs the active state, and before *configure* there are no drives to switch.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from drive_plant_sim.enable import EnableLatch, switch_amplifiers

if TYPE_CHECKING:
    from drive_plant_sim.drive import DrivePlant

__all__ = ["PlantLifecycle"]


class PlantLifecycle:
    """The drives, the enable latch and the active flag of the plant node.

    Parameters
    ----------
    build
        Builds the drives from the configuration (may raise ValueError: configure then fails with it).
    """

    def __init__(self, build: Callable[[], DrivePlant]) -> None:
        self._build = build
        self.plant: DrivePlant | None = None  #: the drives, from configure to cleanup
        self.drives: list = []  #: the plant's axes in stepping order (what a tick publishes)
        self.enable = EnableLatch()  #: ready: activate turns the amplifiers on
        self.active = False  #: tick 0 may go out, the amplifiers may drive

    def configure(self, started: bool) -> str | None:
        """Build the drives; why not, or None. ``started``: tick 0 already went out."""
        if started:
            return "configure after tick 0: a run cannot start again in this process"
        try:
            plant = self._build()
        except ValueError as exc:
            return f"configure failed: {exc}"
        self.plant, self.drives = plant, [plant[a] for a in plant.axis_names]
        return None

    def activate(self) -> tuple[str | None, str | None]:
        """Amplifiers on: (why refused or None, what changed or None)."""
        problem, change = switch_amplifiers(self.enable, self.plant, "start")
        if problem:
            return f"activate refused: {problem}", None
        self.active = True
        return None, change

    def deactivate(self) -> str | None:
        """Amplifiers off, unlatched; what changed, or None."""
        self.active = False
        return switch_amplifiers(self.enable, self.plant, "stop")[1]

    def cleanup(self, ticking: bool) -> str | None:
        """Drop the drives; why not (``ticking``: a run is under way), or None."""
        if ticking:
            return "cleanup refused during a run (deactivate keeps the ticks going)"
        self.plant, self.drives = None, []
        return None

    def shutdown(self) -> None:
        """Amplifiers off."""
        if self.plant is not None and self.enable.amplifiers_enabled:
            switch_amplifiers(self.enable, self.plant, "stop")
        self.active = False

    def tick_signals(self) -> tuple[list[float], list[float], list[float], list[float], list[float]]:
        """What a tick publishes, per axis in stepping order: the encoder position (m) and tachometer
        (rad/s) of the feedback; the true position (m), velocity (rad/s) and disturbance torque (N·m)."""
        drives = self.drives
        return (
            [d.measured_position_mm * 1e-3 for d in drives],
            [d.measured_velocity_rad_s for d in drives],
            [d.true_position_mm * 1e-3 for d in drives],
            [d.true_velocity_rad_s for d in drives],
            [d.disturbance_torque_nm for d in drives],
        )

    def request(self, event: str) -> tuple[str | None, str | None]:
        """An enable request (:data:`drive_plant_sim.enable.SERVICES`' events, or ``fault``):
        (why refused or None, what changed or None)."""
        if event == "start" and not self.active:
            return "the plant is not active (lifecycle): activate it", None
        if self.plant is None:  # not configured: no drives to switch, the latch only
            return self.enable.apply(event)[0], None
        return switch_amplifiers(self.enable, self.plant, event)
