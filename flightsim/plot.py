"""The truth log's columns, and its tracks for mav_common/plot.py's pictures."""

from __future__ import annotations

import csv
from pathlib import Path

from mav_common.plot import Track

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
