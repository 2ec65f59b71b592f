"""hrcdata.calibration: (empty until its issue lands)."""
