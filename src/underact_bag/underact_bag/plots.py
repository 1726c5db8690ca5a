"""PNG plots of a run's signals, like the thesis's figures 4.13-4.21 (matplotlib, Agg)."""
from __future__ import annotations

from .signals import RunSignals


def write_plots(sig: RunSignals, stem: str, title: str, band: float) -> dict:
    """PNG plots like the thesis's figures 4.13-4.21: angles, velocities, torque, active controller."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = {}
    qd = (sig.desired[0], sig.desired[2])

    def save(fig, key):
        path = f"{stem}.{key}.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths[key] = path

    fig, ax = plt.subplots(figsize=(8, 4))
    for j, (name, style) in enumerate((("q1 (shoulder)", "-"), ("q2 (elbow)", "--"))):
        line, = ax.plot(sig.t, [p[j] for p in sig.positions], style, label=name)
        ax.axhline(qd[j], color=line.get_color(), linewidth=0.6, linestyle=":")
        ax.fill_between([sig.t[0], sig.t[-1]], qd[j] - band, qd[j] + band, color=line.get_color(), alpha=0.08)
    ax.set(xlabel="time (s)", ylabel="angle (rad)", title=f"{title}: joint angles (band \u00b1{band:g} rad)")
    ax.grid(True, alpha=0.3)
    ax.legend()
    save(fig, "angles")

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(sig.t, [v[0] for v in sig.velocities], "-", label="dq1 (shoulder)")
    ax.plot(sig.t, [v[1] for v in sig.velocities], "--", label="dq2 (elbow)")
    ax.set(xlabel="time (s)", ylabel="velocity (rad/s)", title=f"{title}: joint velocities")
    ax.grid(True, alpha=0.3)
    ax.legend()
    save(fig, "velocities")

    fig, ax = plt.subplots(figsize=(8, 4))
    if sig.command:
        ax.step(sig.command_t, sig.command, where="post", linewidth=0.8, label="torque_command (supervisor)")
    if sig.torque:
        ax.step(sig.torque_t, sig.torque, where="post", label="applied (joint_states effort)")
    ax.set(xlabel="time (s)", ylabel="torque (N m)", title=f"{title}: shoulder torque")
    ax.grid(True, alpha=0.3)
    ax.legend()
    save(fig, "torque")

    fig, ax = plt.subplots(figsize=(8, 2.5))
    if sig.active:
        ax.step(sig.active_t, sig.active, where="post")
    ax.set(xlabel="time (s)", ylabel="controller", title=f"{title}: active controller", yticks=[1, 2], ylim=(0.5, 2.5))
    ax.grid(True, alpha=0.3)
    save(fig, "active")
    return paths
