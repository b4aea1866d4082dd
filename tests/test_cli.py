import argparse
import importlib.metadata
import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest
from conftest import DATA

import bikejax
from bikejax._cli import main
from bikejax._cli.output import write_output


def test_stability_prints_critical_speeds_and_writes_json(tmp_path, capsys):
    out = tmp_path / "e.json"
    assert main(["stability", "--bike", "benchmark", "--speeds", "0:10:11", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "4.29238253634" in printed and "6.02426201539" in printed
    data = json.loads(out.read_text())
    assert data["modes"] == ["weave_1", "weave_2", "capsize", "castor"]
    assert data["critical_speeds"]["weave"] == pytest.approx(4.29238253634111, rel=1e-13)
    expected = np.asarray(bikejax.eigenvalues(bikejax.benchmark(), np.arange(11.0)))
    np.testing.assert_array_equal(data["eigenvalues"]["capsize"]["real"], expected[:, 2].real)


def test_stability_with_passive_arms(tmp_path, capsys):
    out = tmp_path / "arms.json"
    assert main(["stability", "--arms", "3.2,0.72,0", "--speeds", "0:10:3", "--json", str(out)]) == 0
    arms = bikejax.Bicycle(bikejax.benchmark(), arms=bikejax.PassiveArms.literature("pick_cole_relaxed"))
    data = json.loads(out.read_text())
    assert data["critical_speeds"]["weave"] == float(bikejax.critical_speeds(arms).weave)
    assert data["parameters"]["arms.stiffness"] == 3.2


def test_stability_with_a_leaning_rider_file(tmp_path, capsys):
    # BicycleParameters' Browser + Jason file with de Lorenzo's lean stiffness and damping
    text = (DATA / "yaml" / "mooreriderlean2012-browserjason.yml").read_text()
    path, out = tmp_path / "rider.yml", tmp_path / "rider.json"
    path.write_text(text.replace("k9: 0.0", "k9: 128.0").replace("c9: 0.0", "c9: 50.0"))
    assert main(["stability", "--rider", str(path), "--arms", "0,0,0", "--speeds", "4:8:3", "--json", str(out)]) == 0
    captured = capsys.readouterr()
    assert "not mooreriderlean2012 parameters: v" in captured.err  # the file's speed is not a parameter: warned
    with pytest.warns(UserWarning, match="parameters: v"):
        bike = bikejax.load_bicycle(path).replace(arms=bikejax.PassiveArms(0.0, 0.0, 0.0))
    data = json.loads(out.read_text())
    assert data["modes"] == ["weave_1", "weave_2", "capsize", "castor", "lean_1", "lean_2"]
    assert data["critical_speeds"]["capsize"] == float(bikejax.critical_speeds(bike).capsize)
    assert "crossing       a complex pair at the weave speed, a real root at the capsize speed" in captured.out


def test_stability_csv_and_plot_for_a_file(tmp_path, capsys):
    csv_path, png = tmp_path / "e.csv", tmp_path / "map.png"
    path = str(DATA / "BrowserBenchmark.txt")
    assert main(["stability", "--bike", path, "--speeds", "0:10:6", "--csv", str(csv_path), "--plot", str(png)]) == 0
    captured = capsys.readouterr()
    assert "triangle inequality" in captured.err  # measured data: warned, not refused
    rows = csv_path.read_text().splitlines()
    assert rows[0].startswith("speed,weave_1_real,weave_1_imag") and len(rows) == 7
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["stability", "--bike", "nosuchbike"], "--bike must be benchmark or riderless or an existing file"),
        (["stability", "--speeds", "0:10"], "--speeds must be start:stop:count such as 0:10:201, got '0:10'"),
        (["stability", "--speeds", "0:10:1"], "--speeds must have a count of at least 2"),
        (["stability", "--arms", "1,-2,0"], "--arms: PassiveArms: damping must be >= 0"),
        (["simulate", "--arms", "1,2"], "--arms must be K,C,I (three numbers) or one of pick_cole_relaxed"),
        (["stability", "--rider", "nosuchfile.yml"], "--rider must be an existing file, got 'nosuchfile.yml'"),
        (["stability", "--rider", str(DATA / "BrowserBenchmark.txt")], "--rider must be a MooreRiderLean2012 file"),
        (["stability", "--rider", "x.yml", "--bike", "riderless"], "--rider gives the whole bicycle"),
        (["stability", "--bike", str(DATA / "TmsBenchmark.txt")], "rR, rF, mR, mF must be > 0"),
        (["stability", "--bike", str(DATA / "JasonBrowserBenchmark.txt")], "missing benchmark parameter"),
        (["turns", "--roll", "1.6"], "--roll must lie within +-1.5708 rad (+-90deg), got '1.6'"),
        (["turns", "--roll=-90deg"], "--roll must lie within +-1.5708 rad"),
        (["turns", "--roll", "nan"], "--roll must be finite, got 'nan'"),
        (["turns", "--mode", "driven", "--bike", "nosuchbike"], "--bike must be benchmark or riderless"),
    ],
)
def test_errors_are_one_line_with_exit_code_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("bikejax: error:") and message in err[-1]


@pytest.mark.slow
def test_console_script_help_describes_every_command_and_the_version():
    def run(*argv):
        return subprocess.run([sys.executable, "-m", "bikejax._cli", *argv], capture_output=True, text=True, check=True)

    top, command = run("--help").stdout, run("stability", "--help").stdout
    assert top.startswith("usage: bikejax") and command.startswith("usage: bikejax stability")
    assert "--bike" in command and "--bike" not in top
    for name in ("stability", "simulate", "recovery", "turns", "handling", "influence", "optimize"):
        assert f"\n    {name}" in top  # each command listed with its one-line help
    for topic in ("linear stability", "nonlinear runs", "recovery", "steady turns", "handling", "design"):
        assert topic in top.split("positional arguments")[0]  # the description names every job
    assert run("--version").stdout.strip() == f"bikejax {importlib.metadata.version('bikejax')}"


def test_json_to_standard_output_and_the_report_to_standard_error(capsys):
    assert main(["stability", "--speeds", "0:10:3", "--json", "-"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)  # only the data on standard output
    assert data["speeds"] == [0.0, 5.0, 10.0] and "weave speed" in captured.err
    assert not pathlib.Path("-").exists()


def test_an_interrupted_write_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out.csv"
    args = argparse.Namespace(csv=str(target), stdout=None)

    def interrupted(path):
        path.write_text("speed\n1.0\n")  # half written when the user presses ctrl-C
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_output(args, "csv", interrupted)
    assert list(tmp_path.iterdir()) == []  # no target, no temporary left behind
    target.write_text("old\n")
    with pytest.raises(KeyboardInterrupt):
        write_output(args, "csv", interrupted)
    assert target.read_text() == "old\n" and list(tmp_path.iterdir()) == [target]  # the old file kept whole
    write_output(args, "csv", lambda path: path.write_text("new\n"))
    assert target.read_text() == "new\n" and list(tmp_path.iterdir()) == [target]


def test_turns_without_a_stable_band_is_one_line_and_writes_nothing(tmp_path, capsys):
    bike, out = tmp_path / "NoBandBenchmark.txt", tmp_path / "curves.csv"
    bikejax.save(bikejax.benchmark().replace(c=-0.02), bike)  # negative trail: the weave never turns stable
    assert main(["turns", "--bike", str(bike), "--csv", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("bikejax: error: --bike must have a self-stable speed band"), err
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "radians", "mirrored"),
    [("0.1", 0.1, False), ("5deg", np.radians(5.0), False), ("-0.1", 0.1, True), ("-5 DEG", np.radians(5.0), True)],
)
def test_turns_roll_is_in_radians_or_degrees_and_a_left_turn_is_mirrored(text, radians, mirrored, monkeypatch, capsys):
    import bikejax._turns.region as region

    asked = []
    monkeypatch.setattr(region, "turn_region", lambda bike, mode: "region")
    monkeypatch.setattr(region, "region_summary", lambda r, roll: (asked.append(roll), ({}, []))[1])
    assert main(["turns", f"--roll={text}"]) == 0
    assert asked == [pytest.approx(radians, rel=1e-15)]  # a left turn: the right turn's stable speeds
    assert ("a left turn, the mirror of the right turn" in capsys.readouterr().out) == mirrored


def test_compiled_programs_are_kept_between_runs(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"} | {
        "BIKEJAX_COMPILATION_CACHE": str(tmp_path)
    }
    code = "import jax; from bikejax._cli import main; main(['stability']); print(jax.config.jax_compilation_cache_dir)"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    assert result.stdout.splitlines()[-1] == str(tmp_path)


@pytest.mark.slow
def test_simulate_with_a_controller_in_the_loop(capsys):
    args = ["simulate", "--controller", "assist", "--speed", "3", "--t-final", "2", "--dt", "0.01"]
    args += ["--roll-rate", "0.5"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "controller assist" in out and "status              ok" in out and "linear" not in out
