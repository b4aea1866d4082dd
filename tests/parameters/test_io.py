import warnings
from pathlib import Path

import bicycleparameters
import bicycleparameters.io
import jax
import numpy as np
import pytest
import yaml
from bicycleparameters.models import Meijaard2007Model
from bicycleparameters.parameter_sets import Meijaard2007ParameterSet, Moore2019ParameterSet
from conftest import DATA
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bikejax
from bikejax import Benchmark, InvalidParameterError
from bikejax._parameters.principal import PRINCIPAL, principal_to_benchmark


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


# --- every file BicycleParameters ships, against BicycleParameters itself ---------------

BICYCLEPARAMETERS = Path(bicycleparameters.__file__).parent
SHIPPED = sorted((BICYCLEPARAMETERS / "tests" / "parameter_sets").glob("*.yml")) + sorted(
    (BICYCLEPARAMETERS / "app-data").rglob("*.txt")
)


def _as_bicycleparameters_reads(path: Path) -> dict[str, float]:
    """The benchmark parameters BicycleParameters itself gives for a file."""
    if path.suffix == ".txt":
        values = bicycleparameters.io.load_parameter_text_file(str(path))
        return {k: float(getattr(v, "nominal_value", v)) for k, v in values.items()}
    data = yaml.safe_load(path.read_text())
    values = {k: float(v) for k, v in data.get("values", data).items()}
    if "mD" in values:  # Moore (2019) principal parameters
        return Moore2019ParameterSet(values).to_parameterization("Meijaard2007").parameters
    return Meijaard2007ParameterSet(values, True).parameters


def test_bicycleparameters_ships_19_bicycles():
    """9 YAML sets (4 forward-tilted or principal ones among them) and 10 app-data files.
    None of them is a rider alone: those (e.g. `JasonBrowserBenchmark.txt`, from
    BicycleParameters' data repository) raise naming what is missing, see below."""
    assert len(SHIPPED) == 19
    assert {p.name for p in SHIPPED} >= {"principal-browserjason.yml", "benchmark-extendedoptc.yml"}


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_file_loads_as_bicycleparameters_reads_it(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # extra entries; measured inertias within tolerance
        ours = bikejax.load(path, strict=False)
        theirs = _as_bicycleparameters_reads(path)  # uncertainties warns about std = 0
    for name in Benchmark.names():
        assert float(getattr(ours, name)) == pytest.approx(theirs[name], rel=1e-14, abs=1e-15), name
    model = Meijaard2007Model(Meijaard2007ParameterSet({"v": 0.0, **theirs}, True))
    for label, a, b in zip(("M", "C1", "K0", "K2"), bikejax.canonical(ours), model.form_reduced_canonical_matrices()):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-13, err_msg=label)


def test_principal_conversion_is_differentiable_and_checks_tied_entries():
    data = yaml.safe_load((DATA / "yaml" / "principal-browserjason.yml").read_text())["values"]
    values = {k: v for k, v in data.items() if k in PRINCIPAL}
    step = 1e-6  # d IBxx / d zP = 2 m_D m_P / (m_D + m_P) (zP - zD): the parallel axis term
    grad = jax.grad(lambda p: principal_to_benchmark(p).IBxx)(values)["zP"]
    expected = 2 * values["mD"] * values["mP"] / (values["mD"] + values["mP"]) * (values["zP"] - values["zD"])
    assert float(grad) == pytest.approx(expected, rel=1e-12)
    central = (
        principal_to_benchmark({**values, "zP": values["zP"] + step}).IBxx
        - principal_to_benchmark({**values, "zP": values["zP"] - step}).IBxx
    ) / (2 * step)
    assert float(grad) == pytest.approx(float(central), rel=1e-7)
    with pytest.raises(InvalidParameterError, match="zF must follow"):
        principal_to_benchmark({**values, "zF": 0.3})
    with pytest.raises(InvalidParameterError, match="missing kHbb"):
        principal_to_benchmark({k: v for k, v in values.items() if k != "kHbb"})


# --- YAML that the old hand-written reader misread ------------------------------


def _yaml(values: dict, indent: str = "  ") -> str:
    return "".join(f"{indent}{n}: {v!r}\n" for n, v in values.items())


BENCHMARK = {n: float(v) for n, v in bikejax.benchmark().to_dict().items()}
CASES = {
    "nested notes block": "values:\n" + _yaml(BENCHMARK) + "  notes:\n    c: 0.5\n",
    "document marker": "---\nparameterization: benchmark\nvalues:\n" + _yaml(BENCHMARK),
    "quoted keys": "values:\n" + "".join(f'  "{n}": {v!r}\n' for n, v in BENCHMARK.items()),
    "flow mapping": "values: {" + ", ".join(f"{n}: {v!r}" for n, v in BENCHMARK.items()) + "}\n",
    "value and std": "values:\n" + "".join(f"  {n}: {{value: {v!r}, std: 0.001}}\n" for n, v in BENCHMARK.items()),
    "text uncertainty": "values:\n" + "".join(f"  {n}: {v!r}+/-0.001\n" for n, v in BENCHMARK.items()),
    "byte order mark": "\ufeff" + _yaml(BENCHMARK, ""),
}


@pytest.mark.parametrize("case", CASES)
def test_valid_yaml_reads_as_pyyaml_reads_it(tmp_path, case):
    path = tmp_path / "bike.yml"
    path.write_text(CASES[case], encoding="utf-8")
    if case == "nested notes block":
        with pytest.warns(UserWarning, match="ignoring entries .*: notes"):
            assert bikejax.load(path) == bikejax.benchmark()  # c = 0.08, not the note's 0.5
    else:
        assert bikejax.load(path) == bikejax.benchmark()


def test_text_file_with_a_byte_order_mark_reads(tmp_path):
    path = tmp_path / "BikeBenchmark.txt"
    bikejax.save(bikejax.benchmark(), path)
    path.write_bytes(b"\xef\xbb\xbf" + path.read_bytes())
    assert bikejax.load(path) == bikejax.benchmark()


# --- bad files: each error names the file, the parameter and the line


@pytest.mark.parametrize("suffix", [".txt", ".yml"])
def test_a_parameter_given_twice_is_named_with_its_lines(tmp_path, suffix):
    path = tmp_path / f"BikeBenchmark{suffix}"
    bikejax.save(bikejax.benchmark(), path)
    extra = "c = 0.5\n" if suffix == ".txt" else "  c: 0.5\n"
    path.write_text(path.read_text() + extra)
    lines = path.read_text().splitlines()
    first = next(i for i, line in enumerate(lines, 1) if line.strip().startswith("c"))
    with pytest.raises(
        InvalidParameterError, match=rf"BikeBenchmark.*'c' given twice \(lines {first} and {len(lines)}\)"
    ):
        bikejax.load(path)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "not a text file"),
        ("w = 1.02\nc = 0.08\xe9\n".encode("latin-1"), "not a UTF-8 text file"),
    ],
)
@pytest.mark.parametrize("suffix", [".txt", ".yml"])
def test_binary_and_non_utf8_files_are_named(tmp_path, content, message, suffix):
    path = tmp_path / f"odd{suffix}"
    path.write_bytes(content)
    with pytest.raises(InvalidParameterError, match=f"odd{suffix}: {message}"):
        bikejax.load(path)


def test_a_directory_is_named_as_such(tmp_path):
    with pytest.raises(IsADirectoryError, match="is a directory"):
        bikejax.load(tmp_path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("values: [1, 2]\n", "'values' must be a mapping"),
        ("- w\n- c\n", "expected a mapping .* got list"),
        ("values:\n  w: [1\n", r"line \d+: not valid YAML"),
        ("parameterization: Meijaard2007WithFeedback\nvalues:\n  w: 1.0\n", "unsupported parameterization 'Meij"),
        ("values:\n" + _yaml({**BENCHMARK, "w": True}), "cannot read the value of 'w': True"),
        ("values:\n" + _yaml(BENCHMARK).replace("  c: 0.08", "  c: {mean: 0.08}"), "value of 'c'"),
    ],
)
def test_malformed_yaml_is_named(tmp_path, text, message):
    path = tmp_path / "bad.yml"
    path.write_text(text)
    with pytest.raises(InvalidParameterError, match=message):
        bikejax.load(path)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(text=st.text(max_size=200), suffix=st.sampled_from([".txt", ".yml"]))
def test_random_text_loads_or_raises_a_named_error(tmp_path, text, suffix):
    path = tmp_path / f"fuzz{suffix}"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            bikejax.load(path)
        except InvalidParameterError as error:
            assert "fuzz" in str(error) or "Benchmark" in str(error)
