"""The interpolator built from a machine configuration: the schema's values, no defaults of its own."""

import dataclasses
import math

import pytest
import yaml

from cnc_core.config import apply_overrides, default_config_path, load_config
from cnc_interpolator.build import build_interpolator, interpolator_settings, load_path
from cnc_interpolator.interpolator import InterpolatorSettings


def test_settings_have_no_defaults_that_could_contradict_the_configuration():
    # Issue #8: InterpolatorSettings held dwells of 0.05/0.1 s against the machine's 0.88/0.9 s.
    defaults = {
        f.name for f in dataclasses.fields(InterpolatorSettings) if f.default is not dataclasses.MISSING
    }
    assert defaults == {"split_at_feed_change"}  # a G-code reading choice, not a configuration key


def test_settings_are_the_shipped_machine_yaml():
    raw = yaml.safe_load(default_config_path().read_text())
    st = interpolator_settings(load_config())
    assert st.sample_period_s == raw["sample_period_s"]
    for key in ("feed_mm_s", "acceleration_mm_s2", "jerk_mm_s3", "corner_stop_angle_deg"):
        assert getattr(st, key) == raw["trajectory"][key], key
    assert (st.dwell_before_s, st.dwell_after_s) == (
        raw["simulation"]["dwell_before_s"],
        raw["simulation"]["dwell_after_s"],
    )


def test_overrides_reach_the_interpolator():
    config = apply_overrides(
        load_config(), ["simulation.dwell_before_s=0.1", "simulation.record_before_s=0.1"]
    )
    assert build_interpolator("circle", config).motion_start_tick == 100  # 0.1 s at Ts = 1 ms


def test_load_path(tmp_path):
    config = load_config()
    toolpath, feeds = load_path("circle", config)
    assert feeds is None and toolpath.length == pytest.approx(2 * math.pi * 35.0)  # Section 5's circle
    program = tmp_path / "move.ngc"
    program.write_text("G21 G90\nG0 X10 Y0\nG1 X20 F600\n")
    toolpath, feeds = load_path(str(program), config)
    assert feeds == (config.trajectory["feed_mm_s"], 10.0)  # the rapid at the feed limit; F600 mm/min
    with pytest.raises(OSError):
        load_path(str(tmp_path / "missing.ngc"), config)
