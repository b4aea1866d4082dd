"""Batched sweeps, the stability influence index (seed Table 7) and elasticities."""

import csv
import json
import os
import subprocess
import sys
import textwrap
import warnings

import jax
import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pytest
import scipy.stats
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bikejax
from bikejax import Benchmark, Multibody, to_benchmark, to_multibody
from bikejax._cli import main
from bikejax._multibody.linearize import linearize
from bikejax._parameters.validity import lenient_triangle_inequality
from bikejax._studies import runner, variants
from bikejax._studies.influence import rank_correlation

# Fields of the 28 that the upright linear model cannot see: a wheel's I_yy (vertical
# diametral axis; Meijaard's axisymmetric wheel uses I_xx), the rear and front frames'
# I_zz (pitch axis: no pitch motion in the linear model).
NO_LINEAR_EFFECT = ("I_yy1", "I_zz2", "I_zz3", "I_yy4")


@pytest.fixture(scope="module")
def mb():
    return to_multibody(bikejax.benchmark())


@pytest.fixture(scope="module")
def study(mb):
    return bikejax.influence_index(mb)


def test_parameters_without_linear_effect_give_exactly_zero(study):
    for name in NO_LINEAR_EFFECT:
        h = study.names.index(name)
        assert study.index[h] == 0.0, name
        assert np.all(study.weave[h] == study.weave[h, 0]) and np.all(study.capsize[h] == study.capsize[h, 0])
    nonzero = [n for n, s in zip(study.names, study.index) if s != 0.0]
    assert len(nonzero) == 24


@pytest.mark.slow
def test_the_fast_path_equals_the_multibody_linearization(mb):
    """`to_benchmark` + closed-form speeds against the autodiff linearization of the DAE,
    and the four fields left out by `to_benchmark` truly have no effect on it (wheels kept
    axisymmetric: the wheel's I_xx and I_yy scaled together)."""
    base = variants.base_row(mb)
    names = Multibody.names()
    changes = [
        {}, {"I_zz2": 1.5}, {"I_zz3": 1.5}, {"I_xx1": 1.5, "I_yy1": 1.5}, {"I_xx4": 0.6, "I_yy4": 0.6},
        {"R_f": 1.2}, {"epsilon": 1.3}, {"beta": 0.7, "x_G2": 1.2, "I_xy2": 0.8},
    ]  # fmt: skip
    rows = np.tile(base, (len(changes), 1))
    for row, change in zip(rows, changes):
        for name, factor in change.items():
            row[names.index(name)] *= factor

    @jax.jit
    def multibody_speeds(rows):
        def one(row):
            bike = variants.unchecked(Multibody, list(row))
            model = linearize(bike)
            return jnp.stack(bikejax.critical_speeds(model))

        return jax.vmap(one)(rows)

    exact = np.asarray(multibody_speeds(jnp.asarray(rows)))
    fast = runner.run_variants(Multibody, rows, None, None, None, None)
    np.testing.assert_allclose(np.stack([fast["weave"], fast["capsize"]], -1), exact, rtol=1e-10)
    np.testing.assert_allclose(exact[1:3], exact[[0, 0]], rtol=1e-12)  # I_zz2, I_zz3: no effect
    # the axisymmetric wheel's inertia enters through I_xx alone in the fast path
    only_xx = bikejax.sweep(mb, {"I_xx1": [1.5 * mb.I_xx1], "I_yy1": [mb.I_yy1]})
    np.testing.assert_allclose([only_xx.weave[0], only_xx.capsize[0]], exact[3], rtol=1e-10)


@pytest.mark.slow
def test_batched_sweep_equals_a_loop_of_single_evaluations(mb):
    values = np.linspace(0.25, 0.5, 7)
    result = bikejax.sweep(mb, "R_f", values, speeds=[3.0, 5.0])
    for i, r_f in enumerate(values):
        single = mb.replace(R_f=r_f, z_G4=r_f)  # validated; the front wheel centre at its axle
        bench = to_benchmark(single)
        weave, capsize = bikejax.critical_speeds(bench)
        assert result.weave[i] == pytest.approx(float(weave), rel=1e-14)
        assert result.capsize[i] == pytest.approx(float(capsize), rel=1e-14)
        np.testing.assert_allclose(result.eigenvalues[i], bikejax.eigenvalues(bench, [3.0, 5.0]), rtol=1e-13)
    bench = bikejax.benchmark()
    trails = np.linspace(0.0, 0.15, 5)
    on_benchmark = bikejax.sweep(bench, {"c": trails, "mB": np.full(5, 60.0)})
    for i, c in enumerate(trails):
        expected = bikejax.critical_speeds(bench.replace(c=c, mB=60.0))
        np.testing.assert_allclose([on_benchmark.weave[i], on_benchmark.capsize[i]], expected, rtol=1e-14)


def test_grid_is_the_cartesian_product(mb):
    axes = {"R_f": [0.3, 0.35, 0.4], "m_2": [75.0, 95.0]}
    result = bikejax.sweep(mb, bikejax.grid(axes))
    assert result.weave.shape == (6,)
    np.testing.assert_array_equal(result.values["R_f"], [0.3, 0.3, 0.35, 0.35, 0.4, 0.4])
    k = 3  # (R_f = 0.35, m_2 = 95)
    expected = bikejax.critical_speeds(to_benchmark(mb.replace(m_2=95.0)))
    np.testing.assert_allclose([result.weave[k], result.capsize[k]], expected, rtol=1e-14)


@pytest.mark.slow
def test_invalid_variants_finish_and_are_flagged(mb):
    masses = np.array([-1.0, 0.0, np.nan, 85.0])
    result = bikejax.sweep(mb, "m_2", masses, speeds=np.linspace(0, 10, 5))
    np.testing.assert_array_equal(result.valid, [False, False, False, True])
    assert np.all(np.isnan(result.weave[:3])) and np.all(np.isnan(result.eigenvalues[:3]))
    assert result.stable[3] and np.isfinite(result.width[3])
    # geometry that does not close, a steer axis past horizontal, a non positive-definite tensor
    # L_f < 0 (the front axle's foot on the steer axis above C) is a bicycle,
    # for the sweep as for the constructor: L_f's sign depends on the choice of beta
    assert bikejax.sweep(mb, "R_f", [1.5]).valid[0]
    assert float(bikejax.multibody_geometry(mb.replace(R_f=1.5, z_G4=1.5))["L_f"]) < 0
    assert not bikejax.sweep(mb, "epsilon", [2.0]).valid[0]
    assert not bikejax.sweep(mb, "I_xy2", [-6.0]).valid[0]  # I_xx2 I_yy2 < I_xy2^2
    # a physical bicycle without a self-stable band: valid, not stable, NaN width
    long = bikejax.sweep(mb, "W_b", [1.5])
    assert long.valid[0] and not long.stable[0] and np.isnan(long.width[0]) and np.isnan(long.weave[0])
    # stable above its weave speed at every speed: an open band, capsize = inf
    bench = bikejax.benchmark()
    heavy = bikejax.sweep(bench, {"IFyy": [0.05, 0.28], "IRyy": [0.5, 0.12]})
    assert heavy.stable[0] and heavy.capsize[0] == np.inf and heavy.width[0] == np.inf
    fields = {**bench.to_dict(), "IFyy": 0.05, "IRyy": 0.5}  # breaks the triangle inequality: unflatten
    heavy_bike = jax.tree.unflatten(jax.tree.structure(bench), [fields[n] for n in bench.names()])
    eigs = bikejax.eigenvalues(heavy_bike, heavy.weave[0] + np.array([0.01, 10, 1000]))
    assert np.all(np.asarray(eigs).real < 0)
    assert heavy.capsize[1] == pytest.approx(6.02426201538837, rel=1e-13)


SWEEPABLE = {
    Benchmark: Benchmark.names(),
    Multibody: tuple(n for n in Multibody.names() if n not in variants.TIED + variants.ASYMMETRIC),
}
ANGLES = ("lam", "epsilon", "beta")


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_constructor_accepts_a_variant_iff_sweep_marks_it_valid(mb, data):
    """One definition of validity (`validity.py`): `sweep`'s flag and the constructor (its
    physical conditions; the inertia tolerances only warn, as in sweeps) agree on random
    variants: parameters scaled by -1.5 ... 2.5 (angles drawn in -2.7 ... 2.7 rad)."""
    kind = data.draw(st.sampled_from([Benchmark, Multibody]))
    base = bikejax.benchmark() if kind is Benchmark else mb
    names = data.draw(st.lists(st.sampled_from(SWEEPABLE[kind]), min_size=1, max_size=3, unique=True))
    # no subnormal values: XLA on CPU flushes them to zero (w = 1e-313 is 0 in a sweep)
    normal = st.floats(-1.5, 2.5).filter(lambda k: k == 0 or abs(k) > 1e-200)
    factor = st.one_of(normal, st.sampled_from([0.0, -1.0, 0.5]))
    draws = {
        n: st.floats(-2.0, 2.0) if n in ANGLES else factor.map(lambda k, n=n: k * float(getattr(base, n)))
        for n in names
    }
    rows = data.draw(st.lists(st.fixed_dictionaries(draws), min_size=16, max_size=16))
    flags = bikejax.sweep(base, {n: [r[n] for r in rows] for n in names}).valid
    for row, flag in zip(rows, flags):
        with warnings.catch_warnings(), lenient_triangle_inequality():
            warnings.simplefilter("ignore")
            try:
                base.replace(**row | kind.validity.tie(base.to_dict() | row))
                accepted = True
            except bikejax.InvalidParameterError:
                accepted = False
        assert accepted == flag, row


def test_names_that_cannot_be_swept_raise(mb):
    with pytest.raises(ValueError, match="unknown"):
        bikejax.sweep(mb, "nope", [1.0])
    with pytest.raises(ValueError, match="follow their axles"):
        bikejax.sweep(mb, "z_G4", [0.3])
    with pytest.raises(ValueError, match="symmetry"):
        bikejax.sweep(mb, "y_G2", [0.01])
    with pytest.raises(ValueError, match="one length"):
        bikejax.sweep(mb, {"R_f": [0.3, 0.4], "m_2": [80.0]})
    with pytest.raises(ValueError, match="single bicycle"):
        bikejax.sweep(bikejax.Benchmark(**{**bikejax.benchmark().to_dict(), "c": np.array([0.07, 0.08])}), "w", [1.0])


def test_influence_index_follows_eq_55_and_compiles_once(mb, study):
    h = study.names.index("x_G2")
    direct = bikejax.sweep(mb, "x_G2", study.kappa * float(mb.x_G2))
    width = direct.capsize - direct.weave
    assert study.index[h] == pytest.approx(1 - width.min() / width.max(), rel=1e-14)
    cache = runner.evaluate_rows._cache_size()
    again = bikejax.influence_index(mb, kappa=np.linspace(0.8, 1.2, 101))
    assert runner.evaluate_rows._cache_size() == cache  # same shape: no recompilation
    assert np.all(again.index <= study.index + 1e-12)  # a narrower range moves less


def test_table7_reproduction(study):
    """kappa = 0.5 ... 1.5 reproduces the seed's Table 7 for R_r, R_f, x_G2, z_G2, I_xx2
    to 0.013; overall rank correlation 0.79 (disagreements: see the notebook)."""
    ours = dict(zip(study.names, study.index))
    for name in ("R_r", "R_f", "x_G2", "z_G2", "I_xx2"):
        assert ours[name] == pytest.approx(bikejax.pappalardo2021.TABLE7[name], abs=0.013), name
    seed = [bikejax.pappalardo2021.TABLE7[n] for n in study.names]
    assert scipy.stats.spearmanr(study.index, seed).statistic == pytest.approx(0.786, abs=0.005)
    ties = ([1, 2, 2, 4], [10, 30, 20, 40])  # the CLI's rank correlation, ties averaged as SciPy does
    assert rank_correlation(*ties) == pytest.approx(scipy.stats.spearmanr(*ties).statistic, rel=1e-14)
    top = {n for _, n in sorted(zip(-study.index, study.names))[:6]}
    assert top & set(bikejax.pappalardo2021.FIGURE_STUDIES) == {"R_f", "epsilon", "x_G2", "I_zz4"}
    assert bikejax.pappalardo2021.classify([0.3, 0.31, 0.5, np.nan]) == ("low", "medium", "high", "n/a")
    assert (
        bikejax.pappalardo2021.TABLE7_CLASSES["m_3"] == "medium"
        and bikejax.pappalardo2021.TABLE7_CLASSES["m_2"] == "high"
    )


def test_elasticities_match_central_differences(mb):
    result = bikejax.elasticities(mb)
    assert len(result.names) == 46 and "g" not in result.names
    w0 = float(result.width)
    step = 1e-5
    for k, name in enumerate(result.names):
        value = result.values[k]
        if value == 0.0 or name in variants.TIED or name in variants.ASYMMETRIC:
            assert result.elasticity[k] == 0.0, name
            continue
        pair = bikejax.sweep(mb, name, [value * (1 + step), value * (1 - step)])
        central = (pair.width[0] - pair.width[1]) / (2 * step) / w0
        assert result.elasticity[k] == pytest.approx(central, rel=1e-6, abs=1e-12), name
    for name in NO_LINEAR_EFFECT:
        assert result.elasticity[result.names.index(name)] == 0.0


@pytest.mark.slow
def test_sharded_and_unsharded_results_are_identical(tmp_path):
    script = textwrap.dedent(
        """
        import jax, numpy as np
        import bikejax
        from bikejax import to_multibody
        assert len(jax.devices()) == 4
        mb = to_multibody(bikejax.benchmark())
        kappa = np.linspace(0.5, 1.5, 13)  # 28 x 13 = 364 variants, padded to chunks of 4
        plain = bikejax.influence_index(mb, kappa=kappa)
        sharding = bikejax.batch_sharding()
        done = []
        sharded = bikejax.influence_index(mb, kappa=kappa, sharding=sharding, chunk_size=50,
                                          progress=lambda i, n: done.append((i, n)))
        for field in ("index", "weave", "capsize", "valid", "stable"):
            np.testing.assert_array_equal(getattr(plain, field), getattr(sharded, field))
        assert done[-1] == (364, 364) and len(done) == 7  # chunks of 52 (a multiple of 4)
        mesh = jax.sharding.Mesh(jax.devices(), ("batch",))
        values = np.linspace(0.3, 0.45, 10)
        a = bikejax.sweep(mb, "R_f", values, sharding=mesh, speeds=[4.0, 6.0])
        b = bikejax.sweep(mb, "R_f", values, speeds=[4.0, 6.0])
        np.testing.assert_array_equal(a.capsize, b.capsize)
        np.testing.assert_array_equal(a.weave, b.weave)
        # eigenvalues: per-device batches of 3 instead of 10 vectorize differently
        print(np.max(np.abs(a.eigenvalues - b.eigenvalues) / np.abs(b.eigenvalues)))
        np.testing.assert_allclose(a.eigenvalues, b.eigenvalues, rtol=1e-14)
        print("ok")
        """
    )
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=4", JAX_PLATFORMS="cpu")
    run = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip().endswith("ok")


def test_tables_round_trip(tmp_path, study, mb):
    bikejax.write_csv(study, tmp_path / "t.csv")
    with open(tmp_path / "t.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["name"] for r in rows] == list(study.names)
    assert float(rows[1]["index"]) == study.index[1] and rows[1]["paper_index"] == "0.9424"
    bikejax.write_json(study, tmp_path / "t.json")
    data = json.loads((tmp_path / "t.json").read_text())
    assert data["kappa"] == study.kappa.tolist()
    assert data["curves"]["R_f"]["weave"] == study.weave[1].tolist()
    swept = bikejax.sweep(mb, "W_b", [1.5, 1.02])
    bikejax.write_json(swept, tmp_path / "s.json")
    records = json.loads((tmp_path / "s.json").read_text())["rows"]
    assert records[0]["width"] is None and records[0]["stable"] is False and records[1]["valid"] is True
    bikejax.write_csv(bikejax.elasticities(mb), tmp_path / "e.csv")
    assert len((tmp_path / "e.csv").read_text().splitlines()) == 47


def test_plots(study):
    fig, ax = bikejax.plot.influence_bars(study)
    assert len(ax.patches) == 56
    plt.close(fig)
    fig, axes = bikejax.plot.critical_speed_curves(study)
    assert axes.shape == (2, 3) and axes[0, 0].get_title().startswith("$R_f$")  # TeX label
    plt.close(fig)

    class Runs:  # the fields of a batched trajectory that the panels read
        t = np.linspace(0, 1, 11)
        roll = np.zeros((3, 11))
        steer = np.ones((3, 11))

    fig, axes = bikejax.plot.trajectory_panels(Runs, (0.3, 0.35, 0.45), "R_f")
    assert len(axes[1].get_lines()) == 3
    plt.close(fig)


def test_cli_influence(tmp_path, capsys):
    out, png = tmp_path / "i.json", tmp_path / "bars.png"
    assert main(["influence", "--kappa", "0.5:1.5:11", "--json", str(out), "--plot", str(png)]) == 0
    printed = capsys.readouterr()
    assert "R_f" in printed.out and "Spearman" in printed.out and "100%" in printed.err
    assert len(json.loads(out.read_text())["rows"]) == 28 and png.stat().st_size > 10_000
    assert main(["influence", "--kappa", "1:2"]) == 2
    assert "--kappa" in capsys.readouterr().err
