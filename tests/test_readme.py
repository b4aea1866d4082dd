"""The examples in README.md, the documentation pages and the docstrings give the numbers they show.

Each Markdown file runs as one session, in a scratch folder where `tests/` is the repository's:
its `>>>` examples as a doctest, then its ```python blocks in order (they build on each other,
like the cells of a notebook). Each module's docstrings run as doctests too. Outputs compare as
printed (`ELLIPSIS` and `NORMALIZE_WHITESPACE`), so an example shows rounded numbers. The
README's examples are in the fast loop; the pages' and a few docstrings' compile for minutes and
are `slow`.
"""

import doctest
import importlib
import pathlib
import re

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = pathlib.Path(__file__).resolve().parents[1]
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
NOT_RUN = {"docs/xla_notes.md"}  # its blocks reproduce an XLA deadlock
SLOW_MODULES = {"bikejax._simulate.integrate", "bikejax._turns.steady"}  # a simulate or a turn: 30 s or more


def pages() -> list:
    found = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    out = []
    for path in found:
        name = str(path.relative_to(ROOT))
        text = path.read_text()
        if name in NOT_RUN or (">>> " not in text and "```python" not in text):
            continue
        marks = [] if name == "README.md" else [pytest.mark.slow]
        out.append(pytest.param(path, id=name, marks=marks))
    return out


def run(test: doctest.DocTest) -> None:
    runner, report = doctest.DocTestRunner(optionflags=FLAGS), []
    runner.run(test, out=report.append)
    assert runner.failures == 0, "".join(report)


@pytest.mark.parametrize("path", pages())
def test_markdown_examples(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tests").symlink_to(ROOT / "tests")
    text, namespace = path.read_text(), {}
    run(doctest.DocTestParser().get_doctest(text, namespace, str(path.relative_to(ROOT)), str(path), 0))
    for block in re.findall(r"^```python\n(.*?)^```", text, flags=re.S | re.M):
        exec(compile(block, str(path), "exec"), namespace)


def modules() -> list:
    names = sorted(
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for p in (ROOT / "bikejax").rglob("*.py")
    )
    out = []
    for name in names:
        source = (ROOT / name.replace(".", "/")).with_suffix(".py")
        if not source.exists():
            source = ROOT / name.replace(".", "/") / "__init__.py"
        if ">>> " in source.read_text():
            marks = [pytest.mark.slow] if name in SLOW_MODULES else []
            out.append(pytest.param(name, id=name, marks=marks))
    return out


@pytest.mark.parametrize("name", modules())
def test_docstring_examples(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    module = importlib.import_module(name)
    tests = [t for t in doctest.DocTestFinder().find(module) if t.examples]
    assert tests, f"{name} has '>>> ' in its source but no docstring example"
    for test in tests:
        run(test)
