"""The `hrcdata` command line: one verb per job.

Verbs are imported lazily (each lives in its own module here), so `hrcdata --help`
starts without importing torch or PyBullet. Every `HrcdataError` raised below a verb
is printed as one line on stderr and turns into a non-zero exit; anything else is a
bug and keeps its traceback.
"""

from __future__ import annotations

import importlib
import signal
import sys

import click

from hrcdata import __version__
from hrcdata.errors import HrcdataError, Interrupted
from hrcdata.interrupts import EXIT_SIGTERM, exit_on_sigterm

# verb -> "module:attribute" of its click command; `hrcdata --help` lists them in order.
VERBS = {
    "demo": ("hrcdata.cli.demo:demo", "Record a few episodes, extract, train and report, on a small built-in default."),
    "record": ("hrcdata.cli.record:record", "Simulate a cell and write rosbag2-compatible MCAP recordings."),
    "perceive": ("hrcdata.cli.perceive:perceive", "Detect, track and localise objects in recordings (tracks.parquet)."),
    "extract": ("hrcdata.cli.extract:extract", "Turn recordings into a trajectory dataset: perceive, label, collapse to steps."),
    "expert": ("hrcdata.cli.expert:expert", "Write expert demonstrations of a task as a trajectory dataset."),
    "train": ("hrcdata.cli.train_team:train", "Train an IRL learner on a trajectory dataset."),
    "info": ("hrcdata.cli.datasets:info", "Show what a trajectory dataset holds: counts, occlusion, noise, provenance."),
    "obs-model": ("hrcdata.cli.datasets:obs_model", "Estimate a dataset's observation model from its ground truth."),
    "degrade": ("hrcdata.cli.datasets:degrade", "Copy a dataset with more occlusion and noise (controlled experiments)."),
    "export": ("hrcdata.cli.export:export", "Write a dataset for other learners: Minari, imitation or Hugging Face datasets."),
    "inspect": ("hrcdata.cli.inspect:inspect", "Show a recording, its tracks and a dataset's labels in rerun (.rrd or viewer)."),
    "detector": ("hrcdata.cli.detector:detector", "Train and evaluate the object detectors (onions, glove) on recordings."),
    "labeler": ("hrcdata.cli.labeler:labeler", "Train and evaluate the SA-Net-style state-action labeler."),
    "calibrate": ("hrcdata.cli.calibrate:calibrate", "Hand-eye calibration from pose pairs or a calibration recording (YAML out)."),
    "experiment": ("hrcdata.cli.experiment:experiment", "Reproduce the thesis's experiments (CSV + PNG)."),
    "evaluate": ("hrcdata.cli.evaluate:evaluate", "Evaluate a learned model where it acts (closed loop in the sorting or the assembly cell)."),
}


class LazyGroup(click.Group):
    def list_commands(self, ctx):
        return list(VERBS)

    def get_command(self, ctx, name):
        if name not in VERBS:
            return None
        module_name, attr = VERBS[name][0].split(":")
        return getattr(importlib.import_module(module_name), attr)

    def format_commands(self, ctx, formatter):
        # Short help from VERBS, so listing verbs does not import them.
        with formatter.section("Commands"):
            formatter.write_dl([(name, help_) for name, (_, help_) in VERBS.items()])


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="hrcdata")
def cli():
    """hrcdata: RGB-D recordings of human-robot collaboration in, noisy and occluded
    state-action trajectory datasets and inverse-RL models out."""


def main(argv: list[str] | None = None) -> int:
    """Console entry point: runs the CLI and maps user errors to one line + exit code.

    SIGTERM and Ctrl-C unwind normally, so atomic writers remove their temporary
    files: nothing half-written is left behind (exit 143 / 130)."""
    previous_sigterm = exit_on_sigterm()
    try:
        # A verb may return an int: its exit code (a batch that skipped bad files).
        rv = cli.main(args=argv, prog_name="hrcdata", standalone_mode=False)
    except Interrupted as stop:
        click.echo(f"hrcdata: {stop}", err=True)
        return stop.exit_code
    except HrcdataError as err:
        click.echo(f"hrcdata: error: {err}", err=True)
        return err.exit_code
    except click.exceptions.Abort:
        click.echo("hrcdata: aborted", err=True)
        return 130
    except click.ClickException as err:
        err.show()
        return err.exit_code
    except KeyboardInterrupt:
        click.echo("hrcdata: interrupted; outputs being written were removed", err=True)
        return 130
    except SystemExit as stop:
        if stop.code != EXIT_SIGTERM:
            raise
        click.echo("hrcdata: terminated (SIGTERM); outputs being written were removed", err=True)
        return EXIT_SIGTERM
    finally:
        if previous_sigterm is not None:
            signal.signal(signal.SIGTERM, previous_sigterm)
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":
    sys.exit(main())
