"""Evaluation figures (matplotlib, Agg)."""

from __future__ import annotations

import numpy as np

from afc_graph.plots import pyplot as _plt


def time_series(res, symmetric_cd, training_t_end, path, label):
    plt = _plt()
    t = res["t"]
    cf = np.hypot(res["cd"], res["cl"])
    fig, axes = plt.subplots(4, 1, figsize=(9, 8), sharex=True)
    for ax, name, data, sym in ((axes[0], "$C_D$", res["cd"], symmetric_cd), (axes[1], "$C_L$", res["cl"], 0.0),
                                (axes[2], "$C_F$", cf, symmetric_cd), (axes[3], "$Q/Q_{ref}$", res["q"], None)):
        ax.axvspan(0, training_t_end, color="0.92", label="training window")
        ax.plot(t, data[1], color="0.4", lw=0.8, label="uncontrolled")
        ax.plot(t, data[0], color="tab:blue", lw=0.9, label=label)
        if sym is not None:
            ax.axhline(sym, color="tab:green", ls="--", lw=0.8, label="symmetric")
        ax.set_ylabel(name)
    axes[0].legend(fontsize=7, ncol=4, loc="upper right")
    axes[-1].set_xlabel("$t^*$")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def flow_field(env, res, path):
    plt = _plt()
    geo = env.flow.geometry
    nx, ny = np.asarray(res["u_now"]).shape[1:]  # the field spans the channel at the finest resolution
    length, height = nx / geo.n, ny / geo.n
    xc, yc = np.array(geo.cylinder_centre) / geo.n
    x = (np.arange(nx) + 0.5) / geo.n
    y = (np.arange(ny) + 0.5) / geo.n
    fig, axes = plt.subplots(2, 1, figsize=(9, 4.6))
    lo, hi = res.get("u_window", (50.0, 100.0))
    averaged = f"averaged over t* in [{lo:g}, {hi:g}]"
    for ax, u, title in ((axes[0], res["u_now"], "instantaneous"), (axes[1], res["u_mean"], averaged)):
        speed = np.hypot(u[0], u[1]).T
        im = ax.imshow(speed, origin="lower", extent=(0, length, 0, height), cmap="viridis", vmin=0, vmax=2)
        ax.contour(x, y, u[0].T, levels=[0.0], colors="white", linewidths=0.8)  # u_x = 0: recirculation
        ax.add_patch(plt.Circle((xc, yc), 0.5, color="0.8"))
        ax.set_xlim(0, min(length, xc + 10))
        ax.set_title(f"|u| / U_b, {title} (white: u_x = 0)", fontsize=9)
        ax.set_aspect("equal")
        fig.colorbar(im, ax=ax, fraction=0.02)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def training_curves(runs, path):
    """``runs``: list of (label, history rows)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
    for label, hist in runs:
        it = [r["iteration"] for r in hist]
        axes[0].plot(it, [r["charts/episodic_return"] for r in hist], label=label)
        axes[1].plot(it, [r["charts/mean_drag"] for r in hist], label=label)
    axes[0].set_ylabel("episodic return")
    axes[1].set_ylabel("mean $C_D$ over the episode")
    for ax in axes:
        ax.set_xlabel("iteration")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def invariance_comparison(reports, path):
    """Paper-style figure: C_D, C_L and Q/Q_ref over time, original vs transformed, one column per report.

    ``reports``: list of (label, InvarianceReport).
    """
    plt = _plt()
    fig, axes = plt.subplots(3, len(reports), figsize=(4.5 * len(reports), 6.5), sharex=True, squeeze=False)
    for col, (label, rep) in enumerate(reports):
        s = rep.series
        for row, (key, name) in enumerate((("drag", "$C_D$"), ("lift", "$C_L$"), ("q", "$Q/Q_{ref}$"))):
            ax = axes[row, col]
            ax.plot(s["t"], s[key], color="tab:blue", lw=1.0, label="original")
            ax.plot(s["t"], s[key + "_transformed"], color="tab:orange", lw=1.0, ls="--", label=rep.transform)
            if "drag_uncontrolled" in s and key == "drag":
                ax.plot(s["t"], s["drag_uncontrolled"], color="0.5", lw=0.8, label="uncontrolled")
            if col == 0:
                ax.set_ylabel(name)
        verdict = {True: "passed", False: "FAILED", None: "measured"}[rep.passed]
        axes[0, col].set_title(f"{label}: {rep.transform} ({verdict})", fontsize=9)
        axes[0, col].legend(fontsize=7)
        axes[-1, col].set_xlabel("$t^*$")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
