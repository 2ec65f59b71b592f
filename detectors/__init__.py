"""hrcdata.detectors: (empty until its issue lands)."""
