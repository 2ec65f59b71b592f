"""`hrcdata record sorting`'s options for the cell, the rig and the sensor models: one per
config knob, defaults and ranges from the config, values reaching the cell."""

from __future__ import annotations

import dataclasses

import pytest

from hrcdata.cli import main
from hrcdata.cli.record import SENSOR_KNOBS, SORTING_KNOBS, sorting_config
from hrcdata.config import cli_flag
from hrcdata.sim.cells.sorting.config import SortingCellConfig


def _fields(cls):
    return {f.name: f for f in dataclasses.fields(cls)}


def test_help_lists_every_knob_with_its_default(capsys):
    assert main(["record", "sorting", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    flags = [cli_flag(_fields(SortingCellConfig)[n]) for n in SORTING_KNOBS]
    flags += [cli_flag(_fields(cls)[n]) for cls, names in SENSOR_KNOBS.values() for n in names]
    for flag in flags:
        assert flag in text, flag
    for flag in ("--rig-seed", "--mount-error", "--lens-distortion", "--depth-noise", "--depth-shadows",
                 "--color-read-noise", "--exposure-response", "--lighting-switches", "--passerby-crossings"):
        assert flag in flags
    assert "[default: 0.004 m; in [0, 0.1]]" in text  # the mount error, from its knob


def test_values_reach_the_cell_config_and_the_sensor_models():
    values = {name: None for name in SORTING_KNOBS}
    values.update({f"{model}__{n}": None for model, (_, names) in SENSOR_KNOBS.items() for n in names})
    values.update(rig_seed=3, mount_error_m=0.002, depth__noise_at_1m_m=0.01, depth__occlusion_shadows=False,
                  color__read_noise_dn=0.0)
    config = sorting_config(dict(values))
    assert (config.rig_seed, config.mount_error_m) == (3, 0.002)
    assert config.depth.noise_at_1m_m == 0.01 and config.depth.occlusion_shadows is False
    assert config.color.read_noise_dn == 0.0 and config.color.shot_noise_dn == SortingCellConfig().color.shot_noise_dn
    assert sorting_config({k: None for k in values}) == SortingCellConfig()


@pytest.mark.parametrize("args, fragment", [
    (["--rig-seed", "-1"], "--rig-seed must be an integer >= 0"),
    (["--mount-error", "0.5"], "--mount-error must be in [0, 0.1] m"),
    (["--color-blur", "-1"], "--color-blur must be in [0, 5] px"),
    (["--depth-flying-pixels", "2"], "--depth-flying-pixels must be in [0, 1]"),
])
def test_out_of_range_values_are_one_line_in_the_clis_words(tmp_path, capsys, args, fragment):
    assert main(["record", "sorting", "--out", str(tmp_path / "out"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0]
