"""``companion eval coordination``'s outputs: the Markdown table and the plot."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from companion.eval.coordination import CoordinationResult

SETTLE_BAND_DEG = 10.0


def report_markdown(summary: dict[str, Any]) -> str:
    lines = [f"### {summary['scenario']}: {summary['uavs']} UAVs, estimator "
             f"{summary['estimator']}, delay {summary['delay_s']} s, loss {summary['loss']}, "
             f"drop {summary['drop_uav']}, {summary['runs']} run(s), seed {summary['seed']}", "",
             "| law | settled | settle s | respace s | phase err max deg | phase err rms deg "
             "| radial rms m (per UAV) | min sep m | bank max deg | airspeed m/s |",
             "|---|---|---|---|---|---|---|---|---|---|"]

    def f(v: Any) -> str:
        return "-" if v is None else f"{v:.3g}"

    for law, m in summary["laws"].items():
        radial = ", ".join(f(x) for x in m["radial_error_rms_m"])
        lines.append(f"| {law} | {m['settled_runs']}/{m['runs']} | {f(m['settle_time_s'])} | "
                     f"{f(m['respace_time_s'])} | {f(m['phase_error_max_deg'])} | "
                     f"{f(m['phase_error_rms_deg'])} | {radial} | {f(m['min_separation_m'])} | "
                     f"{f(m['bank_max_deg'])} | {f(m['airspeed_min_m_s'])}-"
                     f"{f(m['airspeed_max_m_s'])} |")
    lines += ["", f"Phase error: gap between phase-adjacent UAVs minus 2 pi / N, after "
              f"settling (within {SETTLE_BAND_DEG:g} deg for good; second half of the run if "
              "never); means over runs."]
    return "\n".join(lines) + "\n"


def plot(results: dict[str, CoordinationResult], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(results), 3, figsize=(16, 4.5 * len(results)), squeeze=False)
    for row, (law, res) in enumerate(results.items()):
        ax = axes[row]
        for j in range(res.config.uavs):
            ax[0].plot(res.own_ne_m[:, j, 1], res.own_ne_m[:, j, 0], lw=0.7, label=f"UAV {j}")
            ax[1].plot(res.t_s, res.range_m[:, j], lw=0.7, label=f"UAV {j}")
        ax[0].plot(res.target_ne_m[:, 1], res.target_ne_m[:, 0], "k--", lw=1.0, label="target")
        ax[1].axhline(res.config.gains.radius_m, color="k", lw=0.8)
        ax[2].plot(res.t_s, np.degrees(res.phase_error_rad), lw=0.8)
        ax[2].axhline(SETTLE_BAND_DEG, color="k", lw=0.8, ls=":")
        ax[0].set(xlabel="east m", ylabel="north m", title=f"{law}: paths", aspect="equal")
        ax[1].set(xlabel="t s", ylabel="distance to target m", title=f"{law}: distances")
        ax[2].set(xlabel="t s", ylabel="largest |gap - 2pi/N| deg",
                  title=f"{law}: phase error")
        for a in ax:
            a.grid(True, alpha=0.3)
        ax[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
