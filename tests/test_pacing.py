"""flightsim/sitl/pacing.py on a synthetic clock: whom the world waits for, and for how long."""

from __future__ import annotations

import pytest

from flightsim.sitl.pacing import LAG_S, REQUEST_EVERY_S, STALL_WALL_S, Pacing

CLIENT, OTHER = (0, 1), (1, 2)


def _requests(
    pacing: Pacing, until_s: float, step_s: float = 0.01, speedup: float = 1e9
) -> list[int]:
    """The requests a world stepping ``step_s`` at a time to ``until_s`` sends, as ts1 (ns),
    its wall clock running ``speedup`` times slower than its own."""
    sent = []
    for step in range(round(until_s / step_s) + 1):
        if (ts1 := pacing.request(step * step_s, step * step_s / speedup)) is not None:
            sent.append(ts1)
    return sent


def test_a_request_every_request_period_of_simulated_time() -> None:
    sent = _requests(Pacing(), 1.0)
    assert len(sent) == round(1.0 / REQUEST_EVERY_S) + 1
    assert {b - a for a, b in zip(sent, sent[1:], strict=False)} == {round(REQUEST_EVERY_S * 1e9)}


def test_a_client_that_never_answers_is_never_waited_for() -> None:
    pacing = Pacing()
    _requests(pacing, 10.0)
    assert pacing.waiting_for(10.0, wall_s=0.0) is None


def test_the_world_holds_lag_s_ahead_of_an_answering_client_and_no_further() -> None:
    pacing = Pacing()
    ts1 = _requests(pacing, 1.0)[-1]  # the request at 1.0 s
    assert pacing.answered(CLIENT, ts1, wall_s=5.0)  # its first answer: waited for from now on
    assert not pacing.answered(CLIENT, ts1, wall_s=5.0)
    assert pacing.waiting_for(1.0 + LAG_S - 1e-9, wall_s=5.0) is None
    assert pacing.waiting_for(1.0 + LAG_S + 0.01, wall_s=5.0) == CLIENT
    # An older answer arriving late does not move it back.
    first = round(0.5e9)
    pacing.answered(CLIENT, first, wall_s=5.1)
    assert pacing.waiting_for(1.0 + LAG_S - 1e-9, wall_s=5.1) is None


def test_an_answer_to_no_request_of_ours_is_ignored() -> None:
    pacing = Pacing()
    _requests(pacing, 1.0)
    assert not pacing.answered(CLIENT, 123_456_789, wall_s=0.0)
    assert pacing.waiting_for(100.0, wall_s=0.0) is None


def test_a_client_reading_a_backlog_holds_the_world_until_it_has_caught_up() -> None:
    """At 1000x, a client answering its backlog echoes a request 2,000 requests old: the world
    waits for it. A request sent more than STALL_WALL_S of wall time ago is forgotten."""
    pacing = Pacing()
    sent = _requests(pacing, 100.0, speedup=1000.0)  # 100 s of the world in 0.1 s of wall
    assert len(sent) > 2000
    assert pacing.answered(CLIENT, sent[0], wall_s=0.1)
    assert pacing.waiting_for(100.0, wall_s=0.1) == CLIENT
    pacing.answered(CLIENT, sent[-1], wall_s=0.2)
    assert pacing.waiting_for(100.0, wall_s=0.2) is None
    later = Pacing()
    sent = _requests(later, 3000.0, speedup=1000.0)  # 3 s of wall
    assert not later.answered(OTHER, sent[0], wall_s=3.0)
    assert later.answered(OTHER, sent[len(sent) // 2], wall_s=3.0)  # sent 1.5 s ago


def test_a_client_silent_past_stall_wall_s_is_let_go_until_it_answers_again() -> None:
    pacing = Pacing()
    sent = _requests(pacing, 2.0)
    pacing.answered(CLIENT, sent[10], wall_s=100.0)  # 1.0 s
    pacing.answered(OTHER, sent[20], wall_s=100.0)  # 2.0 s
    assert pacing.waiting_for(2.0, wall_s=100.0 + STALL_WALL_S) == CLIENT
    assert pacing.waiting_for(2.0, wall_s=100.0 + STALL_WALL_S + 0.01) is None
    assert pacing.stalled(wall_s=100.0 + STALL_WALL_S + 0.01) == [CLIENT, OTHER]
    assert pacing.stalled(wall_s=200.0) == []
    assert pacing.answered(CLIENT, sent[20], wall_s=200.0)  # back: waited for again
    assert pacing.waiting_for(2.0 + LAG_S + 0.01, wall_s=200.0) == CLIENT


def test_a_client_gone_is_not_waited_for() -> None:
    pacing = Pacing()
    sent = _requests(pacing, 1.0)
    pacing.answered(CLIENT, sent[0], wall_s=0.0)
    pacing.gone(CLIENT)
    assert pacing.waiting_for(1.0, wall_s=0.0) is None


@pytest.mark.parametrize("step_s", [0.005, 0.02, 0.05])
def test_an_answer_echoes_one_of_the_latest_requests_at_any_step(step_s: float) -> None:
    pacing = Pacing()
    sent = _requests(pacing, 3.0, step_s)
    assert pacing.answered(CLIENT, sent[-1], wall_s=0.0)
    assert pacing.waiting_for(sent[-1] / 1e9 + LAG_S - 1e-9, wall_s=0.0) is None
    assert pacing.waiting_for(sent[-1] / 1e9 + LAG_S + 1e-3, wall_s=0.0) == CLIENT
