"""How the pair comes down together when its mission cannot go on: an abort that holds and
lands both, and a follow-down beside a drone that a ground station or a failsafe took over."""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import Mode, mode_params, set_mode
from mav_master.config import MasterConfig
from mav_master.link.pair_link import MissionError, PairLink
from mav_master.mission.pair_failsafe import Follower, PairFaultError
from mav_master.policy.actions import velocity_setpoint

ABORT_HOLD_S = 2.0  # BRAKE this long before landing after an abort in flight
LAND_TIMEOUT_S = 120.0


class PairDescent:
    """Brings both drones of ``link`` down; ``say(phase, text)`` reports each step."""

    def __init__(
        self, config: MasterConfig, link: PairLink, say: Callable[[str, str], None]
    ) -> None:
        self.config = config
        self.link = link
        self.say = say
        self.both = (link.master_sysid, link.slave_sysid)
        self._next_land_s = 0.0  # when an unheard drone 2 is told to land again

    def abort(self, phase: str) -> None:
        """Bring the pair down together, and wait until both are heard disarmed; best effort.

        Before the take-off nothing is armed, and nothing is sent. Taking off (arming
        included), both land at once. In flight, both hold in BRAKE for
        ABORT_HOLD_S, then land. Drone 2 unheard (the radio link) is landed by its relay's
        failsafe ``radio_lost_land_s`` after it last heard the master: the own drone holds
        (in BRAKE in flight; in a take-off, climbing on to drone 2's height) until then, or
        until drone 2 is heard again, and lands with it. A mode change is commanded and
        acknowledged like any command, and sent all the same to a drone 2 that cannot be
        heard.
        """
        link, slave = self.link, self.link.slave_sysid
        if phase == "ground":
            self.say("abort", "abort: before the take-off; both stay on the ground")
            return
        try:
            land_at_s = link.time_s
            if phase == "flight":
                self._mode_both(Mode.BRAKE)
                land_at_s += ABORT_HOLD_S
            unheard = slave in link.stale()
            if unheard:
                since_s = link.last_seen_s.get(slave, link.time_s)
                land_at_s = max(link.time_s, since_s + self.config.mission.radio_lost_land_s)
                self.say(
                    "abort",
                    f"abort: drone {slave} unheard since t = {since_s:.1f} s: holding until "
                    f"t = {land_at_s:.1f} s, when its relay lands it",
                )
            link.wait_until(
                lambda: link.time_s >= land_at_s or (unheard and slave not in link.stale()),
                land_at_s - link.time_s,
                "the time to land",
            )
            self._mode_both(Mode.LAND)
            self.say("abort", "abort: both drones told to land")
            link.wait_until(self.both_down, LAND_TIMEOUT_S, "both disarmed")
        except MissionError as exc:
            self.say("abort", f"abort: could not finish the landing ({exc})")
            return
        if slave in link.stale():
            self.say(
                "abort",
                f"abort: drone {link.master_sysid} landed and disarmed, drone {slave} "
                "unheard (its relay lands it)",
            )
        else:
            self.say("abort", "abort: both landed and disarmed")

    def follow_down(self, fault: PairFaultError) -> None:
        """The other drone follows the faulted one down beside it (pair_failsafe.Follower),
        lands once it is low or landed, and both are waited for disarmed; best effort."""
        link, cfg = self.link, self.config.pair_failsafe
        leader = fault.sysid
        other = link.slave_sysid if leader == link.master_sysid else link.master_sysid
        follower = Follower(link, cfg, other, leader)
        self.say("pair failsafe", f"drone {other} follows drone {leader} down beside it")
        resend_s = 1.0 / self.config.actions.resend_hz
        next_send_s, give_up_s = link.time_s, link.time_s + cfg.follow_timeout_s
        try:
            while not follower.leader_down():
                if leader in link.stale() or link.time_s > give_up_s:
                    why = "unheard" if leader in link.stale() else "not down in time"
                    self.say("pair failsafe", f"drone {leader} {why}: landing drone {other} here")
                    break
                if link.time_s >= next_send_s:
                    ms = round(link.time_s * 1000)
                    link.send(other, velocity_setpoint(other, follower.velocity_ned_mps(), 0.0, ms))
                    next_send_s = link.time_s + resend_s
                link.poll()
            self.say("pair failsafe", f"drone {leader} down: landing drone {other} beside it")
            link.command((other,), mavlink.MAV_CMD_DO_SET_MODE, *mode_params(Mode.LAND))
            link.wait_until(self.both_down, LAND_TIMEOUT_S, "both disarmed")
        except MissionError as exc:
            self.say("pair failsafe", f"pair failsafe: could not finish the landing ({exc})")
            return
        self.say("pair failsafe", "pair failsafe: both landed and disarmed")

    def _mode_both(self, mode: Mode) -> None:
        """Both drones into ``mode`` at once: acknowledged by each that is heard, and sent
        anyway to a drone 2 unheard. A refusal or silence is reported, and the abort goes on."""
        link, slave = self.link, self.link.slave_sysid
        heard = tuple(s for s in self.both if s not in link.stale())
        if slave not in heard:
            link.send(slave, set_mode(slave, mode))
        try:
            link.command(heard, mavlink.MAV_CMD_DO_SET_MODE, *mode_params(mode))
        except MissionError as exc:
            self.say("abort", f"abort: {exc}")

    def both_down(self) -> bool:
        """The own drone disarmed, and drone 2 disarmed or unheard; drone 2 unheard is told
        to land again every second meanwhile, in case the link works its way."""
        link, slave = self.link, self.link.slave_sysid
        if slave in link.stale() and link.time_s >= self._next_land_s:
            link.send(slave, set_mode(slave, Mode.LAND))
            self._next_land_s = link.time_s + 1.0
        own_down = not link.armed.get(link.master_sysid, True)
        return own_down and (slave in link.stale() or not link.armed.get(slave, True))
