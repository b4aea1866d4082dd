"""The documentation tells the truth about the repository.

- Every repository path named in backticks in a Markdown file or a docstring exists. A backtick
  span is a path when it has no whitespace and is made of path characters (letters, digits,
  `_ . - / *`), and either contains `/` with a first part that is a top-level entry of the
  repository or a known file extension (`PATH_EXTENSIONS`), or has no `/` and ends in `.py`,
  `.md` or `.ipynb` (then a tracked file of that name must exist somewhere). A slashed path is
  looked up from the repository root, from the naming file's folder and from `bikejax/`; `*`
  is a glob that must match something. Paths outside the repository (`../...`) and spans with
  placeholders (`<Name>`) are not repository paths.
- Every dotted name in backticks that starts with `bikejax.` or with a private module name
  (`_multibody.reduced`) resolves to a module or an attribute of one.
- Every relative Markdown link points at a file that exists.
- No text refers to tracker numbers ("issue" and a number mean nothing to a reader), and the
  paper is cited one way: "Pappalardo et al. 2021" (the full reference names the title).
"""

import ast
import importlib
import json
import pathlib
import re
import subprocess
import warnings

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PATH_EXTENSIONS = {".py", ".md", ".ipynb", ".json", ".csv", ".txt", ".yml", ".yaml", ".png", ".toml", ".cfg", ".sh"}
BARE_EXTENSIONS = {".py", ".md", ".ipynb"}  # a bare file name with these names a file of the repository


def tracked_files() -> list[pathlib.Path]:
    """The repository's files (tracked, or new and not ignored)."""
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return [ROOT / line for line in out.splitlines() if (ROOT / line).is_file()]


FILES = tracked_files()
TOP_LEVEL = {p.relative_to(ROOT).parts[0] for p in FILES}
BASENAMES = {p.name for p in FILES}
MARKDOWN = [p for p in FILES if p.suffix == ".md"]
PYTHON = [p for p in FILES if p.suffix == ".py"]
TEXTS = [p for p in FILES if p.suffix in {".py", ".md", ".ipynb"}]

SPAN = re.compile(r"(?<!`)`([^`\n]+)`(?!`)")
PATH_CHARS = re.compile(r"^[\w.\-/*]+$")
DOTTED = re.compile(r"^(bikejax|_[a-z]\w*)(\.\w+)+$")
LINK = re.compile(r"\]\(([^)\s]+)\)")


def strip_fences(text: str) -> str:
    """Markdown without its fenced code blocks (code, not prose naming files)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def docstrings(path: pathlib.Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    nodes = [tree, *(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef))]
    found = []
    for node in nodes:
        doc = ast.get_docstring(node, clean=False)
        if doc:
            found.append((node.body[0].lineno, doc))
    return found


def prose() -> list[tuple[str, str]]:
    """(where, text) of every Markdown file and docstring."""
    out = [(str(p.relative_to(ROOT)), strip_fences(p.read_text())) for p in MARKDOWN]
    for p in PYTHON:
        out.extend((f"{p.relative_to(ROOT)}:{line}", doc) for line, doc in docstrings(p))
    return out


def is_path(span: str) -> bool:
    span = span.split("::")[0]  # a test named in a file: `tests/x.py::test_y`
    if not PATH_CHARS.match(span) or span.startswith("../") or span in {".", ".."}:
        return False
    suffix = pathlib.PurePosixPath(span).suffix
    if "/" in span:
        return span.split("/")[0] in TOP_LEVEL or suffix in PATH_EXTENSIONS
    return suffix in BARE_EXTENSIONS


def path_exists(span: str, where: str) -> bool:
    span = span.split("::")[0]
    if "/" not in span:
        return span in BASENAMES
    folder = (ROOT / where.split(":")[0]).parent
    for base in (ROOT, folder, ROOT / "bikejax"):
        if ("*" in span and any(base.glob(span))) or (base / span).exists():
            return True
    return False


def resolves(dotted: str) -> bool:
    parts = dotted.split(".")
    if parts[0] != "bikejax":
        parts = ["bikejax", *parts]
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        for attr in parts[cut:]:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DeprecationWarning)  # a deprecated name still resolves
                if not hasattr(obj, attr):
                    return False
                obj = getattr(obj, attr)
        return True
    return False


def spans() -> list[tuple[str, str]]:
    return [(where, span.strip()) for where, text in prose() for span in SPAN.findall(text)]


SPANS = spans()


def test_the_rules_catch_what_they_are_meant_to():
    assert is_path("bikejax/_simulate/integrate.py") and is_path("tests/test_handling.py") and is_path(".ci/run")
    assert is_path("_multibody_parameters.py") and is_path("docs/*.md") and is_path("_multibody/reduced.py")
    assert not path_exists("tests/test_handling.py", "README.md") and not path_exists("_multibody_parameters.py", "")
    for text in ("rad/s", "1/s", "m/s", "map.png", "--json FILE", "../shared/reference/", "<Name>Benchmark.txt"):
        assert not is_path(text), text
    assert DOTTED.match("_reduced.coordinates") and not resolves("_reduced.coordinates")
    assert resolves("bikejax.plot.stability_map") and resolves("_multibody.reduced")
    assert not DOTTED.match("jax.jit") and not DOTTED.match("Benchmark.validity")


def test_every_path_named_in_backticks_exists():
    dead = [f"{where}: `{span}`" for where, span in SPANS if is_path(span) and not path_exists(span, where)]
    assert not dead, "dead paths:\n" + "\n".join(dead)


def test_every_dotted_bikejax_name_in_backticks_resolves():
    names = [(where, span) for where, span in SPANS if DOTTED.match(span) and not is_path(span)]
    dead = [f"{where}: `{span}`" for where, span in names if not resolves(span)]
    assert not dead, "names that do not resolve:\n" + "\n".join(dead)


def test_every_relative_markdown_link_exists():
    dead = []
    for path in MARKDOWN:
        for target in LINK.findall(strip_fences(path.read_text())):
            target = target.split("#")[0]
            if not target or re.match(r"^[a-z]+:", target):
                continue
            if not (path.parent / target).exists():
                dead.append(f"{path.relative_to(ROOT)}: ({target})")
    assert not dead, "dead links:\n" + "\n".join(dead)


def text_of(path: pathlib.Path) -> str:
    if path.suffix != ".ipynb":
        return path.read_text()
    return "\n".join("".join(cell["source"]) for cell in json.loads(path.read_text())["cells"])


# "issue" followed by a number, in any case, with or without "#"; written so as not to match itself
TRACKER = re.compile(r"\bissues?[ \t]*#?[0-9]", re.I)
AUTHOR = "Pappalardo"  # the patterns are built from parts so that they do not match this file
CITATIONS = {
    "the year in brackets": re.compile(AUTHOR + r" et al\.? \(2021\)"),
    "a second citation in brackets": re.compile(r"\(2021\) \(" + AUTHOR),
    "the authors' names outside the full reference": re.compile(AUTHOR + r", Lettieri(?!, Guida \(2021\), \")"),
}


@pytest.mark.parametrize("path", TEXTS, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_tracker_numbers_and_one_citation_of_the_paper(path):
    text = text_of(path)
    for number, line in enumerate(text.splitlines(), 1):
        assert not TRACKER.search(line), f"{path.relative_to(ROOT)}:{number} names a tracker issue: {line.strip()}"
        for rule, pattern in CITATIONS.items():
            assert not pattern.search(line), f"{path.relative_to(ROOT)}:{number}: {rule}: {line.strip()}"


def test_every_docs_page_is_linked_from_the_index():
    index = (ROOT / "docs" / "index.md").read_text()
    linked = {target.split("#")[0] for target in LINK.findall(index)}
    pages = {str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md")} - {"index.md"}
    assert not pages - linked, f"docs/index.md does not link {sorted(pages - linked)}"


def test_every_public_name_is_in_the_api_reference():
    import bikejax

    page = (ROOT / "docs" / "api" / "bikejax.md").read_text()
    listed = set(re.findall(r"^::: bikejax\.(\w+)$", page, flags=re.M))
    modules = {"plot", "pappalardo2021", "turns", "handling"}  # their own pages, or sections of this one
    missing = set(bikejax.__all__) - listed - modules
    assert not missing, f"docs/api/bikejax.md does not document {sorted(missing)}"
    assert listed <= set(bikejax.__all__), (
        f"docs/api/bikejax.md documents non-public {sorted(listed - set(bikejax.__all__))}"
    )
