"""The plant from the shipped machine.yaml: the paper's axes, initial positions from metres, cutting axes."""

import pytest

from cnc_core.config import load_config
from drive_plant_sim.build import drive_parameters, drive_plant, initial_positions_mm
from drive_plant_sim.cutting import CuttingForceModel
from drive_plant_sim.drive import DrivePlant

from .conftest import X_AXIS, Y_AXIS


def test_shipped_machine_is_the_papers_two_axes():
    config = load_config()
    assert drive_parameters(config, "x") == X_AXIS
    assert drive_parameters(config, "y") == Y_AXIS
    plant = drive_plant(config, ("x", "y"), seed=0, cutting=True)
    assert plant.axis_names == ("x", "y") and plant.cutting_axes == ("x", "y")
    assert plant["x"].substeps == config.simulation["plant_substeps"]


def test_initial_positions_from_metres_in_axis_order():
    assert initial_positions_mm(("x", "y"), []) == {"x": 0.0, "y": 0.0}
    assert initial_positions_mm(("x", "y"), [0.0123, -0.035]) == {"x": 0.0123 * 1e3, "y": -0.035 * 1e3}
    with pytest.raises(ValueError, match=r"initial_positions_m: 1 value\(s\) for the 2 axes x, y"):
        initial_positions_mm(("x", "y"), [0.01])


def test_cutting_needs_the_two_axes_of_the_feed_plane():
    axes = {"x": X_AXIS, "y": Y_AXIS, "z": X_AXIS}
    with pytest.raises(ValueError, match="two axes of the feed plane"):
        DrivePlant(axes, 1e-3, 0, cutting=CuttingForceModel(), cutting_axes=("x", "y", "z"))
    with pytest.raises(ValueError, match="'w' is not a plant axis"):
        DrivePlant(axes, 1e-3, 0, cutting=CuttingForceModel(), cutting_axes=("x", "w"))
