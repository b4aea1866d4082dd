"""A bicycle composed of parts: a base bicycle (`Benchmark` or `Multibody`, a rigid rider
and knife-edge wheels that do not slip) and optional parts in named slots, in the style of
BRiM (mechmotum/symbrim: a bicycle, a rider and their connections as submodels).

Slots, in the order the models apply them: `rider` (e.g. a leaning upper body), `arms`
(passive arms on the handlebar), `wheels` (e.g. toroidal crowns), `tyres` (lateral slip),
`controller` (a control law closing the loop). An empty slot is the Whipple bicycle's
part. A bare `Benchmark` or `Multibody` is a valid model everywhere, and
`Bicycle(base)` with every slot empty gives the same results.

A part is a pytree with its own parameters, units and validity rules (usually a
`ParameterSet`), and a class attribute `slot` naming the slot it fills. The models ask
the parts for their contributions through hooks (`docs/composition.md` gives the
contract): `linear_terms(system, bicycle) -> system` adds to the second-order linear model
(`bikejax/_linear/system.py`), `state_space_terms(bicycle, speed, A, B) -> (A, B)`
changes its first-order form (added states, a closed loop). A model that a part does not
yet support raises a clear error naming the part.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax

from .benchmark import Benchmark
from .multibody import Multibody, as_benchmark
from .validity import InvalidParameterError

__all__ = [
    "SLOTS",
    "Bicycle",
    "as_bicycle",
    "as_linear",
    "base_of",
    "get_parameter",
    "parameter_names",
    "parameter_range",
    "parts_of",
    "with_parameter",
]

SLOTS: tuple[str, ...] = ("rider", "arms", "wheels", "tyres", "controller")
"""The part slots of a `Bicycle`, in the order the models apply them."""


@dataclasses.dataclass(frozen=True, repr=False)
class Bicycle:
    """A bicycle composed of a base and parts (module docstring).

        bike = Bicycle(benchmark(), arms=PassiveArms(stiffness=5.0, damping=0.9, inertia=0.0))

    Every leaf is traced under jit/vmap/grad, so a part's parameters are free parameters
    for sweeps, gradients and `optimize` like the base's. Filling or emptying a slot
    changes the pytree's structure (a new program); changing a value does not.
    """

    base: Benchmark | Multibody
    rider: Any = None
    arms: Any = None
    wheels: Any = None
    tyres: Any = None
    controller: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.base, (Benchmark, Multibody)):
            got = type(self.base).__name__
            raise InvalidParameterError(f"Bicycle: base must be a Benchmark or a Multibody, got {got}")
        for slot in SLOTS:
            part = getattr(self, slot)
            if part is None:
                continue
            filled = getattr(part, "slot", None)
            if filled != slot:
                what = f"a part for the {filled} slot" if filled else "not a part"
                raise InvalidParameterError(
                    f"Bicycle: {slot} must be a part for the {slot} slot, got {type(part).__name__} ({what})"
                )
            misfit = part.misfit(self.base) if hasattr(part, "misfit") else None
            if misfit:
                raise InvalidParameterError(
                    f"Bicycle: the {slot} part {type(part).__name__} does not fit the base: {misfit}"
                )

    def parts(self) -> dict[str, Any]:
        """The filled slots, `{slot: part}`, in `SLOTS` order."""
        return {slot: getattr(self, slot) for slot in SLOTS if getattr(self, slot) is not None}

    def replace(self, **changes: Any) -> Bicycle:
        """A copy with the base or some slots changed (None empties a slot)."""
        unknown = sorted(set(changes) - {"base", *SLOTS})
        if unknown:
            raise InvalidParameterError(
                f"Bicycle: unknown slot(s) {', '.join(unknown)}; the slots are base, {', '.join(SLOTS)}"
            )
        return dataclasses.replace(self, **changes)

    def validate(self) -> Bicycle:
        """Check the base and every part (concrete values); return `self` or raise."""
        self.base.validate()
        for part in self.parts().values():
            if hasattr(part, "validate"):
                part.validate()
        return self

    def valid(self) -> Any:
        """Whether the base and every part are physical, as a boolean array; traceable."""
        flag = self.base.valid()
        for part in self.parts().values():
            if hasattr(part, "valid"):
                flag = flag & part.valid()
            if hasattr(part, "fits"):
                flag = flag & part.fits(self.base)
        return flag

    def __repr__(self) -> str:
        parts = "".join(f", {slot}={part!r}" for slot, part in self.parts().items())
        return f"Bicycle({self.base!r}{parts})"


def _flatten(bike: Bicycle) -> tuple[tuple[tuple[Any, Any], ...], None]:
    names = ("base", *SLOTS)
    return tuple((jax.tree_util.GetAttrKey(n), getattr(bike, n)) for n in names), None


def _unflatten(_: None, children: Any) -> Bicycle:  # bypasses the checks, like `parameter_set`
    bike = object.__new__(Bicycle)
    for name, child in zip(("base", *SLOTS), children):
        object.__setattr__(bike, name, child)
    return bike


jax.tree_util.register_pytree_with_keys(Bicycle, _flatten, _unflatten)


def as_bicycle(model: Benchmark | Multibody | Bicycle) -> Bicycle:
    """`model` as a `Bicycle` (a bare base gets every slot empty)."""
    return model if isinstance(model, Bicycle) else Bicycle(model)


def base_of(model: Benchmark | Multibody | Bicycle) -> Benchmark | Multibody:
    """The base bicycle of a model."""
    return model.base if isinstance(model, Bicycle) else model


def parts_of(model: Benchmark | Multibody | Bicycle) -> dict[str, Any]:
    """The filled slots of a model (none for a bare base)."""
    return model.parts() if isinstance(model, Bicycle) else {}


def parameter_names(model: Benchmark | Multibody | Bicycle) -> tuple[str, ...]:
    """The free parameters of a model by name: the base's fields ("R_f"), then each part's
    as "slot.field" ("arms.stiffness"), in `SLOTS` order."""
    bike = as_bicycle(model)
    names = list(bike.base.names())
    for slot, part in bike.parts().items():
        names += [f"{slot}.{field}" for field in part.names()]
    return tuple(names)


def _split_name(bike: Bicycle, name: str, caller: str) -> tuple[str | None, str]:
    slot, _, field = name.rpartition(".")
    owner = bike.base if not slot else getattr(bike, slot, None) if slot in SLOTS else None
    if owner is None or field not in owner.names():
        known = ", ".join(parameter_names(bike))
        raise InvalidParameterError(f"{caller}: unknown parameter {name!r}; the model's parameters are {known}")
    return slot or None, field


def with_parameter(model: Benchmark | Multibody | Bicycle, name: str, value: Any) -> Any:
    """`model` with the parameter `name` ("R_f", "arms.stiffness": `parameter_names`) set
    to `value` (traceable: no checks on traced values), the base's tied fields following."""
    slot, field = _split_name(as_bicycle(model), name, "with_parameter")
    if slot is None:
        base = base_of(model)
        values = base.to_dict() | {field: value}
        kind = type(base)
        rebuilt = jax.tree.unflatten(jax.tree.structure(base), list((values | kind.validity.tie(values)).values()))
        return model.replace(base=rebuilt) if isinstance(model, Bicycle) else rebuilt
    assert isinstance(model, Bicycle)
    part = getattr(model, slot)
    leaves = [value if n == field else getattr(part, n) for n in part.names()]
    changed = jax.tree.unflatten(jax.tree.structure(part), leaves)
    return model.replace(**{slot: changed})


def get_parameter(model: Benchmark | Multibody | Bicycle, name: str) -> Any:
    """The value of the parameter `name` of a model (`parameter_names`)."""
    bike = as_bicycle(model)
    slot, field = _split_name(bike, name, "get_parameter")
    return getattr(bike.base if slot is None else getattr(bike, slot), field)


def parameter_range(model: Benchmark | Multibody | Bicycle, name: str) -> tuple[float, float]:
    """The interval the parameter `name` may take on its own (its owner's `validity.range`)."""
    bike = as_bicycle(model)
    slot, field = _split_name(bike, name, "parameter_range")
    return (bike.base if slot is None else getattr(bike, slot)).validity.range(field)


def as_linear(model: Any) -> Any:
    """A model as the linear models take it cheapest: a bare base as a `Benchmark`
    (`as_benchmark`), a `Bicycle` as it is (`linear_system` converts its base)."""
    return model if isinstance(model, Bicycle) else as_benchmark(model)
