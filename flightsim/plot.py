"""Pictures of a flight: tracks seen from above and heights over time."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402  (the backend must be chosen first)


@dataclass
class Track:
    """One thing's path, local NED in metres."""

    label: str
    t_s: list[float]
    n_m: list[float]
    e_m: list[float]
    d_m: list[float]


TEXT_COLUMNS = ("contacts", "payload_state")  # the truth log's columns of words


def read_truth(path: Path) -> dict[str, list]:
    """A truth log's columns: numbers (NaN where empty), and TEXT_COLUMNS as strings."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        return {}
    return {
        key: (
            [r[key] for r in rows]
            if key in TEXT_COLUMNS
            else [float(r[key]) if r[key] != "" else float("nan") for r in rows]
        )
        for key in rows[0]
    }


def truth_tracks(truth_csv: Path) -> list[Track]:
    t = read_truth(truth_csv)
    names = [("v1", "drone 1 (master, left)"), ("v2", "drone 2 (slave, right)")]
    names.append(("payload", "object"))
    return [
        Track(label, t["t_s"], t[f"{p}_n_m"], t[f"{p}_e_m"], t[f"{p}_d_m"])
        for p, label in names
        if f"{p}_n_m" in t
    ]


def plot_tracks(
    tracks: list[Track], out_png: Path, goal_ne_m: tuple[float, float] | None = None
) -> None:
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5.5))
    for track in tracks:
        (line,) = top.plot(track.e_m, track.n_m, label=track.label)
        side.plot(track.t_s, [-d for d in track.d_m], color=line.get_color(), label=track.label)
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
