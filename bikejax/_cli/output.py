"""Output files of every command: checked before any computation, written whole or not at all.

`check_outputs` refuses an output that cannot be written before a command computes
anything; `write_output` writes a file on a temporary path beside it and renames it
onto the target when complete, so an interrupted or failed write leaves no partial
file (and an existing file as it was). `--json -` and `--csv -` write to standard
output; the command's report then goes to standard error.
"""

from __future__ import annotations

import argparse
import functools
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .arguments import CommandError

__all__ = [
    "OUTPUTS",
    "STDOUT",
    "add_outputs",
    "check_outputs",
    "save_plot",
    "write_output",
    "write_tables",
    "write_whole",
]

OUTPUTS = {"plot": "--plot", "json": "--json", "csv": "--csv", "output": "--output"}  # attribute -> option
STDOUT = "-"  # the file name of standard output
_STREAMABLE = ("json", "csv")  # the outputs that may go to standard output


def add_outputs(
    parser: argparse.ArgumentParser,
    *,
    plot: str | None = None,
    json: str | None = None,
    csv: str | None = None,
    exclusive: bool = False,
) -> None:
    """The output options of a command, each with what it writes: `--plot` (the format by
    the extension), `--json` and `--csv` (`-`: standard output), the last two
    `exclusive` (one of them) where both hold the same table."""
    if plot:
        parser.add_argument("--plot", metavar="FILE", help=f"write {plot} (PNG, PDF, SVG by extension)")
    group: Any = parser.add_mutually_exclusive_group() if exclusive else parser
    for option, what, kind in (("--json", json, "JSON"), ("--csv", csv, "CSV")):
        if what:
            group.add_argument(option, metavar="FILE", help=f"write {what} as {kind} (- : standard output)")


def _plot_formats() -> list[str]:
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def _check_output(text: str, option: str, *, formats: list[str] | None = None) -> None:
    """Raise CommandError unless `text` names a file that can be written (in one of
    `formats`, by extension). Creates nothing that was not there."""
    path = Path(text)
    if formats is not None and path.suffix.lower().lstrip(".") not in formats:
        raise CommandError(
            f"{option} must be a file ending in one of " + ", ".join(f".{f}" for f in formats) + f", got {text!r}"
        )
    if path.is_dir():
        raise CommandError(f"{option} must be a file name, got the directory {text!r}")
    existed = path.exists()
    try:
        with open(path, "a"):
            pass
    except OSError as error:
        raise CommandError(f"{option} must be a writable file, got {text!r} ({error.strerror or error})") from None
    if not existed:
        path.unlink(missing_ok=True)


def check_outputs(args: argparse.Namespace) -> bool:
    """Check every output option of the parsed command before it runs; whether one of
    them is standard output (`-`)."""
    streamed = [OUTPUTS[a] for a in OUTPUTS if getattr(args, a, None) == STDOUT]
    if len(streamed) > 1:
        raise CommandError(f"{' and '.join(streamed)} must not both be {STDOUT} (standard output), got both")
    for attribute, option in OUTPUTS.items():
        text = getattr(args, attribute, None)
        if text == STDOUT and attribute in _STREAMABLE:
            continue
        if text == STDOUT:
            raise CommandError(f"{option} must be a file name ({STDOUT}, standard output, takes --json or --csv)")
        if text:
            _check_output(text, option, formats=_plot_formats() if attribute == "plot" else None)
    return bool(streamed)


def write_output(args: argparse.Namespace, attribute: str, write: Callable[[Path], Any]) -> None:
    """Write the output `args.<attribute>` by `write(path)`: on a temporary path of the
    same name in a fresh directory beside the target, renamed onto it when complete
    (nothing is left behind on an error or an interrupt); `-` copies it to standard
    output (`args.stdout`)."""
    text = getattr(args, attribute)
    if text != STDOUT:
        write_whole(Path(text), write)
        print(f"wrote {text}")
        return
    folder = Path(tempfile.mkdtemp(prefix=".stdout."))
    try:
        write(folder / "stdout")
        args.stdout.write((folder / "stdout").read_text())
        args.stdout.flush()
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def write_whole(target: Path, write: Callable[[Path], Any]) -> None:
    """`write(path)` on a temporary path of the same name in a fresh directory beside
    `target`, renamed onto it when complete: an error or an interrupt leaves nothing behind
    (and an existing file as it was)."""
    folder = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
    try:
        part = folder / target.name
        write(part)
        os.replace(part, target)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def save_plot(args: argparse.Namespace, make_figure: Callable[[], Any]) -> None:
    """Draw `make_figure()` off screen and write it to `--plot` (format by extension)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = make_figure()
    try:
        write_output(args, "plot", lambda path: fig.savefig(path, dpi=130))
    finally:
        plt.close(fig)


def write_tables(args: argparse.Namespace, result: Any) -> None:
    """Write a study's rows (`_studies.tables`) to `--json` and `--csv` where asked."""
    from .._studies.tables import write_csv, write_json

    writers: dict[str, Callable[[Any, Path], None]] = {"json": write_json, "csv": write_csv}
    for attribute, write in writers.items():
        if getattr(args, attribute, None):
            write_output(args, attribute, functools.partial(write, result))
