"""`hrcdata evaluate closed-loop MODEL_DIR --episodes N [--seconds T] [--seed S]
[--noise Q] [--interaction sensed|inferred] [--jobs J] [--json]`:
a learned robot policy drives the PyBullet sorting cell beside the scripted human
(`hrcdata.irl.closed_loop`); the sort is scored from the simulator's truth, against
the cell's own scripted robot on the same seeds. `--robot-view perception` has the
robot (learned and scripted alike) choose onions, judge blemishes and watch the human
through its own camera and the perception pipeline (`hrcdata.perception.robot_senses`)
instead of reading them off the simulator.

A model of the `sorting-typed` domain (`hrcdata train tb-dec-airl`) runs in the typed
sorting cell (`hrcdata.cli.evaluate_typed`, `hrcdata.irl.typed_closed_loop`):
`--episodes N [--seconds T] [--seed S] [--baseline OTHER_MODEL_DIR]`, onions sorted and
the reward per episode against the cell's scripted typed robot (Table 8.1 in the cell).

A model of the `assembly-open` domain (`hrcdata train odec-airl`) runs in the assembly
cell instead (`hrcdata.irl.assembly_closed_loop`, the episodes in
`hrcdata.sim.cells.assembly.closed_loop`): `--episodes N [--seed S] [--order
random|task1|task2] [--baseline OTHER_MODEL_DIR]`, the learned robot beside the scripted
human, against the scripted expert and, with `--baseline`, the other of oDec-AIRL /
Dec-AIRL (the human always present) on the same seeds, and the share of the human's time
the open policy saves.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import click

from hrcdata.errors import BadInputError
from hrcdata.cli.options import (blemish_choice, blemish_options, detector_choice, detector_options, jobs_option,
                                 quiet_option, resolve_jobs_for_cli)



@click.group("evaluate")
def evaluate():
    """Evaluate a learned model where it acts."""


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.3f}"


def episode_line(row: dict) -> str:
    return (f"{row['robot']:>7} seed {row['seed']:>3}: TP {row['tp']} FP {row['fp']} TN {row['tn']} FN {row['fn']} "
            f"precision {_fmt(row['precision'])} recall {_fmt(row['recall'])} | robot's bin TP {row['robot_tp']} "
            f"FP {row['robot_fp']} precision {_fmt(row['robot_precision'])} recall {_fmt(row['robot_recall'])} | "
            f"correct {row['correct']} wrong {row['wrong']} (robot {row['robot_correct']}/{row['robot_wrong']}) | "
            f"adverse {row['adverse']} ({row['adverse_ticks']} ticks) acts in interaction "
            f"{row['interaction_acts']} | invalid {row['invalid_actions']} of {row['decisions']} decisions")


def total_line(name: str, t: dict) -> str:
    return (f"{name:>7} total ({t['episodes']} episodes): TP {t['tp']} FP {t['fp']} TN {t['tn']} FN {t['fn']} "
            f"precision {_fmt(t['precision'])} recall {_fmt(t['recall'])} | robot's bin precision "
            f"{_fmt(t['robot_precision'])} recall {_fmt(t['robot_recall'])} | correct {t['correct']} wrong "
            f"{t['wrong']} | adverse {t['adverse']} ({t['adverse_per_episode']:.2f} / episode) acts in "
            f"interaction {t['interaction_acts']} | invalid {t['invalid_actions']} of {t['decisions']} decisions")


@evaluate.command("closed-loop")
@click.argument("model_dir", type=click.Path(path_type=Path))
@click.option("--episodes", type=int, required=True, help="Episodes per robot (seeds --seed, --seed + 1, ...).")
@click.option("--seconds", type=float, default=120.0, show_default=True, help="Simulated seconds per episode.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the first episode.")
@click.option("--noise", type=float, default=0.0, show_default=True,
              help="The robot sees the human's known onion prediction flipped with this probability.")
@click.option("--interaction", type=click.Choice(["sensed", "inferred"]), default="sensed", show_default=True,
              help="The robot's interaction flag: sensed (its own local state) or inferred from its noisy "
                   "view of the human.")
@click.option("--robot-view", type=click.Choice(["simulator", "perception"]), default="simulator", show_default=True,
              help="Where the robot's view of the onions and the human comes from: the simulator's truth, or its "
                   "camera (cam_robot) through detection and depth-ROI localisation.")
@detector_options
@blemish_options
@click.option("--calibration", type=click.Path(path_type=Path), default=None,
              help="With --robot-view perception: the hand-eye calibration of cam_robot (hrcdata calibrate) "
                   "[default: the camera pose on /tf_static].")
@click.option("--width", type=int, default=320, show_default=True, help="With perception: image width.")
@click.option("--height", type=int, default=240, show_default=True, help="With perception: image height.")
@click.option("--baseline", type=click.Path(path_type=Path), default=None,
              help="assembly-open and sorting-typed only: the other model (Dec-AIRL with the human always present "
                   "for an oDec-AIRL MODEL_DIR, or the reverse; Dec-AIRL without the belief for a TB-Dec-AIRL one), "
                   "run on the same seeds.")
@click.option("--order", type=click.Choice(["random", "task1", "task2"]), default="random", show_default=True,
              help="assembly-open only: the subtasks' order (random: drawn from each episode's seed).")
@jobs_option
@click.option("--json", "as_json", is_flag=True, help="Print the full result as JSON on stdout.")
@quiet_option
@click.pass_context
def closed_loop(ctx, model_dir, episodes, seconds, seed, noise, interaction, robot_view, detector, detector_weights,
                classical, no_blemish, blemish_weights, calibration, width, height, baseline, order, jobs, as_json,
                quiet):
    """Run MODEL_DIR's robot policy in its cell; report per episode and in total.

    Sorting: precision = TP / (TP + FP), recall = TP / (TP + FN) (thesis Table 6.3): TP
    a blemished onion in a bin, FP a good one in a bin, FN a blemished onion that went
    past the agents on the belt. Adverse: the human's hand and the robot's gripper
    in the belt region at once. The baseline is the cell's scripted robot.

    Assembly (an assembly-open model): steps and seconds to assemble, the human's steps
    and seconds in the cell, adverse interactions (actions the task's preconditions
    refuse; both agents on the same part outside the screwing), for the model, the
    --baseline model and the scripted expert on the same seeds.
    """
    from hrcdata.irl.assembly_closed_loop import DOMAIN as ASSEMBLY, model_domain

    domain = model_domain(model_dir)
    if domain == ASSEMBLY:
        return _assembly_closed_loop(ctx, model_dir, episodes, seed, order, baseline, jobs, as_json, quiet)
    if domain == "sorting-typed":
        from hrcdata.cli.evaluate_typed import typed_closed_loop

        return typed_closed_loop(ctx, model_dir, episodes, seconds, seed, baseline, jobs, as_json, quiet)
    if domain not in (None, "sorting-team"):
        raise BadInputError(f"{model_dir}: a model of domain {domain!r}; closed loops run sorting-team models in the "
                            f"sorting cell, sorting-typed models in the typed sorting cell and {ASSEMBLY} models "
                            f"in the assembly cell")
    if baseline is not None or order != "random":
        raise BadInputError(f"--baseline and --order are for assembly-open (and --baseline for sorting-typed) "
                            f"models; {model_dir} is a sorting-team "
                            f"model (its baseline is the cell's scripted robot)")
    from hrcdata.irl.closed_loop import ClosedLoopSettings, evaluate as run_closed_loop

    jobs = resolve_jobs_for_cli(jobs, 2 * episodes)
    senses = None
    if robot_view == "perception":
        from hrcdata.perception.robot_senses import PerceivedSensesFactory

        senses = PerceivedSensesFactory(detector_choice(detector, detector_weights, classical),
                                        None if detector_weights is None else str(detector_weights),
                                        blemish_choice(no_blemish, blemish_weights),
                                        None if calibration is None else str(calibration),
                                        threads=max(1, (os.cpu_count() or 1) // jobs))
    elif detector or detector_weights or classical or no_blemish or blemish_weights or calibration:
        raise BadInputError("--detector, --detector-weights, --blemish-weights, --no-blemish and --calibration "
                            "need --robot-view perception")
    settings = ClosedLoopSettings(episodes=episodes, seconds=seconds, seed=seed, noise=noise, interaction=interaction,
                                  senses=senses, width=width, height=height)
    if senses is not None:
        senses.check(width, height)
    done = [0]

    def report(row):
        done[0] += 1
        if not quiet:
            click.echo(f"closed loop: {done[0]}/{2 * episodes} episodes ({row['robot']} seed {row['seed']} done)",
                       err=True)

    result = run_closed_loop(model_dir, settings, jobs=jobs, on_episode=report)
    if as_json:
        click.echo(json.dumps(result, indent=2))
        return 0
    click.echo(f"learned: the {result['learner'] or 'model'} robot of {model_dir}; expert: the cell's scripted robot")
    for name in ("learned", "expert"):
        for row in result[name]["episodes"]:
            click.echo(episode_line(row))
    for name in ("learned", "expert"):
        click.echo(total_line(name, result[name]["total"]))
    if senses is not None:
        from hrcdata.perception.robot_senses import stats_text

        for name in ("learned", "expert"):
            click.echo(f"{name:>7} perception: {stats_text(result[name]['total'])}")
    return 0


SORTING_ONLY = ("seconds", "noise", "interaction", "robot_view", "detector", "detector_weights", "classical",
                "no_blemish", "blemish_weights", "calibration", "width", "height")


def _assembly_fmt(value, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def assembly_episode_line(row: dict) -> str:
    return (f"{row['policy']:>18} seed {row['seed']:>3}: "
            + (f"assembled in {row['steps']} steps, {row['seconds']:.1f} s" if row["finished"]
               else f"not assembled after {row['steps_run']} steps, {row['seconds_run']:.1f} s")
            + f" | human {row['human_steps']} steps, {row['human_seconds']:.1f} s in the cell | adverse "
              f"{row['adverse']} (refused actions {row['refused_actions']}, same part {row['same_part']}) | "
              f"calls {row['calls']}")


def assembly_total_line(name: str, t: dict) -> str:
    return (f"{name:>18} ({t['finished']}/{t['episodes']} assembled): {_assembly_fmt(t['steps_per_episode'], 2)} "
            f"steps, {_assembly_fmt(t['seconds_per_episode'])} s to assemble | human "
            f"{_assembly_fmt(t['human_steps_per_episode'], 2)} steps, {_assembly_fmt(t['human_seconds_per_episode'])} s "
            f"| adverse {_assembly_fmt(t['adverse_per_episode'], 2)} / episode (refused "
            f"{int(t['refused_actions'])}, same part {int(t['same_part'])})")


def given_options(ctx, names) -> list[str]:
    """The flags among the options ``names`` that the user set (not left at their default)."""
    from click.core import ParameterSource

    return [f"--{name.replace('_', '-')}" for name in names
            if ctx.get_parameter_source(name) not in (ParameterSource.DEFAULT, None)]


def progress_reporter(n: int, quiet: bool):
    """on_episode for a closed loop of n episodes: one progress line each on stderr."""
    done = [0]

    def report(row):
        done[0] += 1
        if not quiet:
            click.echo(f"closed loop: {done[0]}/{n} episodes ({row['policy']} seed {row['seed']} done)", err=True)
    return report


def print_policies(result: dict, as_json: bool, header: str, episode_line, total_line) -> bool:
    """A closed loop's result: JSON on stdout, or the header, each policy's episode lines
    and each total line; True when printed as JSON."""
    if as_json:
        click.echo(json.dumps(result, indent=2))
        return True
    click.echo(header)
    for policy in result["policies"].values():
        for row in policy["episodes"]:
            click.echo(episode_line(row))
    for name, policy in result["policies"].items():
        click.echo(total_line(name, policy["total"]))
    return False


def _assembly_closed_loop(ctx, model_dir, episodes, seed, order, baseline, jobs, as_json, quiet) -> int:
    from hrcdata.irl.assembly_closed_loop import AssemblyClosedLoopSettings, evaluate as run_assembly
    from hrcdata.sim.cells.assembly.closed_loop import run_episode

    given = given_options(ctx, SORTING_ONLY)
    if given:
        raise BadInputError(f"{', '.join(given)}: sorting-cell options; {model_dir} is an assembly-open model")
    settings = AssemblyClosedLoopSettings(episodes=episodes, seed=seed, order=order)
    n = (3 if baseline is not None else 2) * episodes
    jobs = resolve_jobs_for_cli(jobs, n)
    result = run_assembly(model_dir, settings, run_episode, baseline_dir=baseline, jobs=jobs,
                          on_episode=progress_reporter(n, quiet))
    header = (f"assembly cell: {model_dir}" + (f" against {baseline}" if baseline else "")
              + "; expert: the task's scripted team; the human: the scripted expert")
    if print_policies(result, as_json, header, assembly_episode_line, assembly_total_line):
        return 0
    saved = result["human_time_saved"]
    if saved is not None:
        share = "-" if saved["share"] is None else f"{100 * saved['share']:.2f} %"
        click.echo(f"human's time saved by {saved['open']} against {saved['closed']}: {share} over "
                   f"{len(saved['seeds'])} seeds both assembled (thesis's physical study: 18.39 %)")
    return 0
