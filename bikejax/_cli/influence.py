"""`bikejax influence`: the stability influence index of 28 parameters (Pappalardo et al. 2021, Table 7)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from .arguments import add_bike_argument, bike_from_argument, integer_in, kappa_grid
from .output import add_outputs, save_plot, write_tables

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    parser = commands.add_parser(
        "influence",
        help="stability influence index of 28 parameters (Pappalardo et al. 2021, Table 7)",
        description="Scale each of the 28 multibody parameters of Pappalardo et al. 2021 by every kappa, compute "
        "the weave and capsize speeds of all variants in batched calls, and print the stability influence index "
        "s_e = 1 - min(v_c - v_w) / max(v_c - v_w) beside Pappalardo et al. 2021, Table 7, with local elasticities.",
    )
    add_bike_argument(parser)
    parser.add_argument("--kappa", default="0.5:1.5:101", help="scale factors start:stop:count (default: 0.5:1.5:101)")
    parser.add_argument("--chunk", type=int, default=1024, help="variants per batched call (default: 1024)")
    add_outputs(
        parser,
        plot="the influence bar chart",
        json="the indices and critical-speed curves",
        csv="the indices, one row per parameter",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> None:
    from tqdm import tqdm

    from .._parameters.multibody import to_multibody
    from .._studies.influence import elasticities, influence_index, rank_correlation
    from ..pappalardo2021 import TABLE7, TABLE7_CLASSES

    kappa = kappa_grid(args.kappa)
    integer_in("--chunk", args.chunk)
    mb = to_multibody(bike_from_argument(args.bike))
    n_variants = len(TABLE7) * kappa.size
    args.size = f"{n_variants} variants (--kappa count {kappa.size}) in chunks of {args.chunk} (--chunk)"
    bar = tqdm(total=n_variants, unit="variant", file=sys.stderr)

    def progress(done: int, total: int) -> None:
        bar.update(done - bar.n)

    with bar:
        result = influence_index(mb, kappa=kappa, chunk_size=args.chunk, progress=progress)
    local = elasticities(mb)
    print(f"bicycle  {args.bike}   kappa {kappa[0]:g} ... {kappa[-1]:g} ({kappa.size} values)")
    print(f"{'parameter':<10} {'s_e':>7} {'class':<7} {'paper':>7} {'paper class':<10} {'elasticity':>11}")
    for row in result.rows():
        e = local.elasticity[local.names.index(row["name"])]
        print(
            f"{row['name']:<10} {row['index']:7.4f} {row['class']:<7} {row['paper_index']:7.4f} "
            f"{row['paper_class']:<10} {e:11.4f}"
        )
    for row in result.rows():
        if row["reason"]:
            print(f"{row['name']:<10} index NaN: {row['reason']}")
    ours = [n for _, n in sorted(zip(-result.index, result.names))[:6]]
    paper = sorted(TABLE7, key=lambda n: -TABLE7[n])[:6]
    print(f"top 6    {' '.join(ours)} (paper: {' '.join(paper)}; {len(set(ours) & set(paper))} shared)")
    agree = sum(c == TABLE7_CLASSES[n] for n, c in zip(result.names, result.classes))
    rho = rank_correlation(result.index, np.array([TABLE7[n] for n in result.names]))
    print(f"Spearman rank correlation with Pappalardo et al. 2021, Table 7: {rho:.3f}; classes agree for {agree}/28")
    write_tables(args, result)
    if args.plot:
        from ..plot import influence_bars

        save_plot(args, lambda: influence_bars(result)[0])
