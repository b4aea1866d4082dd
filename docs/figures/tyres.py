"""The figures of docs/tyres.md: `python docs/figures/tyres.py` (about a minute on 2 cores).

1. `docs/tyres_convergence.png`: the slip model's distance to the Whipple model (eigenvalues at
   5 m/s, weave and capsize speeds) as the kickplate tyre stiffens by a factor k (cornering
   coefficient times k, relaxation length over k): first order in 1 / k.
2. `docs/tyres_eigenvalues.png`: real parts of the eigenvalues against speed for knife-edge
   wheels that do not slip, the kickplate model's linear tyre and the Schwalbe T03 at 400 kPa.
"""

import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import scipy.optimize

import bikejax
from bikejax._multibody import slip

DOCS = pathlib.Path(__file__).resolve().parents[1]
BENCH = bikejax.benchmark()
KICKPLATE = bikejax.LinearTyre(cornering=11.46, camber=0.573, aligning=0.0, relaxation=0.175)


def eigenvalues(rear, front, v):
    return np.linalg.eigvals(np.asarray(slip.slip_state_space(BENCH, rear, front, v)[0]))


def critical(tyre):
    def weave(v):
        e = eigenvalues(tyre, tyre, v)
        return np.max(e[(np.abs(e.imag) > 1e-9) & (np.abs(e.imag) < 20)].real)

    def capsize(v):
        return np.linalg.det(np.asarray(slip.slip_state_space(BENCH, tyre, tyre, v)[0]))

    return scipy.optimize.brentq(weave, 3.0, 5.5, xtol=1e-13), scipy.optimize.brentq(capsize, 5.0, 8.0, xtol=1e-13)


def convergence():
    whipple = np.sort_complex(np.asarray(bikejax.eigenvalues(BENCH, [5.0])[0]))
    speeds = bikejax.critical_speeds(BENCH)
    factors = np.logspace(0.5, 4, 8)
    eig, weave, capsize = [], [], []
    for k in factors:
        tyre = KICKPLATE.replace(cornering=11.46 * k, relaxation=0.175 / k)
        e = eigenvalues(tyre, tyre, 5.0)
        eig.append(np.max(np.abs(np.sort_complex(e[np.abs(e) < 50]) - whipple)))
        w, c = critical(tyre)
        weave.append(abs(w - float(speeds.weave)))
        capsize.append(abs(c - float(speeds.capsize)))
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog(factors, eig, "o-", label="eigenvalues at 5 m/s [1/s]")
    ax.loglog(factors, weave, "s-", label="weave speed [m/s]")
    ax.loglog(factors, capsize, "^-", label="capsize speed [m/s]")
    ax.loglog(factors, eig[0] * factors[0] / factors, "k--", lw=0.8, label="slope -1")
    ax.set_xlabel("stiffening factor k (cornering x k, relaxation / k)")
    ax.set_ylabel("distance to the Whipple model")
    ax.set_title("Slipping tyres: the no-slip limit, first order")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(DOCS / "tyres_convergence.png", dpi=120)


def spectra():
    speeds = np.linspace(0.5, 10.0, 96)
    schwalbe = bikejax.Tyres(bikejax.schwalbe_t03(400)).linear_laws(BENCH)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, (title, laws) in zip(
        axes, (("kickplate linear tyre", (KICKPLATE, KICKPLATE)), ("Schwalbe T03, 400 kPa", schwalbe))
    ):
        whipple = np.asarray(bikejax.eigenvalues(BENCH, speeds))
        grid = np.broadcast_to(speeds[:, None], whipple.shape)
        ax.plot(grid.ravel(), whipple.real.ravel(), "k.", ms=2, label="no slip (Whipple)")
        tyre = np.array([eigenvalues(*laws, v) for v in speeds])
        oscillating = np.abs(tyre.imag) > 20
        ax.plot(
            np.broadcast_to(speeds[:, None], tyre.shape)[~oscillating],
            tyre.real[~oscillating],
            "b.",
            ms=2,
            label="slip: slow modes",
        )
        ax.plot(
            np.broadcast_to(speeds[:, None], tyre.shape)[oscillating],
            tyre.real[oscillating],
            "r.",
            ms=2,
            label="slip: wobble (|imag| > 20 rad/s)",
        )
        ax.axhline(0, color="0.5", lw=0.5)
        ax.set_ylim(-25, 10)
        ax.set_xlabel("speed [m/s]")
        ax.set_title(title)
    axes[0].set_ylabel("real part of the eigenvalues [1/s]")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(DOCS / "tyres_eigenvalues.png", dpi=120)


if __name__ == "__main__":
    convergence()
    spectra()
    print("kickplate tyre: weave and capsize speeds [m/s]", critical(KICKPLATE))
