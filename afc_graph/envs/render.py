"""Flow pictures: velocity magnitude with cylinder, jets, probes and graph edges (matplotlib, Agg)."""

from __future__ import annotations

import numpy as np


def render_flow(env, index: int = 0, width_px: int = 960) -> np.ndarray:
    """RGB array ``(H, W, 3)`` uint8 of flow ``index`` of a :class:`CylinderEnv`."""
    from matplotlib.patches import Circle, Wedge

    from ..plots import pyplot

    plt = pyplot()

    flow = env.flow
    geo = flow.geometry
    _, ux, uy = flow.macroscopic(type(env.state)(env.state.populations[index:index + 1],
                                                 env.state.jet_strength[index:index + 1],
                                                 env.state.step[index:index + 1]))
    speed = np.hypot(ux[0].cpu().numpy(), uy[0].cpu().numpy()).T
    length, height = speed.shape[1] / geo.n, speed.shape[0] / geo.n  # the field spans the channel
    xc, yc = geo.cylinder_position
    shown = min(length, xc + 9.0)
    fig = plt.figure(figsize=(width_px / 100, width_px / 100 * height / shown * 1.25), dpi=100)
    ax = fig.add_axes([0.0, 0.0, 1.0, 0.8])
    ax.imshow(speed, origin="lower", extent=(0, length, 0, height), cmap="viridis", vmin=0, vmax=2.0)
    ax.add_patch(Circle((xc, yc), 0.5, color="0.85", zorder=3))
    q = float(env.state.jet_strength[index]) / geo.q_ref
    half = env.scenario.jets.width_deg / 2
    for centre, sign in ((90.0, 1.0), (-90.0, -1.0)):
        colour = "tab:red" if sign * q > 0 else "tab:blue"
        ax.add_patch(Wedge((xc, yc), 0.5, centre - half, centre + half, width=0.12, color=colour, zorder=4))
    pos = env.node_positions.cpu().numpy() + np.array([xc, yc])
    for i, j in env.probe_graph.edges:
        ax.plot(pos[[i, j], 0], pos[[i, j], 1], color="white", lw=0.6, alpha=0.7, zorder=5)
    ax.scatter(pos[:, 0], pos[:, 1], s=12, color="white", edgecolor="black", lw=0.5, zorder=6)
    ax.set_xlim(0, shown)
    ax.set_ylim(0, height)
    ax.set_axis_off()
    t = float(flow.time(env.state)[index])
    fig.text(0.01, 0.86, f"{env.scenario.name}   t* = {t:.2f}   Q/Q_ref = {q:+.4f}", fontsize=11)
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return image
