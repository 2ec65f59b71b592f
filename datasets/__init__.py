"""hrcdata.datasets: the trajectory dataset format, building, degradation, observation models."""
