"""`simulate`'s solver objects against the keywords they replace: every deprecated keyword
still works, warns with the solver to write instead, and gives the same run.

The runs share the compiled programs of the other files: RK4 at 1 ms over 5 s (every step
saved, with diagnostics) and the default adaptive run (501 samples)."""

import numpy as np
import pytest

import bikejax
from bikejax import DOP853, RK4

BIKE = bikejax.benchmark()


@pytest.mark.parametrize(
    "args, old, solver",
    [
        ((1e-3,), {}, RK4(dt=1e-3)),
        ((), dict(dt=1e-3), RK4(dt=1e-3)),
        ((), dict(dt=1e-3, save_every=1), RK4(dt=1e-3, save_every=1)),
        ((), dict(dt=1e-3, unroll=1), RK4(dt=1e-3, unroll=1)),
        ((), dict(dt=1e-3, max_steps=10_000), RK4(dt=1e-3, max_steps=10_000)),
        ((), dict(rtol=1e-10, atol=1e-12), DOP853(rtol=1e-10, atol=1e-12)),
        ((), dict(atol=1e-9), DOP853(atol=1e-9)),
        ((), dict(method="dop853"), DOP853()),
        ((), dict(dt0=1e-3), DOP853(dt0=1e-3)),
        ((), dict(max_steps=500), DOP853(max_steps=500)),
    ],
)
def test_each_deprecated_keyword_warns_with_its_replacement_and_gives_the_same_run(args, old, solver):
    """Among them the runs `simulate(bike, 5.0, 5.0, solver=RK4(dt=1e-3))` and
    `solver=DOP853(rtol=1e-10, atol=1e-12)` against the keywords of 0.1."""
    names = (["dt (positional)"] if args else []) + [f"{k}=" for k in old]
    with pytest.warns(DeprecationWarning, match="since 2026-12-17, 0.2.0 and will be removed in 0.3.0") as caught:
        before = bikejax.simulate(BIKE, 5.0, 5.0, *args, roll_rate=0.5, **old)
    message = str(caught[0].message)
    assert all(name.split(" ")[0] in message for name in names), message
    assert f"solver=bikejax.{type(solver).__name__}(" in message, message
    after = bikejax.simulate(BIKE, 5.0, 5.0, roll_rate=0.5, solver=solver)
    assert int(before.status) == int(after.status) and int(before.steps) == int(after.steps)
    for name in ("t", "roll", "steer", "heading", "rear_contact"):
        np.testing.assert_allclose(getattr(before, name), getattr(after, name), rtol=0, atol=1e-12, err_msg=name)


def test_the_warning_writes_the_call_to_make():
    with pytest.warns(DeprecationWarning) as caught:
        bikejax.simulate(BIKE, 5.0, 0.01, 1e-3, save_every=5, diagnostics=False)
    assert "write solver=bikejax.RK4(dt=0.001, save_every=5) instead" in str(caught[0].message)
    with pytest.raises(ValueError, match="simulate: pass either solver= or the deprecated keywords rtol"):
        bikejax.simulate(BIKE, 5.0, 1.0, rtol=1e-6, solver=DOP853())
    with pytest.raises(TypeError, match="unexpected keyword argument 'rtoll'"):
        bikejax.simulate(BIKE, 5.0, 1.0, rtoll=1e-6)


def test_repr_shows_every_field():
    assert repr(DOP853(rtol=1e-6)) == "DOP853(rtol=1e-06, atol=1e-10, dt0=0.01, max_steps=1000000)"
    assert repr(bikejax.Tsit5()).startswith("Tsit5(rtol=1e-08")
