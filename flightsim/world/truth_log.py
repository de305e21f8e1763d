"""The truth log: a CSV of what really happened, written by the world each step and read back
for scripts, tests and mav_common/plot.py's pictures."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import TextIO

from mav_common.errors import ConfigError
from mav_common.plot import Track

TEXT_COLUMNS = ("contacts", "payload_state")  # the truth log's columns of words


def truth_columns(vehicles: int) -> list[str]:
    cols = ["t_s"]
    for i in range(1, vehicles + 1):
        v = f"v{i}"
        cols += [f"{v}_n_m", f"{v}_e_m", f"{v}_d_m", f"{v}_vn_mps", f"{v}_ve_mps", f"{v}_vd_mps"]
        cols += [f"{v}_roll_rad", f"{v}_pitch_rad", f"{v}_yaw_rad", f"{v}_armed"]
    cols += ["payload_n_m", "payload_e_m", "payload_d_m"]
    cols += ["payload_vn_mps", "payload_ve_mps", "payload_vd_mps"]
    cols += ["tension1_n", "tension2_n", "contacts", "payload_state"]
    return cols


class TruthLog:
    """Writes one row per call to ``write``; ``contacts`` is a ';'-joined list of active ones."""

    def __init__(self, path: Path, vehicles: int) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh: TextIO = open(self.path, "w", newline="")  # noqa: SIM115 (closed by close())
        except OSError as exc:
            raise ConfigError(f"cannot write the truth log {path}: {exc.strerror}") from None
        self._writer = csv.writer(self._fh)
        self._writer.writerow(truth_columns(vehicles))

    def write(self, row: list[float | int | str]) -> None:
        self._writer.writerow([f"{x:.4f}" if isinstance(x, float) else x for x in row])

    def close(self) -> None:
        self._fh.close()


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
