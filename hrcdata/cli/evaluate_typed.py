"""`hrcdata evaluate closed-loop MODEL_DIR` on a `sorting-typed` model (`hrcdata train
tb-dec-airl`, with or without `--without-belief`): the learned robot drives the typed
sorting cell's Panda beside its scripted typed human (`hrcdata.irl.typed_closed_loop`),
against the cell's scripted typed robot and, with `--baseline`, another typed model on
the same seeds: onions sorted and the evaluation reward per episode (thesis Table 8.1 in
the cell). Called by `hrcdata.cli.evaluate.closed_loop`."""

from __future__ import annotations

from hrcdata.errors import BadInputError

# evaluate closed-loop's options a typed model takes (the rest are the untyped sorting
# cell's or the assembly cell's).
TYPED_OPTIONS = ("episodes", "seconds", "seed", "baseline", "jobs", "as_json", "quiet")


def typed_episode_line(row: dict) -> str:
    share = "-" if row["robot_super_share"] is None else f"{row['robot_super_share']:.2f}"
    return (f"{row['policy']:>15} seed {row['seed']:>3}: sorted {row['sorted']} (correct {row['correct']}, wrong "
            f"{row['wrong']}), reward {row['reward']} | robot super-collaborative in {share} of its decisions, "
            f"{row['robot_signals']} signals | human fatigued {row['human_fatigued_share']:.2f} of the time | "
            f"adverse {row['adverse']} | invalid {row['invalid_actions']} of {row['decisions']} decisions")


def typed_total_line(name: str, t: dict) -> str:
    share = "-" if t["robot_super_share"] is None else f"{t['robot_super_share']:.2f}"
    return (f"{name:>15} ({t['episodes']} episodes): sorted {t['sorted_mean']:.2f} ± {t['sorted_std']:.2f}, "
            f"reward {t['reward_mean']:.2f} ± {t['reward_std']:.2f} per episode | super-collaborative {share} | "
            f"adverse {t['adverse']} | invalid {t['invalid_actions']} of {t['decisions']} decisions")


def typed_closed_loop(ctx, model_dir, episodes, seconds, seed, baseline, jobs, as_json, quiet) -> int:
    from hrcdata.cli.evaluate import given_options, print_policies, progress_reporter
    from hrcdata.cli.options import resolve_jobs_for_cli
    from hrcdata.irl.typed_closed_loop import TypedClosedLoopSettings, evaluate
    from hrcdata.sim.cells.sorting.typed import TypedSortingCell, TypedSortingCellConfig

    given = given_options(ctx, [n for n in ctx.params if n not in TYPED_OPTIONS and n != "model_dir"])
    if given:
        raise BadInputError(f"{', '.join(given)}: not for a sorting-typed model ({model_dir}); it takes --episodes, "
                            f"--seconds, --seed, --baseline, --jobs, --json")
    settings = TypedClosedLoopSettings(episodes=episodes, seconds=seconds, seed=seed)
    n = (3 if baseline is not None else 2) * episodes
    jobs = resolve_jobs_for_cli(jobs, n)
    result = evaluate(model_dir, settings, TypedSortingCell, TypedSortingCellConfig, baseline_dir=baseline,
                      jobs=jobs, on_episode=progress_reporter(n, quiet))
    header = (f"typed sorting cell: {model_dir}" + (f" against {baseline}" if baseline else "")
              + "; expert: the cell's scripted typed robot; the human: the scripted typed human")
    print_policies(result, as_json, header, typed_episode_line, typed_total_line)
    return 0
