"""Axis servo design and runtime after Erkorkmaz & Altintas (2001): Kalman estimator, pole placement,
disturbance cancellation, ZPETC, friction feedforward.
"""
