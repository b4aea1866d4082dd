import warnings

import numpy as np
import pytest
from conftest import DATA

import bikejax
from bikejax import InvalidParameterError


@pytest.mark.parametrize("suffix", [".txt", ".yml"])
def test_save_load_round_trip_is_exact(tmp_path, suffix):
    for bike in (bikejax.benchmark(), bikejax.riderless()):
        path = tmp_path / f"BikeBenchmark{suffix}"
        bikejax.save(bike, path, description="a test bicycle\\nsecond line")
        assert bikejax.load(path) == bike


def test_reads_bicycleparameters_text_file_and_warns_about_extra_entries():
    with pytest.warns(UserWarning, match="IFzz, IRzz, yB, yH"):
        silver = bikejax.load(DATA / "SilverBenchmark.txt")
    assert silver.lam == 0.366519143 and silver.IBxz == 0.0327


def test_reads_bicycleparameters_yaml_values_block_and_flat_yaml():
    with pytest.warns(UserWarning, match="v"):
        nested = bikejax.load(DATA / "yaml" / "benchmark-benchmark.yml")
    assert nested == bikejax.benchmark().replace(lam=nested.lam)
    assert nested.lam == pytest.approx(np.pi / 10, rel=1e-12)
    with pytest.warns(UserWarning, match="v"):
        flat = bikejax.load(DATA / "yaml" / "benchmark-pista.yml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        text = bikejax.load(DATA / "PistaBenchmark.txt")
    assert flat.w == text.w and flat.mB == pytest.approx(text.mB, rel=0.02)


def test_missing_parameter_is_named():
    with pytest.warns(UserWarning), pytest.raises(InvalidParameterError, match=r"missing .* w, c, lam"):
        bikejax.load(DATA / "JasonBrowserBenchmark.txt")  # a rider alone, no bicycle


def test_unreadable_value_is_named(tmp_path):
    path = tmp_path / "BadBenchmark.txt"
    bikejax.save(bikejax.benchmark(), path)
    path.write_text(path.read_text().replace("c = 0.08", "c = eight centimetres"))
    with pytest.raises(InvalidParameterError, match="'c'"):
        bikejax.load(path)
    path.write_text("w 1.02\n")
    with pytest.raises(InvalidParameterError, match="line 1"):
        bikejax.load(path)


def test_invalid_physics_in_a_file_is_named():
    with pytest.raises(InvalidParameterError, match="rR, rF, mR, mF must be > 0"):
        bikejax.load(DATA / "TmsBenchmark.txt")


def test_measured_triangle_inequality_breach_needs_strict_false():
    path = DATA / "BrowserBenchmark.txt"
    with pytest.raises(InvalidParameterError, match="rear frame .*triangle inequality.*strict=False"):
        bikejax.load(path)
    with pytest.warns(UserWarning, match="triangle inequality"):
        assert bikejax.load(path, strict=False).mB == 9.86


def test_save_rejects_batches(tmp_path):
    bike = bikejax.benchmark().replace(c=np.array([0.05, 0.08]))
    with pytest.raises(ValueError, match="shape"):
        bikejax.save(bike, tmp_path / "x.txt")


def test_missing_file():
    with pytest.raises(FileNotFoundError):
        bikejax.load("no/such/BikeBenchmark.txt")
