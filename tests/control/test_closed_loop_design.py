"""Design through simulation: `optimize` on a nonlinear closed-loop cost, reverse mode
through the integrator, with respect to the controller's gains and the bicycle together."""

import numpy as np
import pytest

import bikejax
from bikejax.control import StateFeedback, closed_loop_cost

K = np.array([[0.0, 0.0, 0.0, 0.0], [20.0, 2.0, 5.0, 0.5]])  # roll-torque row zero: its gains start at 0


def cost(model):
    return closed_loop_cost(model, 3.0, 1.0, dt=0.02)


def moved(model, name, step):
    """`model` with the parameter `name` ("c" or "controller.<gain>") moved by `step`."""
    if name.startswith("controller."):
        gain = name.partition(".")[2]
        return model.replace(controller=model.controller.replace(**{gain: getattr(model.controller, gain) + step}))
    return model.replace(base=model.base.replace(**{name: getattr(model.base, name) + step}))


@pytest.mark.slow
def test_optimize_lowers_a_closed_loop_cost_of_gains_and_trail_with_exact_gradients():
    model = bikejax.Bicycle(bikejax.benchmark(), controller=StateFeedback(K))
    free = ["c", "controller.kTphi_phid", "controller.kTdel_phid"]
    result = bikejax.optimize(model, cost, free, steps=3)
    assert result.steps == 3
    assert result.value < 0.97 * result.history.objective[0]
    h = 1e-5
    for name in free:
        fd = (float(cost(moved(result.bike, name, h))) - float(cost(moved(result.bike, name, -h)))) / (2 * h)
        assert result.gradient[name] == pytest.approx(fd, rel=1e-6), name
