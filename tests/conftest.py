"""Keeps the repository's root off sys.path: `python -m pytest` run there puts it first,
and its top-level `datasets/` folder (the package hrcdata.datasets) would then shadow
Hugging Face's `datasets` library for every test (issue 33). The tests' own folder stays
on the path (pytest's default import mode puts it there), so helper modules such as
mcap_builder still import by name."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:] = [entry for entry in sys.path if Path(entry or ".").resolve() != ROOT]
