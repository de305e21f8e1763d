"""The world's physical properties over 250 seeded scenarios of the states the pair's faults
lead into (flightsim/world/scenarios.py): every state finite at every step, and no disarmed drone
given energy by the ground. ``flightsim scenarios --count 5000`` runs more."""

from __future__ import annotations

import pytest

from flightsim.world.scenarios import KINDS, Scenario, run

SEED = 0
CHUNKS = 5
PER_CHUNK = 50  # every kind among them, with and without wind (below)


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_every_step_of_every_scenario_is_finite_and_gains_no_energy(
    chunk: int, world_config, copter_params
) -> None:
    findings = run(PER_CHUNK, SEED, world_config, copter_params, first=chunk * PER_CHUNK)
    assert findings.scenarios == PER_CHUNK
    assert findings.non_finite == [] and findings.energy_gains == [] and findings.too_fast == []
    # Disarmed drones fell, and none faster than a fall from the highest start (8 m) allows.
    assert 0.0 < findings.max_disarmed_speed_mps < 13.0


def test_the_scenarios_cover_every_kind_with_and_without_wind() -> None:
    drawn = [Scenario.draw(SEED, i) for i in range(CHUNKS * PER_CHUNK)]
    for kind in KINDS:
        of_kind = [s for s in drawn if s.kind == kind]
        assert any(s.wind_ne_mps for s in of_kind) and any(not s.wind_ne_mps for s in of_kind)
    touch_downs = [s.speed_mps for s in drawn if s.kind == "touch-down"]
    assert max(touch_downs) > 2.5 and max(touch_downs) <= 3.0
    assert Scenario.draw(SEED, 7) == drawn[7]  # drawn from (seed, index) alone
