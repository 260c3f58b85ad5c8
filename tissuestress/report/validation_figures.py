"""Figures of the validation report (the scaled-down reproduction of the paper).

Figures of docs/validation.md (the paper's reproduction). Each takes the JSON-friendly tables
of :func:`tissuestress.sim.reproduction.reproduce` ({column: list}), so a report is redrawn from its
summary JSON alone. The paper's values come from :mod:`tissuestress.theory.paper`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from tissuestress.theory.paper import value
from tissuestress.theory.powerlaw import pmf

__all__ = [
    "validation_start_up", "validation_yield", "validation_solid", "validation_sizes",
    "validation_avalanche_stats", "validation_inference", "validation_propagation",
    "validation_failure", "validation_theta", "validation_calibration", "validation_trace",
    "validation_triggers",
]



def _panels(n: int, w: float = 4.6, h: float = 3.6):

    fig = Figure(figsize=(w * n, h), layout="constrained")
    return fig, [fig.add_subplot(1, n, i + 1) for i in range(n)]


def _col(t: dict, key: str) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in t[key]], dtype=float)


def validation_start_up(t: dict, p0_star: float):
    """G0(p0) and the rigid fraction of start-up states (paper Fig. SGR a, top)."""

    fig, (a, b) = _panels(2)
    p = _col(t, "p0")
    a.errorbar(p, _col(t, "G0_mean"), _col(t, "G0_sem"), marker="o", label="Born-Huang $G_0$")
    if "slope_e_mean" in t:
        a.errorbar(p, _col(t, "slope_e_mean"), _col(t, "slope_e_sem"), marker="s", ls="--",
                   label=r"start-up slope of $\sigma^E_{xy}$")
    a.axvline(value("p0_star"), color="gray", lw=0.8, ls="--", label="paper $p_0^*$")
    a.set_xlabel("$p_0$")
    a.set_ylabel("start-up modulus ($K_P$)")
    a.legend(fontsize=8)
    b.plot(p, _col(t, "solid_fraction_0"), "o-")
    b.axhline(0.5, color="gray", lw=0.5)
    if np.isfinite(p0_star):
        b.axvline(p0_star, color="C3", label=f"here {p0_star:.3f}")
    b.axvline(value("p0_star"), color="gray", ls="--", label=f"paper {value('p0_star')}")
    b.set_xlabel("$p_0$")
    b.set_ylabel(r"fraction of $\gamma=0$ states with $G_0 > G_c$")
    b.legend(fontsize=8)
    return fig


def validation_yield(t: dict, sgr: dict | None = None, k: float | None = None):
    """sigma_yield(p0), both stress measures, with the dual-state SGR prediction (Fig. SGR a)."""
    fig, (a,) = _panels(1, 5.4)
    p = _col(t, "p0")
    a.errorbar(p, _col(t, "sigma_yield"), _col(t, "sigma_yield_sem"), marker="o",
               label=r"tension stress $\sigma_{xy}$ (paper's $\sigma$)")
    a.errorbar(p, _col(t, "sigma_e_yield"), _col(t, "sigma_e_yield_sem"), marker="s", ls="--",
               label=r"energy stress $\sigma^E_{xy}$")
    if sgr:
        q, s = _col(sgr, "p0"), _col(sgr, "sigma")
        ok = np.isfinite(s)
        a.plot(q[ok], s[ok], "k-", lw=2, alpha=0.6,
               label="dual-state SGR" + (f", $k={k:.3g}$" if k is not None else ""))
    a.axhline(0, color="gray", lw=0.5)
    a.set_xlabel("$p_0$")
    a.set_ylabel(r"$\sigma_{yield}$ ($K_P\sqrt{A_0}$), mean $\pm$ s.e. over runs")
    a.legend(fontsize=8)
    return fig


def validation_solid(solid: dict, pdf: dict, threshold: float, rule: str):
    """rho_solid(p0) and p.d.f.(log10|G|) (paper Fig. SGR b)."""

    fig, (a, b) = _panels(2)
    a.errorbar(_col(solid, "p0"), _col(solid, "rho_solid"), _col(solid, "rho_solid_sem"),
               marker="o")
    lo, hi = value("coexistence")
    a.axvspan(lo, hi, color="gray", alpha=0.15, label="paper: coexistence")
    a.set_xlabel("$p_0$")
    a.set_ylabel(r"$\rho_{solid}$ (steady window)")
    a.set_ylim(-0.05, 1.05)
    a.legend(fontsize=8)
    p = _col(pdf, "p0")
    for p0 in np.unique(p):
        sel = p == p0
        c = 0.5 * (_col(pdf, "log10_G_lo")[sel] + _col(pdf, "log10_G_hi")[sel])
        b.plot(c, _col(pdf, "density")[sel], drawstyle="steps-mid", label=f"{p0:.2f}")
    b.axvline(np.log10(threshold), color="k", ls="--", lw=1, label=f"$G_c$ ({rule})")
    b.set_xlabel(r"$\log_{10}|G|$")
    b.set_ylabel("p.d.f.")
    b.legend(fontsize=7, ncol=2, title="$p_0$", title_fontsize=7)
    return fig


def _log_hist(sizes: np.ndarray, n_bins: int = 15):
    smax = int(sizes.max())
    edges = np.unique(np.round(np.logspace(0, np.log10(smax + 1), n_bins)).astype(int))
    if edges[-1] <= smax:
        edges = np.r_[edges, smax + 1]
    cnt, e = np.histogram(sizes, bins=edges)
    cent = np.sqrt(e[:-1] * np.maximum(e[1:] - 1, e[:-1]))
    return cent, cnt / (np.diff(e) * sizes.size), cnt


def validation_sizes(sizes_ii, fit: dict | None, sizes_i=None, scaled_drops=None):
    """P(S) of tissue avalanches (type II) with the fitted law; scaled drops (Fig. avalanches b)."""

    fig, (a, b) = _panels(2)
    s = np.asarray(sizes_ii, dtype=np.int64)
    if s.size:
        c, d, cnt = _log_hist(s)
        ok = cnt > 0
        a.loglog(c[ok], d[ok], "o", label=f"type II (avalanches), {s.size} events")
        if fit is not None:
            ss = np.arange(fit["x_min"], int(s.max()) + 1)
            frac = np.mean(s >= fit["x_min"])
            kw = ({"s_c": fit["s_c"] if fit["s_c"] is not None else np.inf}
                  if fit["model"] == "cutoff" else {"x_max": fit["s_c"]})
            lab = (rf"$S^{{-\tau}}e^{{-S/S_c}}$, $\tau={fit['tau']:.2f}$"
                   rf" [{fit['tau_interval'][0]:.2f}, {fit['tau_interval'][1]:.2f}]"
                   if fit["model"] == "cutoff" else rf"truncated, $\tau={fit['tau']:.2f}$")
            if fit["model"] == "cutoff" and fit["s_c"] is not None:
                lab += rf", $S_c={fit['s_c']:.0f}$"
            a.loglog(ss, pmf(ss, fit["tau"], fit["x_min"], **kw) * frac, "k-", label=lab)
        ref = np.arange(1, int(s.max()) + 1) ** -float(value("tau"))
        a.loglog(np.arange(1, ref.size + 1), ref / ref.sum(), "C3--", lw=1,
                 label=rf"paper slope $\tau={value('tau')}$")
    if sizes_i is not None and len(sizes_i):
        si = np.asarray(sizes_i, dtype=np.int64)
        c, d, cnt = _log_hist(si, 10)
        ok = cnt > 0
        a.loglog(c[ok], d[ok], "^", color="C2", ms=4, label=f"type I, {si.size} events")
    a.set_xlabel("avalanche size $S$ (T1s)")
    a.set_ylabel("$P(S)$")
    a.legend(fontsize=7)
    if scaled_drops is not None and len(scaled_drops):
        x = np.asarray(scaled_drops, float)
        e = np.logspace(np.log10(x.min()), np.log10(x.max()), 16)
        cnt, _ = np.histogram(x, e)
        cent = np.sqrt(e[1:] * e[:-1])
        ok = cnt > 0
        b.loglog(cent[ok], (cnt / (np.diff(e) * x.size))[ok], "o")
        b.set_xlabel(r"$\Delta\sigma/\langle\Delta\sigma\rangle$ (type II)")
        b.set_ylabel("p.d.f.")
    return fig


def _interval_bars(ax, x, m, lo, hi, **kw):
    """Error bars of the interval [lo, hi] around m (missing or inverted ends drawn as 0)."""
    err = np.vstack([m - lo, hi - m])
    ax.errorbar(x, m, np.clip(np.nan_to_num(err), 0, None), **kw)


def validation_avalanche_stats(t: dict):
    """S, mean stress drop and S_s against p0 (paper Fig. avalanches a and inset)."""
    fig, (a, b) = _panels(2)
    p = _col(t, "p0")

    def bars(ax, key, **kw):
        _interval_bars(ax, p, _col(t, f"{key}_mean"), _col(t, f"{key}_lo"), _col(t, f"{key}_hi"),
                       marker="o", capsize=2, **kw)

    bars(a, "S", label=r"$\bar S$ (all yielding events)")
    bars(a, "S_s", ls="--", label=r"$\bar S_s$ (type II, avalanches)")
    bars(a, "S_I", ls=":", label=r"$\bar S_I$ (type I)")
    a.set_xlabel("$p_0$")
    a.set_ylabel("mean size (T1s), 95 % bootstrap over runs")
    a.legend(fontsize=8)
    bars(b, "drop", color="C3")
    b.set_xlabel("$p_0$")
    b.set_ylabel(r"$\overline{\Delta\sigma}$ ($K_P\sqrt{A_0}$)")
    return fig


def validation_inference(curves: dict, curves_e: dict | None = None):
    """Mean R_sigma,C(l) and R_sigma,F(omega) per p0 (paper Fig. stress inference e)."""

    fig, (a, b) = _panels(2)
    for ls, cur in (("-", curves), ("--", curves_e)):
        if not cur:
            continue
        lg, og = np.asarray(cur["l_grid"]), np.asarray(cur["omega_grid"])
        for i, (p0, c) in enumerate(sorted(cur["per_p0"].items())):
            lab = p0 if ls == "-" else None
            a.plot(lg, _col(c, "r_sigma_c"), ls, color=f"C{i}", label=lab)
            b.plot(og, _col(c, "r_sigma_f"), ls, color=f"C{i}", label=lab)
    a.axvline(value("l_star"), color="gray", ls=":", label="paper $l^*$")
    b.axvline(value("omega_star"), color="gray", ls=":", label=r"paper $\omega^*$")
    a.set_xlabel("$l$")
    a.set_ylabel(r"$R_{\sigma,C(l)}$ (mean over runs)")
    b.set_xlabel(r"$\omega$ (deg)")
    b.set_ylabel(r"$R_{\sigma,F(\omega)}$")
    a.legend(fontsize=7, title="$p_0$ (solid: tension, dashed: energy)", title_fontsize=7)
    b.legend(fontsize=7)
    return fig


def validation_propagation(prop: dict):
    """phi(r, dt) maps, phi_x, phi_y and peak separation / FWHM against dt (Fig. propagation)."""

    phi = np.asarray(prop["phi"], float)
    xe, ye = np.asarray(prop["x_edges"]), np.asarray(prop["y_edges"])
    n_dt = phi.shape[0]
    fig = Figure(figsize=(3.0 * n_dt, 6.4), layout="constrained")
    top = [fig.add_subplot(2, n_dt, i + 1) for i in range(n_dt)]
    vmax = np.nanmax(phi) if np.isfinite(phi).any() else 1
    for k, ax in enumerate(top):
        ax.pcolormesh(xe, ye, phi[k].T, cmap="magma", vmin=0, vmax=vmax, shading="flat")
        ax.set_title(rf"$\Delta t\in[{prop['dt_edges'][k]:.0f}, {prop['dt_edges'][k + 1]:.0f})$",
                     fontsize=8)
        ax.set_aspect("equal")
        ax.set_xlabel(r"$\Delta x$")
    top[0].set_ylabel(r"$\Delta y$")
    third = max(1, n_dt // 3)
    a = fig.add_subplot(2, 3, 4)
    b = fig.add_subplot(2, 3, 5)
    c = fig.add_subplot(2, 3, 6)
    x, y = np.asarray(prop["x"]), np.asarray(prop["y"])
    for k in range(0, n_dt, third):
        a.plot(x, np.asarray(prop["phi_x"][k], float), label=f"bin {k}")
        b.plot(y, np.asarray(prop["phi_y"][k], float), label=f"bin {k}")
    a.set_xlabel(r"$\Delta x$ (shear direction)")
    a.set_ylabel(r"$\phi_x$")
    b.set_xlabel(r"$\Delta y$")
    b.set_ylabel(r"$\phi_y$")
    a.legend(fontsize=7)
    t = prop["table"]
    c.plot(_col(t, "dt"), _col(t, "peak_separation"), "o-", label=r"$d_{peaks}$ of $\phi_x$")
    c.plot(_col(t, "dt"), _col(t, "fwhm_y"), "s--", label=r"FWHM of $\phi_y$")
    c.set_xlabel(r"$\Delta t$ (FIRE iterations)")
    c.set_ylabel("distance (cell spacings)")
    c.legend(fontsize=8)
    return fig


def validation_failure(p_large: dict, failure: dict, s_large: int, p_scaled=None,
                       s_scaled=None):
    """c.d.f.(S) of failure states by C* and P(S >= 25 | C*) (paper Fig. C as order parameter)."""
    fig, (a, b) = _panels(2)
    c = _col(failure, "c_star")
    s = _col(failure, "size")
    if c.size:
        q = np.quantile(c, [0, 1 / 3, 2 / 3, 1])
        for i in range(3):
            sel = (c >= q[i]) & (c <= q[i + 1])
            v = np.sort(s[sel])
            if v.size:
                a.step(v, np.arange(1, v.size + 1) / v.size, where="post",
                       label=f"$C^*$ in [{q[i]:.3f}, {q[i + 1]:.3f}]")
        a.set_xscale("log")
    a.set_xlabel("size $S$ of the following event")
    a.set_ylabel("c.d.f.$(S)$")
    a.legend(fontsize=7)
    for tab, s_min, mk in ((p_large, s_large, "o"), (p_scaled, s_scaled, "s")):
        if not tab:
            continue
        m = _col(tab, "c_mid")
        p = _col(tab, "p")
        _interval_bars(b, m, p, _col(tab, "p_lo"), _col(tab, "p_hi"), marker=mk, capsize=2,
                       label=f"$S \\geq {s_min}$")
    b.set_xlabel("$C^*$ of the failure state")
    b.set_ylabel(r"$P(S \geq s \mid C^*)$ (Wilson 95 %)")
    b.legend(fontsize=8)
    return fig


def validation_theta(t: dict):
    """Mean size of the next event and probability to yield against theta (SI Fig. theta b)."""
    fig, (a, b) = _panels(2)
    th = _col(t, "theta_mid")
    a.errorbar(th, _col(t, "S_mean"), _col(t, "S_sem"), marker="o")
    a.set_xlabel(r"$\theta$ (c.d.f.$(L)\propto L^{\theta+1}$ on $0.05<L<0.5$)")
    a.set_ylabel(r"$\bar S$ of the next event")
    _interval_bars(b, th, _col(t, "p_yield"), _col(t, "p_lo"), _col(t, "p_hi"), marker="s",
                   color="C1")
    b.set_xlabel(r"$\theta$")
    b.set_ylabel(r"$P_{yield}$ at the next step (Wilson 95 %)")
    return fig


def validation_calibration(t: dict):
    """alpha, beta and the MSE of both stress calibrations against p0 (SI Fig. fitting d-f)."""
    fig, (a, b, c) = _panels(3, 4.0)
    p = _col(t, "p0")
    for ax, key in ((a, "alpha"), (b, "beta")):
        _interval_bars(ax, p, _col(t, key), _col(t, f"{key}_lo"), _col(t, f"{key}_hi"),
                       marker="o", capsize=2)
        ax.set_xlabel("$p_0$")
    a.set_ylabel(r"$\alpha$ of $\sigma = m\,e^{\alpha C^*}$")
    b.set_ylabel(r"$\beta$ of $\sigma = m\,C^{*\beta}$")
    c.semilogy(p, _col(t, "mse_exp"), "o-", label="exponential")
    c.semilogy(p, _col(t, "mse_pow"), "s--", label="power law")
    c.semilogy(p, _col(t, "sigma_rms") ** 2, "k:", label=r"$\langle\sigma^2\rangle$")
    c.set_xlabel("$p_0$")
    c.set_ylabel("MSE")
    c.legend(fontsize=8)
    return fig


def validation_trace(t: dict, title: str = ""):
    """Cumulative T1 count and shear stress along one avalanche (paper Fig. per homo b)."""
    fig, (a,) = _panels(1, 5.4)
    it = _col(t, "iteration")
    a.plot(it, _col(t, "n_t1"), "o-", ms=3, label="cumulative T1s")
    a.plot(it, _col(t, "n_lost"), ".--", ms=3, label="net lost neighbour pairs")
    a.set_xlabel("FIRE iteration inside the avalanche step")
    a.set_ylabel("T1 count")
    tw = a.twinx()
    tw.plot(it, _col(t, "sigma_xy"), "C3-", label=r"$\sigma_{xy}$")
    tw.set_ylabel(r"$\sigma_{xy}$ ($K_P\sqrt{A_0}$)", color="C3")
    h1, l1 = a.get_legend_handles_labels()
    h2, l2 = tw.get_legend_handles_labels()
    a.legend(h1 + h2, l1 + l2, fontsize=8, loc="center right")
    a.set_title(title, fontsize=9)
    return fig


def validation_triggers(t: dict):
    """Sizes of avalanches triggered by hand at different edges of one configuration."""
    fig, (a, b) = _panels(2)
    lab = np.asarray(t["state"])
    size = _col(t, "size")
    for i, name in enumerate(dict.fromkeys(lab)):
        sel = lab == name
        v = np.sort(size[sel])
        a.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=str(name))
        b.scatter(_col(t, "l")[sel], size[sel], s=12, color=f"C{i}", label=str(name))
    a.set_xlabel("size of the triggered avalanche (lost neighbour pairs)")
    a.set_ylabel("c.d.f. over trigger locations")
    a.legend(fontsize=7)
    b.set_xlabel("normalised length $l$ of the shrunk edge")
    b.set_ylabel("size")
    return fig
