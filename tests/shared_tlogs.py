"""Real tlogs from other ground stations, in shared/data beside the repo; tests of them skip
where the repo was cloned alone."""

from __future__ import annotations

from pathlib import Path

import pytest

TLOGS = Path(__file__).resolve().parents[2] / "shared" / "data" / "tlogs"
GUIDED = TLOGS / "arducopter-sitl-guided.tlog"  # a real ArduCopter SITL's GUIDED flight
NOFIX = TLOGS / "arducopter-ground-nofix.tlog"

needs_shared_tlogs = pytest.mark.skipif(
    not GUIDED.exists(), reason="shared/data/tlogs is not beside the repo"
)
