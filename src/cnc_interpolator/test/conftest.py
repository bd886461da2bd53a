"""What the interpolator's tests share: the limits of Section 5 of the paper at Ts = 1 ms."""

from cnc_interpolator.interpolator import InterpolatorSettings

# Section 5 (and machine.yaml's trajectory block): feed, tangential acceleration, jerk; Ts.
F, A, J = 170.0, 2000.0, 50000.0
TS = 0.001
SETTINGS = InterpolatorSettings(
    sample_period_s=TS,
    feed_mm_s=F,
    acceleration_mm_s2=A,
    jerk_mm_s3=J,
    corner_stop_angle_deg=5.0,  # machine.yaml: the diamond's 90° corners come to rest
    dwell_before_s=0.05,  # rests of 50 and 100 ticks around the motion, short to keep the tests fast
    dwell_after_s=0.1,
)
