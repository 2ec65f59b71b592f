"""Add (or replace) the step models of the grammar decoder in existing SA-Net labeler weights.

    .venv/bin/python tools/add_step_models.py WEIGHTS TRAINING_RECORDINGS... [--out W2]

`hrcdata labeler train` writes each agent's step model (`labelers.decoding`) beside
the networks, estimated from the training recordings' ground truth. Weights trained
before the decoder existed lack it; this estimates it from the recordings they were
trained on (the command in `labelers/sanet_labeler.py`) and writes the weights again
with it, the networks untouched.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hrcdata.fileio import read_weights_document, write_weights_document
from hrcdata.labelers.sanet import WEIGHTS_FORMAT
from hrcdata.labelers.sanet_training import estimate_step_models


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("weights", type=Path)
    parser.add_argument("recordings", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    doc = read_weights_document(args.weights, WEIGHTS_FORMAT, "labeler weights", "hrcdata labeler train")
    doc["step_models"] = estimate_step_models(args.recordings, tuple(doc["state_dicts"]))
    write_weights_document(args.out or args.weights, doc)
    print(f"wrote {args.out or args.weights}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
