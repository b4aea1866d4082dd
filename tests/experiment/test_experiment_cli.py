"""The command-line pieces: `--animate` on simulate, `--all-bikes` on stability."""

import argparse
import pathlib

import pytest

import bikejax
from bikejax._cli.experiment import add_all_bikes_argument, add_animate_argument, all_bikes_command, write_animation

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "bicycleparameters"


def test_all_bikes_prints_and_writes_the_table(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    add_all_bikes_argument(parser)
    parser.add_argument("--csv")
    args = parser.parse_args(["--all-bikes", str(DATA), "--csv", str(tmp_path / "bikes.csv")])
    all_bikes_command(args)
    out = capsys.readouterr().out
    silver = float(bikejax.critical_speeds(bikejax.kooijman2008()).weave)
    assert "Silver" in out and f"{silver:11.4f}" in out and "Browser + Jason" in out
    lines = (tmp_path / "bikes.csv").read_text().splitlines()
    assert lines[0] == "bicycle,weave_speed,capsize_speed" and len(lines) == 16


def test_animate_options_and_their_checks(tmp_path):
    parser = argparse.ArgumentParser()
    add_animate_argument(parser)
    args = parser.parse_args(["--animate", "run.gif", "--slow-motion", "2"])
    assert (args.animate, args.fps, args.slow_motion) == ("run.gif", 25.0, 2.0)
    run = bikejax.plot.mode_run(bikejax.benchmark(), 5.0, duration=0.2, samples=3)
    with pytest.raises(ValueError, match="--animate must be a file ending in .gif or .mp4"):
        write_animation(run, bikejax.benchmark(), tmp_path / "run.avi")
    with pytest.raises(ValueError, match="--fps must be"):
        write_animation(run, bikejax.benchmark(), tmp_path / "run.gif", fps=0.0)
