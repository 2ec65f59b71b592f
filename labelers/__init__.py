"""hrcdata.labelers: (empty until its issue lands)."""
