"""The published reference data ship in tests/data/reference, identical to where new ones arrive."""

import pathlib

from conftest import REFERENCE

ARRIVALS = pathlib.Path(__file__).resolve().parents[2] / "shared" / "reference"
SHIPPED = sorted(p.name for p in REFERENCE.iterdir() if p.name != "README.md")


def test_every_shipped_reference_has_its_source_named():
    readme = (REFERENCE / "README.md").read_text()
    assert SHIPPED
    for name in SHIPPED:
        assert f"`{name}`" in readme, f"tests/data/reference/README.md does not name the source of {name}"


def test_shipped_copies_equal_the_arrived_references():
    """Where ../shared/reference exists beside the checkout (a developer's machine, CI), every
    shipped file is identical to the one there; a fresh clone without it compares nothing."""
    arrived = {name: ARRIVALS / name for name in SHIPPED if ARRIVALS.is_dir()}
    for name, path in arrived.items():
        assert path.exists(), f"{name} ships in tests/data/reference but is no longer in {ARRIVALS}"
        assert (REFERENCE / name).read_bytes() == path.read_bytes(), f"the shipped {name} differs from {path}"
