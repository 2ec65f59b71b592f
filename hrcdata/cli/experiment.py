"""`hrcdata experiment occlusion --domain {forest,sorting} [--occlusion-mode {random,block,cover}] --out DIR`:
the thesis's Fig. 5.3 (forest) and Fig. 5.6 (sorting) as CSV + PNG."""

from __future__ import annotations

from pathlib import Path

import click

from hrcdata.cli.options import (executor_options, jobs_option, make_executor, overwrite_option, quiet_option,
                                 resolve_jobs_for_cli)
from hrcdata.irl.experiments import experiment_domains


@click.group("experiment")
def experiment():
    """Reproduce the thesis's experiments (CSV + PNG)."""


@experiment.command("occlusion")
@click.option("--domain", type=click.Choice(experiment_domains()), required=True,
              help="forest (thesis 5.4.1) or the single-agent sorting MDP (5.4.2; sorting is its alias).")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("experiments"), show_default=True,
              help="Folder for the CSVs and PNGs (it may hold other results; this run's files are refused "
                   "unless --overwrite).")
@overwrite_option("this run's result files in --out")
@click.option("--batches", type=int, default=10, show_default=True, help="Datasets per condition (the thesis: 10).")
@jobs_option
@executor_options
@click.option("--quick", is_flag=True, help="Two occlusion and two noise levels only.")
@click.option("--methods", default="mmap-birl,hidden-data-em,map-birl", show_default=True,
              help="Comma-separated learners.")
@click.option("--noise-panel/--no-noise-panel", default=None,
              help="Also run ILE vs noise without occlusion (default: forest only).")
@click.option("--occlusion-mode", type=click.Choice(["random", "block", "cover"]), default="random",
              show_default=True,
              help="random steps, one contiguous block per trajectory, or state-dependent (the domain's cover states).")
@click.option("--true-weights", default=None, metavar="W1,W2,...",
              help="The demonstrator's reward weights instead of the domain's (a sensitivity study), "
                   "e.g. forest -0.5,-1,0.1 as the thesis's text gives them.")
@click.option("--seed", type=int, default=0, show_default=True)
@quiet_option
def occlusion(domain, out, overwrite, batches, jobs, executor, scheduler, quick, methods, noise_panel, occlusion_mode, true_weights, seed,
              quiet):
    """ILE vs occlusion (0% and 30% noise), ILE vs noise, and run time vs occlusion.

    ILE = Σ_s |V*(s) − V^πL(s)| under the true reward, πL the optimal policy of the
    learned reward (lower is better); LBA = the share of states where πL acts optimally.
    Error bars are the standard deviation over batches. Ctrl-C or SIGTERM stops at once
    and keeps the finished fits in occlusion_<stem>_incomplete.csv (exit 130 / 143).
    """
    from hrcdata.errors import BadInputError
    from hrcdata.irl.experiments import OcclusionExperiment, output_names, run_and_write
    from hrcdata.outputs import claim_output

    weights = None
    if true_weights is not None:
        try:
            weights = tuple(float(w) for w in true_weights.split(","))
        except ValueError:
            raise BadInputError(f"--true-weights must be comma-separated numbers, got {true_weights!r}") from None

    exp = OcclusionExperiment(domain=domain, batches=batches, seed=seed, quick=quick, noise_panel=noise_panel,
                              methods=tuple(m.strip() for m in methods.split(",") if m.strip()),
                              occlusion_mode=occlusion_mode, true_weights=weights)
    jobs = resolve_jobs_for_cli(jobs, len(exp.tasks()))
    runner = make_executor(executor, scheduler)
    with claim_output(out, kind="files", names=output_names(exp), overwrite=overwrite):
        result = run_and_write(exp, out, jobs=jobs, progress=not quiet, executor=runner)
    for e in result["summary"]:
        click.echo(f"{e['panel']:9s} {e['method']:15s} {e['occlusion_mode']} occlusion {e['occlusion']:.2f} "
                   f"(realised {e['occluded_share_mean']:.2f}) noise {e['noise']:.2f}: "
                   f"ILE {e['ile_mean']:.3f} ± {e['ile_std']:.3f}  LBA {e['lba_mean']:.3f}  "
                   f"time {e['time_s_mean']:.3f}s")
    for f in result["files"]:
        click.echo(f"wrote {f}")
    return 0


# The sorting team's Dec-AIRL experiment lives in its own module.
from hrcdata.cli.experiment_team import dec_airl  # noqa: E402

experiment.add_command(dec_airl)
from hrcdata.cli.experiment_open import odec_airl as _odec_airl; experiment.add_command(_odec_airl)  # noqa: E402,E702
from hrcdata.cli.experiment_pixels import occlusion_from_pixels as _pixels; experiment.add_command(_pixels)  # noqa: E402,E702
from hrcdata.cli.experiment_typed import experiment_tb_dec_airl as _typed; experiment.add_command(_typed)  # noqa: E402,E702
