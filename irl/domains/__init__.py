"""Registered tabular domains."""
