"""Recordings -> trajectory datasets: perception, labelling and the step rule of each
recording, in parallel, into the dataset format (`hrcdata extract`, the demo and the
benchmarks call this). It sits above `perception`, `labelers` and `datasets`, which
know nothing of each other's orchestration.

- `pipeline`: what runs on each recording (`Pipeline`, `PipelineOptions`, the rig it
  is read with), `extract_episode`, `extract_batch` (processes or Dask, `--resume`);
- `episodes`: one recording's steps (`EpisodeSteps`), their ground truth and scores
  (`step_accuracy`, `decision_recall`), a batch as a dataset (`to_dataset`).
"""

from hrcdata.extraction.episodes import (  # noqa: F401
    LABELERS, STEP_ALIGNMENT, EpisodeSteps, ExtractConfig, decision_recall, groundtruth_episode, load_episode,
    save_episode, sha256_file, step_accuracy, steps_of_labels, to_dataset,
)
from hrcdata.extraction.pipeline import (  # noqa: F401
    BatchExtract, Labeler, Perception, Pipeline, PipelineOptions, extract_batch, extract_episode,
)
