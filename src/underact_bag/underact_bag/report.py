"""The Markdown report of a run, and where a bag's reports go."""
from __future__ import annotations

import os

from underact_core.metrics import format_figures

from .signals import RunSignals


def markdown_report(name: str, fig: dict, sig: RunSignals, plots: dict) -> str:
    def num(v, fmt):
        return "never" if v is None else format(v, fmt)

    lines = [f"# Run {name}", "",
             f"Desired state {list(sig.desired)} from {sig.desired_source}. Settling band +-{fig['band_rad']:g} rad; "
             f"steady-state error = mean |e| over the last {fig['steady_window_s']:g} s; "
             f"duration {fig['duration_s']:.2f} s.", "",
             "| joint | max overshoot (rad) | max overshoot (%) | settling time (s) | steady-state error (rad) | final error (rad) |",
             "|---|---|---|---|---|---|"]
    for joint, j in fig["joints"].items():
        lines.append(f"| {joint} | {j['overshoot_rad']:.4f} | {num(j['overshoot_percent'], '.1f')} | "
                     f"{num(j['settling_time'], '.2f')} | {j['steady_state_error']:.4f} | {j['final_error']:.4f} |")
    tin = ", ".join(f"controller {k}: {v:.2f} s" for k, v in fig["time_in_controller_s"].items()) or "no decisions recorded"
    lines += ["", f"Max |torque| {fig['max_abs_torque']:.3f} N m ({fig['torque_source']}); "
              f"max |torque_command| {fig['max_abs_command']:.3f} N m; switches {fig['switches']}; {tin}.", ""]
    for key, path in plots.items():
        lines.append(f"![{key}]({os.path.basename(path)})")
    lines += ["", "```", format_figures(fig), "```", ""]
    return "\n".join(lines)


def report_stem(bag_path: str, out_dir: str | None = None) -> str:
    bag_path = os.path.normpath(os.path.abspath(bag_path))
    base = os.path.basename(bag_path)
    if base.endswith(".mcap"):
        base = base[:-len(".mcap")]
    return os.path.join(out_dir or os.path.dirname(bag_path), base)
