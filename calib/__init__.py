"""calib: calibration of the node cameras (in air and in water) and the LED geometry.

Imports camchain's camera model; camchain's core never imports calib.
"""
