"""The published reference data ship in tests/data/reference, identical to where new ones arrive."""

import pathlib

import pytest
from conftest import REFERENCE

ARRIVALS = pathlib.Path(__file__).resolve().parents[2] / "shared" / "reference"
SHIPPED = sorted(p.name for p in REFERENCE.iterdir() if p.name != "README.md")


def test_every_shipped_reference_has_its_source_named():
    readme = (REFERENCE / "README.md").read_text()
    assert SHIPPED
    for name in SHIPPED:
        assert f"`{name}`" in readme, f"tests/data/reference/README.md does not name the source of {name}"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_copy_equals_the_arrived_reference(name):
    if not ARRIVALS.is_dir():
        pytest.skip("no ../shared/reference beside this checkout to compare the shipped copies with")
    arrived = ARRIVALS / name
    assert arrived.exists(), f"{name} ships in tests/data/reference but is no longer in {ARRIVALS}"
    assert (REFERENCE / name).read_bytes() == arrived.read_bytes(), f"the shipped {name} differs from {arrived}"
