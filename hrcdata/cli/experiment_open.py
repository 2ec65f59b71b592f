"""`hrcdata experiment odec-airl --domain firefighting-open --out DIR`: the thesis's Table 7.1
(oDec-AIRL against Dec-AIRL with every agent always present, at most 2 and 3 agents, over
seeds; `hrcdata.irl.odec_experiments`). Registered on the `experiment` group in
hrcdata/cli/experiment.py.

Defaults (50 iterations, 30 expert episodes, 3 seeds, both team sizes: 12 fits): one run
took 600 s on 2 cores shared with another engineer's jobs (load average 7-11; a fit took
70-136 s), so about 10 minutes at worst and less on idle cores. By 50 iterations every
fit's LBA (on its expert's support) was 0.91-0.96 for every agent.

`--domain assembly-open`: the thesis's Table 7.2 (robot steps, human steps, episode reward;
oDec-AIRL against Dec-AIRL with the human always present; `hrcdata.irl.
assembly_open_experiments`). Defaults 40 iterations, 30 expert episodes, 3 seeds (6 fits);
--max-agents does not apply (one robot, one human)."""

from __future__ import annotations

import re
from pathlib import Path

import click


class _ValuesOption(click.Option):
    """An option that takes the values after it up to the next option: `--max-agents 2 3`
    (commas work too: `--max-agents 2,3`)."""

    def add_to_parser(self, parser, ctx):
        out = super().add_to_parser(parser, ctx)
        for name in self.opts:
            opt = parser._long_opt.get(name) or parser._short_opt.get(name)
            if opt is not None:
                previous = opt.process

                def process(value, state, previous=previous):
                    values = [value]
                    while state.rargs and not state.rargs[0].startswith("-"):
                        values.append(state.rargs.pop(0))
                    previous(" ".join(values), state)
                opt.process = process
        return out


def _sizes(text: str) -> tuple[int, ...]:
    from hrcdata.errors import BadInputError
    parts = [p for p in re.split(r"[,\s]+", str(text)) if p]
    try:
        values = tuple(int(p) for p in parts)
    except ValueError:
        raise BadInputError(f"--max-agents must be 2 and/or 3 (the thesis's teams), got {text!r}") from None
    if not values or any(v not in (2, 3) for v in values):
        raise BadInputError(f"--max-agents must be 2 and/or 3 (the thesis's teams), got {text!r}")
    return values


@click.command("odec-airl")
@click.option("--domain", type=click.Choice(["firefighting-open", "assembly-open"]), default="firefighting-open",
              show_default=True, help="The open team: urban firefighting (7.3.1, Table 7.1) or table assembly "
                                      "(7.3.2, Table 7.2).")
@click.option("--out", "out", type=click.Path(path_type=Path), default=Path("experiments"), show_default=True,
              help="Folder for odec_airl_<domain>.csv and .png (it may hold other results; this run's "
                   "files are refused unless --overwrite).")
@click.option("--max-agents", "max_agents", cls=_ValuesOption, default="2 3", show_default=True, metavar="N [N]",
              help="Team sizes: at most 2 and/or at most 3 agents.")
@click.option("--seeds", type=int, default=3, show_default=True, help="Seeds (datasets and initialisations).")
@click.option("--seed", type=int, default=0, show_default=True, help="First seed.")
@click.option("--iterations", type=int, default=None,
              help="Training iterations per fit [default: 50; assembly-open 40].")
@click.option("--episodes", type=int, default=None, help="Expert episodes per training dataset [default: 30].")
@click.option("--jobs", type=int, default=None, help="Worker processes [default: the available cores].")
@click.option("--overwrite", is_flag=True, help="Replace this run's existing files in --out.")
@click.option("--quiet", is_flag=True, help="No progress on stderr.")
def odec_airl(domain, out, max_agents, seeds, seed, iterations, episodes, jobs, overwrite, quiet):
    """oDec-AIRL vs Dec-AIRL (all agents present): steps each agent is active and episode reward."""
    from hrcdata.irl import odec_experiments as X

    if domain == "assembly-open":
        return _assembly(out, seeds, seed, iterations, episodes, jobs, overwrite, quiet)

    exp = X.OpenTeamExperiment(max_agents=_sizes(max_agents), seeds=seeds, seed=seed,
                               iterations=X.DEFAULT_ITERATIONS if iterations is None else iterations,
                               episodes=X.DEFAULT_EPISODES if episodes is None else episodes)
    return run_table_experiment(X, exp, out, jobs, overwrite, quiet, lambda e: (
        f"{domain}: greedy rollouts from the 9 start cells; mean ± std over {seeds} seed(s), "
        f"{e.iterations} iterations, {e.episodes} expert episodes per dataset"))


def _assembly(out, seeds, seed, iterations, episodes, jobs, overwrite, quiet) -> int:
    """Table 7.2 (the module docstring)."""
    from hrcdata.irl import assembly_open_experiments as X

    exp = X.AssemblyExperiment(seeds=seeds, seed=seed,
                               iterations=X.DEFAULT_ITERATIONS if iterations is None else iterations,
                               episodes=X.DEFAULT_EPISODES if episodes is None else episodes)
    return run_table_experiment(X, exp, out, jobs, overwrite, quiet, lambda e: (
        f"assembly-open: greedy rollouts from the 70 valid orders; mean ± std over {seeds} seed(s), "
        f"{e.iterations} iterations, {e.episodes} expert episodes per dataset"))


def run_table_experiment(module, exp, out, jobs, overwrite, quiet, describe) -> int:
    """Run a thesis-table experiment (`module`: its CSV_NAME, PNG_NAME, run_and_write and
    table; `exp`: its experiment with `tasks()`) into `out`, print `describe(exp)`, the
    table, the wall time and the files written."""
    from hrcdata.cli.options import resolve_jobs_for_cli
    from hrcdata.outputs import claim_output

    jobs = resolve_jobs_for_cli(jobs, len(exp.tasks()))
    with claim_output(out, kind="files", names=(module.CSV_NAME, module.PNG_NAME), overwrite=overwrite) as path:
        result = module.run_and_write(exp, path, jobs=jobs, progress=not quiet)
    click.echo(describe(exp))
    for line in module.table(result["summary"]):
        click.echo(line)
    click.echo(f"wall {result['wall_s']:.0f}s")
    for f in result["files"]:
        click.echo(f"wrote {f}")
    return 0
