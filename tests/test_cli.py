import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import DATA

import bikejax
from bikejax._cli import main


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
        (["stability", "--bike", "nosuchbike"], "neither benchmark nor riderless"),
        (["stability", "--speeds", "0:10"], "--speeds"),
        (["stability", "--speeds", "0:10:1"], "at least 2"),
        (["stability", "--bike", str(DATA / "TmsBenchmark.txt")], "rR, rF, mR, mF must be > 0"),
        (["stability", "--bike", str(DATA / "JasonBrowserBenchmark.txt")], "missing benchmark parameter"),
        (["turns", "--roll", "90"], "--roll: must lie within +-90 degrees"),
        (["turns", "--roll", "nan"], "--roll: must be a finite number"),
        (["turns", "--mode", "driven", "--bike", "nosuchbike"], "neither benchmark nor riderless"),
    ],
)
def test_errors_are_one_line_with_exit_code_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("bikejax: error:") and message in err[-1]


def test_console_script_help():
    for argv in (["--help"], ["stability", "--help"]):
        result = subprocess.run(
            [sys.executable, "-m", "bikejax._cli", *argv], capture_output=True, text=True, check=True
        )
        assert result.stdout.startswith("usage: bikejax")
        assert ("--bike" in result.stdout) == (argv != ["--help"])
