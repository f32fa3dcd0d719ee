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


def vorticity(u: np.ndarray, cells_per_diameter: int) -> np.ndarray:
    """Vorticity ω = ∂u_y/∂x − ∂u_x/∂y in U_b / D of velocity fields ``u`` ``(..., 2, nx, ny)`` in U_b."""
    h = 1.0 / cells_per_diameter
    return np.gradient(u[..., 1, :, :], h, axis=-2) - np.gradient(u[..., 0, :, :], h, axis=-1)


def _field_frame(env, shape):
    """Extent, grid and cylinder of a field of ``shape`` ``(nx, ny)`` at the finest resolution, in D."""
    geo = env.flow.geometry
    nx, ny = shape
    length, height = nx / geo.n, ny / geo.n
    xc, yc = geo.cylinder_position
    return (length, height), ((np.arange(nx) + 0.5) / geo.n, (np.arange(ny) + 0.5) / geo.n), (xc, yc), geo.n


#: Colour limits of the vorticity plots, U_b / D (the shear layers peak higher; the wake is what matters).
OMEGA_LIMIT = 5.0


def _decorate(ax, plt, size, centre, title):
    ax.add_patch(plt.Circle(centre, 0.5, color="0.8"))
    ax.set_xlim(0, min(size[0], centre[0] + 10))
    ax.set_ylim(0, size[1])
    ax.set_title(title, fontsize=9)
    ax.set_aspect("equal")


def flow_field(env, res, path):
    """|u| (with the u_x = 0 contour) and vorticity, instantaneous and time-averaged, of the controlled flow."""
    plt = _plt()
    size, (x, y), centre, n = _field_frame(env, np.asarray(res["u_now"]).shape[1:])
    extent = (0, size[0], 0, size[1])
    fig, axes = plt.subplots(2, 2, figsize=(15, 4.8))
    lo, hi = res.get("u_window", (50.0, 100.0))
    for row, (u, when) in enumerate(((res["u_now"], "instantaneous"),
                                     (res["u_mean"], f"averaged over t* in [{lo:g}, {hi:g}]"))):
        ax = axes[row, 0]
        im = ax.imshow(np.hypot(u[0], u[1]).T, origin="lower", extent=extent, cmap="viridis", vmin=0, vmax=2)
        ax.contour(x, y, u[0].T, levels=[0.0], colors="white", linewidths=0.8)  # u_x = 0: recirculation
        _decorate(ax, plt, size, centre, f"|u| / U_b, {when} (white: u_x = 0)")
        fig.colorbar(im, ax=ax, fraction=0.02)
        ax = axes[row, 1]
        im = ax.imshow(vorticity(np.asarray(u), n).T, origin="lower", extent=extent, cmap="RdBu_r",
                       vmin=-OMEGA_LIMIT, vmax=OMEGA_LIMIT)
        _decorate(ax, plt, size, centre, f"vorticity ω D / U_b, {when}")
        fig.colorbar(im, ax=ax, fraction=0.02)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def wake_animation(env, res, path, label, fps: int = 8):
    """GIF: the controlled and uncontrolled wakes (vorticity) side by side, C_D(t) and Q(t) below with a cursor.

    Needs ``res`` from ``rollout(..., frames=True)``. The axes are drawn once; each frame redraws only the
    fields, the cylinders, the cursors and the time (Agg blitting), and Pillow writes the GIF.
    """
    from PIL import Image

    plt = _plt()
    frames, frame_t = res["frames"], res["frame_t"]
    size, _, centre, n = _field_frame(env, frames.shape[-2:])
    keep = int(min(frames.shape[-2], round((centre[0] + 10) * n)))  # the plotted part of the channel
    omega = vorticity(frames[..., :keep, :], n)  # (K, 2 flows, nx, ny)
    size = (keep / n, size[1])
    fig = plt.figure(figsize=(10, 5.2), dpi=70)
    grid = fig.add_gridspec(3, 2, height_ratios=[1.2, 1, 1])
    animated = []  # (axes, artist): redrawn on every frame, in this order
    for col, name in enumerate((label, "uncontrolled")):
        ax = fig.add_subplot(grid[0, col])
        im = ax.imshow(omega[0, col].T, origin="lower", extent=(0, size[0], 0, size[1]), cmap="RdBu_r",
                       vmin=-OMEGA_LIMIT, vmax=OMEGA_LIMIT, animated=True)
        _decorate(ax, plt, size, centre, f"{name}: vorticity ω D / U_b")
        ax.patches[-1].set_animated(True)  # the cylinder, drawn over the field
        animated += [(ax, im), (ax, ax.patches[-1])]
    cursors = []
    for row, (key, name) in enumerate((("cd", "$C_D$"), ("q", "$Q/Q_{ref}$")), start=1):
        ax = fig.add_subplot(grid[row, :])
        ax.plot(res["t"], res[key][1], color="0.4", lw=0.8, label="uncontrolled")
        ax.plot(res["t"], res[key][0], color="tab:blue", lw=0.9, label=label)
        ax.set_ylabel(name)
        cursors.append(ax.axvline(frame_t[0], color="tab:red", lw=0.8, animated=True))
        animated.append((ax, cursors[-1]))
        if row == 1:
            ax.legend(fontsize=7, loc="upper right")
    ax.set_xlabel("$t^*$")
    title = fig.suptitle("t* = 00.00", fontsize=9, animated=True)
    fig.tight_layout()
    canvas = fig.canvas
    canvas.draw()  # everything that is not animated
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for k, t in enumerate(frame_t):
        canvas.restore_region(background)
        for (_, im), field in zip(animated[0:4:2], omega[k]):
            im.set_data(field.T)
        for c in cursors:
            c.set_xdata([t, t])
        title.set_text(f"t* = {t:.2f}")
        for ax, artist in animated:
            ax.draw_artist(artist)
        fig.draw_artist(title)
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy()).quantize(colors=128))
    plt.close(fig)
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)


def training_curves(groups, path):
    """Return and mean C_D per iteration. ``groups``: list of (label, list of history rows per seed); with
    several seeds the thick line is their mean, shaded from the lowest to the highest seed, over the
    iterations every seed has reached; each seed is also drawn as a thin line over all its iterations."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.4))
    for label, histories in groups:
        n = min(len(h) for h in histories)
        it = np.arange(1, n + 1)
        for ax, key in zip(axes, ("charts/episodic_return", "charts/mean_drag")):
            data = np.array([[row[key] for row in h[:n]] for h in histories])
            line, = ax.plot(it, data.mean(0), label=label)
            if len(histories) > 1:
                ax.fill_between(it, data.min(0), data.max(0), color=line.get_color(), alpha=0.25, lw=0)
                for h in histories:
                    ax.plot(np.arange(1, len(h) + 1), [row[key] for row in h], color=line.get_color(), lw=0.6,
                            alpha=0.6)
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
