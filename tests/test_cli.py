"""The CLI shell: verbs listed without importing them, user errors as one line."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

from hrcdata.cli import VERBS, main
from hrcdata.errors import HrcdataError

REPO = Path(__file__).resolve().parents[1]


def test_help_lists_every_verb(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for verb in VERBS:
        assert re.search(rf"^\s+{verb}\s", out, re.M), verb


def test_help_does_not_import_heavy_libraries():
    # `hrcdata --help` must stay fast: torch and pybullet load only inside a verb.
    code = ("import sys; from hrcdata.cli import main; main(['--help']); "
            "print(sorted(m for m in ('torch', 'pybullet', 'open3d') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_every_verb_imports():
    from hrcdata.cli import cli
    import click
    for verb in VERBS:
        assert isinstance(cli.get_command(None, verb), click.Command), verb


def test_user_error_is_one_line_and_nonzero(capsys, monkeypatch):
    import hrcdata.cli as cli_module

    def verb_raising(**kwargs):
        raise HrcdataError("recording x.mcap: truncated\n after 3 messages")

    monkeypatch.setattr(cli_module.cli, "main", verb_raising)
    assert main(["record"]) == 2
    assert capsys.readouterr().err == "hrcdata: error: recording x.mcap: truncated after 3 messages\n"


def test_unknown_verb_fails(capsys):
    assert main(["no-such-verb"]) != 0


def test_ci_runs_the_readme_test_command():
    readme = (REPO / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)\n```", readme, re.S)
    test_cmd = next(b for b in blocks if "pytest" in b).strip()
    ci = (REPO / ".ci" / "run").read_text()
    assert test_cmd in ci.splitlines()


def test_detector_choice_defaults_to_classical_and_weights_choose_the_learned_one():
    from hrcdata.cli.options import detector_choice
    from hrcdata.errors import BadInputError

    assert detector_choice(None, None, False) == "classical"
    assert detector_choice(None, "w.pt", False) == "centernet"
    assert detector_choice("centernet", None, False) == "centernet"
    assert detector_choice(None, None, True) == "classical"          # the old flag still works
    for args, says in (((("classical", "w.pt", False)), "takes no --detector-weights"),
                       ((("centernet", None, True)), "exclude each other")):
        with pytest.raises(BadInputError, match=says):
            detector_choice(*args)


@pytest.mark.parametrize("verb", [["detector", "train"], ["labeler", "train"], ["labeler", "train-typed"]])
def test_weight_training_takes_folders_of_recordings(verb, tmp_path, capsys):
    """RECORDINGS and --held-out name folders as extract's do; an empty one is one line."""
    (tmp_path / "empty").mkdir()
    code = main([*verb, str(tmp_path / "empty"), "--out", str(tmp_path / "w.pt")])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code != 0 and len(err) == 1 and "a folder without recordings" in err[0]
    assert not (tmp_path / "w.pt").exists()
