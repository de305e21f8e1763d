"""``eval --plot``: a polar map of where a policy delivers, over distance and bearing."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from mav_master.lab.evaluate import SECTOR_DEG, sector_of
from mav_master.mission.outcome import Outcome

ARC_STEPS = 12


def plot_success_map(report: dict[str, object], band_edges_m: list[float], out_png: Path) -> None:
    """Each cell a Table I band by a 45° sector, coloured by its success rate; each episode a
    dot at its goal (filled: delivered). Ahead of the start heading is up, right is right."""
    from mav_common.plot import pyplot

    plt = pyplot()

    episodes = report["episode_results"]
    farthest = max([e["distance_m"] for e in episodes] + [1.0])
    # The bands out to the first edge beyond the farthest goal.
    edges = [r for r in band_edges_m if r < farthest]
    edges.append(next((r for r in band_edges_m if r >= farthest and math.isfinite(r)), farthest))
    far = edges[-1]
    half = math.radians(SECTOR_DEG / 2.0)
    theta = np.radians(np.arange(-180.0, 180.0 + SECTOR_DEG, SECTOR_DEG)) - half
    # Each episode in the cell of its band and of its sector as eval's tables file it; column
    # 0 is the sector behind (-180°).
    seen, won = np.zeros((2, len(edges) - 1, len(theta) - 1))
    for e in episodes:
        band = int(np.searchsorted(edges, e["distance_m"], side="right")) - 1
        if 0 <= band < len(edges) - 1:
            column = round((sector_of(e["bearing_deg"]) + 180.0) / SECTOR_DEG) % (len(theta) - 1)
            seen[band, column] += 1
            won[band, column] += e["outcome"] == Outcome.GOAL
    rate = np.where(seen > 0, won / np.maximum(seen, 1), np.nan)
    fig = plt.figure(figsize=(6.5, 6.5))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)  # clockwise: a bearing to the right is to the right
    # Each sector drawn in ARC_STEPS slices, so that its cells are arcs, not polygons.
    fine = np.linspace(theta[0], theta[-1], (len(theta) - 1) * ARC_STEPS + 1)
    mesh = ax.pcolormesh(
        fine,
        edges,
        np.ma.masked_invalid(np.repeat(rate, ARC_STEPS, axis=1)),
        cmap="RdYlGn",
        vmin=0,
        vmax=1,
    )
    for won, marker in ((True, "o"), (False, "x")):
        chosen = [e for e in episodes if (e["outcome"] == Outcome.GOAL) is won]
        ax.scatter(
            [math.radians(e["bearing_deg"]) for e in chosen],
            [e["distance_m"] for e in chosen],
            s=10,
            marker=marker,
            c="k" if won else "crimson",
            lw=0.8,
            label="delivered" if won else "not delivered",
        )
    ax.set_rlim(0, far)
    name = Path(str(report["policy"])).name
    ax.set_title(
        f"{name}: success {report['success_rate']:.0%} of {report['episodes']}\n"
        "goal distance (m) and bearing from the start heading",
        fontsize=10,
    )
    fig.colorbar(mesh, ax=ax, shrink=0.7, pad=0.1, label="success rate per band and sector")
    ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.12), fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


CONDITION_TABLES = {
    "by_wind_band": "wind speed",
    "by_wind_relative": "wind against the flight",
    "by_mass": "object mass",
}


def plot_conditions(report: dict[str, object], out_png: Path) -> None:
    """Success by each condition of the drawn worlds (eval's ``by_condition`` tables), the
    policy's bars beside the oracle's on the same seeds, each labelled with its count."""
    from mav_common.plot import pyplot

    plt = pyplot()

    tables = [(key, title) for key, title in CONDITION_TABLES.items() if report.get(key)]
    fig, axes = plt.subplots(1, len(tables), figsize=(5 * len(tables), 4), squeeze=False)
    for ax, (key, title) in zip(axes[0], tables, strict=True):
        rows = report[key]
        x = np.arange(len(rows))
        ax.bar(x - 0.2, [100 * r["success_rate"] for r in rows], 0.4, label=report["policy"])
        if all("oracle_success_rate" in r for r in rows):
            oracle = [100 * r["oracle_success_rate"] for r in rows]
            ax.bar(x + 0.2, oracle, 0.4, label="scripted oracle", color="grey")
        ax.set_xticks(x, [f"{r['condition']}\n({r['episodes']})" for r in rows])
        ax.set_ylim(0, 105)
        ax.set_ylabel("success (%)")
        ax.set_title(f"by {title}")
    fig.legend(*axes[0][0].get_legend_handles_labels(), loc="lower center", ncol=2)
    fig.tight_layout(rect=(0.0, 0.08, 1.0, 1.0))
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
