"""The checks before the take-off: what the master waits for, and refuses to fly without,
before its first command to either drone."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from mav_common.gcs_failsafe import describe as describe_gcs_failsafe
from mav_common.gcs_failsafe import gcs_failsafe_params
from mav_common.protocol import GPS_FIX_3D
from mav_master.config import MissionConfig
from mav_master.link.pair_link import MissionError, PairLink

# TIMESYNC answers from each drone, with every stream on, that the master judges its lag by
# before the take-off (they come every 0.5 s, while the estimate converges).
PACE_ANSWERS = 3


@dataclass(frozen=True)
class Preflight:
    """Both drones, checked over ``link`` for a mission flown by ``config`` (master.toml's
    ``[mission]``); ``say(phase, text)`` tells each step (the mission's progress)."""

    config: MissionConfig
    link: PairLink
    say: Callable[[str, str], None]

    @property
    def both(self) -> tuple[int, int]:
        return (self.link.master_sysid, self.link.slave_sysid)

    def run(self) -> None:
        """Every stream asked of both autopilots arriving, both homes, a 3D fix and a
        converged estimate, each autopilot's own readiness to arm; and a master that reads
        its autopilot in time, before any command and again with every stream on. A
        MissionError names what is missing."""
        link, cfg = self.link, self.config
        self.say("waiting", "waiting for both drones: their streams, GPS fix, home, estimator")
        self._wait_for_streams()
        self._require_pace(link.first_time_s, answers=0)
        streams_since_s = link.time_s
        # The own autopilot lands by itself if this master dies, when drone 2's relay would.
        firmware = link.requests[link.master_sysid].firmware
        gcs = gcs_failsafe_params(link.master_sysid, cfg.radio_lost_land_s)
        link.set_params(link.master_sysid, firmware.param_names(gcs))
        self.say("waiting", describe_gcs_failsafe(link.master_sysid, gcs, firmware))
        link.pair.start(link.homes)
        sigma = cfg.ready_pos_sigma_m

        def healthy() -> bool:
            return all(
                link.gps_fix.get(s, 0) >= GPS_FIX_3D
                and link.pair.estimators[s].initialised
                and link.pair.estimators[s].attitude_rad is not None
                and link.pair.estimators[s].pos_sigma_m < sigma
                for s in self.both
            )

        link.wait_until(healthy, cfg.ready_timeout_s, "a converged estimate")
        self._wait_ready_to_arm()
        self._require_pace(streams_since_s)

    def _wait_for_streams(self) -> None:
        """Until every message asked of both autopilots has come (ArduCopter streams nothing
        unasked), and both homes are known; each missing one named if not."""
        link = self.link
        try:
            link.wait_until(
                lambda: len(link.homes) == 2 and all(r.complete for r in link.requests.values()),
                self.config.ready_timeout_s,
                "both drones' streams and homes",
            )
        except MissionError as exc:
            missing = [r.describe_missing() for r in link.requests.values() if not r.complete]
            if not missing:
                raise
            raise MissionError(f"{exc}: {'; '.join(missing)}") from None

    def _wait_ready_to_arm(self) -> None:
        """Until both autopilots would arm (SYS_STATUS's pre-arm check, EKF_STATUS_REPORT's
        position), saying each PreArm text that comes meanwhile; the last ones said name what
        held a drone back when the wait runs out."""
        link, timeout_s = self.link, self.config.arm_ready_timeout_s
        shown = len(link.texts)

        def ready() -> bool:
            nonlocal shown
            for _, sysid, _, text in link.texts[shown:]:
                if text.startswith("PreArm"):
                    self.say("waiting", f"drone {sysid}: {text}")
            shown = len(link.texts)
            return all(link.ready_to_arm(s) for s in self.both)

        try:
            link.wait_until(ready, timeout_s, "both autopilots ready to arm")
        except MissionError:
            held = [s for s in self.both if not link.ready_to_arm(s)]
            said = {s: [t for t in link.texts_of(s) if t.startswith("PreArm")] for s in held}
            why = "; ".join(
                f"drone {s}" + (f' said "{said[s][-1]}"' if said[s] else " gave no reason")
                for s in held
            )
            raise MissionError(
                f"not ready to arm after {timeout_s:g} s (sim) (mission.arm_ready_timeout_s): {why}"
            ) from None

    def _require_pace(self, since_s: float, answers: int = PACE_ANSWERS) -> None:
        """How late this master hears each drone, by the TIMESYNC answers since ``since_s``
        (at least ``answers`` from each, waited for): beyond ``max_link_lag_s``, the
        mission's waits cannot hold, and it says so in a sentence instead of failing in the
        air."""
        link, limit_s = self.link, self.config.max_link_lag_s
        link.wait_until(
            lambda: all(len(link.lags_since(s, since_s)) >= answers for s in self.both),
            self.config.ready_timeout_s,
            f"{answers} TIMESYNC answers from each drone",
        )
        for sysid in self.both:
            worst_s = max(link.lags_since(sysid, since_s), default=0.0)
            if worst_s > limit_s:
                raise MissionError(
                    f"this master hears drone {sysid} up to {worst_s:.1f} s of its clock late "
                    f"(TIMESYNC, both ways), more than mission.max_link_lag_s ({limit_s:g} s): "
                    f"its {self.config.stale_s:g} s waits cannot hold; not taking off "
                    "(a radio link this slow, or a SITL faster than this machine lets the "
                    "companions read: run it slower, or let it pace its clients)"
                )
