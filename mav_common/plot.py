"""Pictures of a flight: tracks seen from above and heights over time (matplotlib, loaded only
when a picture is drawn, so that a slave without it imports this module all the same)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any


def pyplot() -> Any:
    """matplotlib's pyplot, drawing to files (the Agg backend), with no display needed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@dataclass
class Track:
    """One thing's path, local NED in metres."""

    label: str
    t_s: list[float]
    n_m: list[float]
    e_m: list[float]
    d_m: list[float]


def plot_tracks(
    tracks: list[Track], out_png: Path, goal_ne_m: tuple[float, float] | None = None
) -> None:
    plt = pyplot()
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
