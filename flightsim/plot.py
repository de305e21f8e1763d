"""Pictures of a flight from its truth log: tracks seen from above and from the side."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)


def read_truth(path: Path) -> dict[str, list[float]]:
    """Numeric columns of a truth log (the ``contacts`` column is left out)."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    return {
        key: [float(r[key]) if r[key] != "" else float("nan") for r in rows]
        for key in rows[0]
        if key != "contacts"
    }


def plot_tracks(
    truth_csv: Path, out_png: Path, goal_ne_m: tuple[float, float] | None = None
) -> None:
    t = read_truth(truth_csv)
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5.5))
    series = [
        ("v1", "drone 1 (master, left)", "tab:blue"),
        ("v2", "drone 2 (slave, right)", "tab:orange"),
    ]
    series.append(("payload", "object", "tab:green"))
    for prefix, label, colour in series:
        if f"{prefix}_n_m" not in t:
            continue
        n, e, d = t[f"{prefix}_n_m"], t[f"{prefix}_e_m"], t[f"{prefix}_d_m"]
        top.plot(e, n, color=colour, label=label)
        side.plot(t["t_s"], [-x for x in d], color=colour, label=label)
    if goal_ne_m is not None:
        top.plot(goal_ne_m[1], goal_ne_m[0], "r*", markersize=14, label="goal")
    top.set_xlabel("east (m)")
    top.set_ylabel("north (m)")
    top.set_title("seen from above")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="best")
    top.grid(True, alpha=0.3)
    side.set_xlabel("time (s)")
    side.set_ylabel("height above home (m)")
    side.set_title("seen from the side")
    side.grid(True, alpha=0.3)
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
