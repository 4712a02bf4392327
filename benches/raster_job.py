#!/usr/bin/env python3
"""A raster engraving of a W x H mm box (serpentine lines at a pitch), for comparing a vector
job's time with the raster job a user would otherwise run: `sld estimate` times both.

usage: raster_job.py WIDTH_MM HEIGHT_MM PITCH_MM FEED_MM_MIN > raster.gcode
"""
import sys

w, h, pitch, feed = (float(a) for a in sys.argv[1:5])
print("G21 G90 G94\nM4 S0")
y, row = 0.0, 0
while y <= h + 1e-9:
    x0, x1 = (0.0, w) if row % 2 == 0 else (w, 0.0)
    print(f"G0 X{x0:.3f} Y{y:.3f}")
    print(f"G1 X{x1:.3f} F{feed:.0f} S800")
    y += pitch
    row += 1
print("M5\nG0 X0 Y0")
