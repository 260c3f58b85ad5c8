"""Regenerate the figures of docs/sgr.md:  python docs/sgr_figures.py  (about 20 s)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy import special  # noqa: E402

from tissuestress.theory import powerlaw, sgr

HERE = Path(__file__).resolve().parent
K = 0.0386


def flow_curves():
    gd = np.logspace(-14, 0, 57)
    fig, ax = plt.subplots(figsize=(6.2, 4.4))
    xs = [0.3, 0.6, 0.9, 1.1, 1.5, 1.9, 2.5, 3.0]
    colors = plt.cm.viridis(np.linspace(0, 0.95, len(xs)))
    for x, c in zip(xs, colors, strict=True):
        ax.loglog(gd, sgr.flow_curve(gd, x), color=c, label=f"x = {x}")
        if x < 1:
            ax.axhline(sgr.standard_yield_stress(x), color=c, ls=":", lw=1)
    ax.set_xlabel(r"shear rate $\dot\gamma/\Gamma_0$")
    ax.set_ylabel(r"steady stress $\sigma$ ($k = 1$)")
    ax.set_title(r"standard SGR: yield stress ($x<1$, dotted: analytic $\sigma_y$), "
                 r"$\dot\gamma^{x-1}$, Newtonian", fontsize=9)
    ax.set_ylim(1e-15, 3)
    ax.legend(fontsize=8, ncol=2, loc="lower right")
    fig.tight_layout()
    fig.savefig(HERE / "sgr_flow_curves.png", dpi=130)
    plt.close(fig)


def dual_state():
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0))
    chi = np.linspace(0.02, 1.3, 140)
    ax = axes[0]
    ax.plot(chi, sgr.yield_stress(chi, 0.3, K), "k", lw=2, label=r"analytic $\dot\gamma\to0$")
    chi_f = np.linspace(0.05, 1.3, 26)
    for gd, ls in ((1e-4, "--"), (1e-8, "-."), (1e-14, ":")):
        s = sgr.yield_stress(chi_f, 0.3, K, gamma_dot=gd)
        ax.plot(chi_f, s, ls, label=rf"$\dot\gamma = 10^{{{int(np.log10(gd))}}}$")
    ax.set_xlabel(r"$\chi = x/x_0$")
    ax.set_ylabel(r"$\sigma$ ($k = 0.0386$, $\kappa = 2$, $f_0 = 0.3$)")
    ax.set_title(r"yield stress: limit vs finite rates (log convergence)", fontsize=9)
    ax.legend(fontsize=8)

    ax = axes[1]
    chi = np.linspace(0.5, 4.0, 300)
    for f0, c in zip((0.1, 0.3, 0.5, 0.8), plt.cm.plasma(np.linspace(0, 0.8, 4)), strict=True):
        ax.plot(chi, sgr.solid_fraction(chi, f0), color=c, label=f"$f_0$ = {f0}")
        chi_f = np.linspace(0.6, 4.0, 18)
        p = [sgr.steady_state(1e-8, c_, f0, K).solid_fraction[0] for c_ in chi_f]
        ax.plot(chi_f, p, "o", color=c, ms=3)
    ax.set_xlabel(r"$\chi$")
    ax.set_ylabel(r"$P_{solid}$")
    ax.set_title(r"solid fraction: lines $\dot\gamma\to0$, dots $\dot\gamma = 10^{-8}$", fontsize=9)
    ax.legend(fontsize=8)

    ax = axes[2]
    z = np.logspace(-1, 2, 200)
    c = 0.7
    ours = np.exp(sgr.log_trap_survival(np.log(z), c, 2))
    n = np.arange(0, 500)
    sign = (-1.0) ** n
    naive = np.array(
        [
            c**2 * np.sum(sign * np.exp(n * np.log(zz) - special.gammaln(n + 1)) / (c + n) ** 2)
            for zz in z
        ]
    )
    asym = c**2 * special.gamma(c) * z**-c * (np.log(z) - special.digamma(c))
    with np.errstate(divide="ignore"):
        ax.semilogy(z, np.abs(naive / ours - 1), "r", label="alternating series (float64)")
        ax.semilogy(z, np.abs(asym / ours - 1), "b", label=r"$\chi^2\Gamma(\chi)z^{-\chi}(\ln z-\psi(\chi))$")
    ax.set_xscale("log")
    ax.set_ylim(1e-17, 1e3)
    ax.set_xlabel("z")
    ax.set_ylabel(r"$|G/G_{\rm tissuestress} - 1|$  ($\chi=0.7$, $\kappa=2$)")
    ax.set_title("series loses all digits by z ~ 40; asymptotic form exact beyond", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "sgr_dual_state.png", dpi=130)
    plt.close(fig)


def size_fit():
    s = powerlaw.sample(1.36, 1, 2000, x_max=100, rng=0)
    fit = powerlaw.fit(s, model="truncated")
    pure = powerlaw.fit(s, model="truncated", x_min=fit.x_min, x_max=np.inf)
    edges = np.unique(np.round(np.logspace(0, np.log10(101), 16)).astype(int))
    counts = np.histogram(s, bins=edges)[0]
    dens = counts / np.diff(edges) / s.size
    centres = np.sqrt(edges[:-1] * (edges[1:] - 1))
    sup = np.arange(1, 101)
    fig, ax = plt.subplots(figsize=(5.6, 4.2))
    ax.loglog(centres, dens, "ko", label="2000 samples, truth tau = 1.36, cutoff 100")
    ax.loglog(sup, fit.pmf(sup),
              label=f"truncated MLE tau = {fit.tau:.3f} [{fit.tau_interval[0]:.3f}, "
                    f"{fit.tau_interval[1]:.3f}]")
    ax.loglog(sup, pure.pmf(sup),
              "--", label=f"untruncated MLE tau = {pure.tau:.3f} (biased high)")
    ax.set_xlabel("avalanche size S")
    ax.set_ylabel("P(S)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(HERE / "avalanche_size_fit.png", dpi=130)
    plt.close(fig)


if __name__ == "__main__":
    flow_curves()
    dual_state()
    size_fit()
    print("wrote", *(HERE / f for f in ("sgr_flow_curves.png", "sgr_dual_state.png",
                                        "avalanche_size_fit.png")))
