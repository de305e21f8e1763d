"""What the master watches in flight, every poll: its links (drone 2's outage ridden out), both
estimates, the pair's geometry, the object, and each drone's own faults (pair_failsafe.py)."""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mav_common.protocol import Mode, mode_params
from mav_master.config import MasterConfig
from mav_master.estimation.estimator import MAX_IMU_GAP_S
from mav_master.link.pair_link import MissionError, PairLink
from mav_master.mission.mission_record import LOAD_NAMES, named_value
from mav_master.mission.outcome import Outcome
from mav_master.mission.pair_failsafe import ControlWatch, PairFaultError


class DropError(MissionError):
    """The object no longer hangs between the two drones."""


class PositionFaultError(MissionError):
    """The master no longer knows where a drone is: its estimate is lost, or the two are
    further apart than the tethers let the drones be."""


def outcome_of(error: MissionError) -> Outcome:
    """The outcome of a flight that ``error`` ended."""
    if isinstance(error, DropError):
        return Outcome.DROPPED
    if isinstance(error, PositionFaultError):
        return Outcome.POSITION_FAULT
    if isinstance(error, PairFaultError):
        return Outcome.PAIR_FAULT
    return Outcome.ABORTED


class FlightWatch:
    """Raises MissionError (DropError, PositionFaultError, PairFaultError) when the flight
    cannot go on; ``hold()`` sends the pair's hold while drone 2 is unheard; ``gps_events``
    collects what the geometry found, for the flight log."""

    def __init__(
        self,
        config: MasterConfig,
        link: PairLink,
        say: Callable[[str, str], None],
        hold: Callable[[], None],
        gps_events: list[dict[str, object]],
    ) -> None:
        self.config = config
        self.link = link
        self.say = say
        self.hold = hold
        self.gps_events = gps_events
        self.both = (link.master_sysid, link.slave_sysid)
        self._control = ControlWatch(link, config.pair_failsafe)
        self._gps_events_seen = 0
        self._next_load_report_s = 0.0

    def check(self) -> None:
        """The own autopilot unheard ends the mission; drone 2 unheard (the radio link) is
        ridden out; drone 2 heard holding in BRAKE (its relay's failsafe, after frames lost
        in a row) is put back in GUIDED; an estimate lost ends the mission."""
        link = self.link
        self._require_own_link()
        if link.stale():
            self._ride_out_radio_outage()
        elif link.modes.get(link.slave_sysid) == Mode.BRAKE:
            self.say("radio back", f"drone {link.slave_sysid} holding in BRAKE: GUIDED again")
            link.command(
                (link.slave_sysid,), mavlink.MAV_CMD_DO_SET_MODE, *mode_params(Mode.GUIDED)
            )
            link.modes.pop(link.slave_sysid)  # until its next heartbeat says
        self._require_estimates()
        self._watch_geometry()
        self.watch_object(landing=False)
        fault = self._control.check()
        if fault is not None:
            raise fault

    def _watch_geometry(self) -> None:
        """Each GPS glitch the pair's geometry finds, and each fix that fits again, said; the
        estimates further apart than the tethers let the drones be: MissionError."""
        geometry, cfg = self.link.pair.geometry, self.config.pair_geometry
        for event in geometry.events[self._gps_events_seen :]:
            other = next(s for s in self.both if s != event.sysid)
            if event.glitch:
                text = (
                    f"drone {event.sysid}'s GPS glitch at t = {event.t_s:.1f} s: its fix is "
                    f"{event.off_m:.1f} m from where its IMU puts it ({cfg.glitch_fixes} fixes "
                    f"rejected, drone {other}'s fitting): flying on, its fixes less the glitch"
                )
            else:
                text = f"drone {event.sysid}'s GPS fits again at t = {event.t_s:.1f} s"
            self.say("gps glitch" if event.glitch else "gps back", text)
            self.gps_events.append(
                {
                    "drone": event.sysid,
                    "glitch": event.glitch,
                    "t_s": event.t_s,
                    "off_m": event.off_m,
                }
            )
        self._gps_events_seen = len(geometry.events)
        apart_m = geometry.separation_m()
        if apart_m > cfg.max_separation_m:
            raise PositionFaultError(
                f"the drones' estimates are {apart_m:.1f} m apart, beyond the "
                f"{cfg.max_separation_m:g} m the tethers allow (pair_geometry.max_separation_m): "
                "a position fault on a drone the geometry cannot name"
            )

    def watch_object(self, landing: bool) -> None:
        """The object as the drones' shares tell it, said as it changes, each share into the
        own tlog at ``load.report_hz``; a drop in flight: DropError."""
        link = self.link
        if link.time_s >= self._next_load_report_s:
            self._next_load_report_s = link.time_s + 1.0 / self.config.load.report_hz
            ms = round(link.time_s * 1000)
            for sysid, name in zip(self.both, LOAD_NAMES, strict=True):
                value = link.pair.loads[sysid].load_n
                link.send(link.master_sysid, named_value(ms, name, value))
        changed = link.pair.object.update(link.time_s, landing, link.heights_m)
        if changed is None:
            return
        self.say(
            "object", f"the object {changed} at t = {link.time_s:.1f} s ({link.pair.object.why})"
        )
        if changed == "dropped":
            raise DropError(
                f"the object dropped at t = {link.time_s:.1f} s ({link.pair.object.why})"
            )

    def _require_estimates(self) -> None:
        """Each drone's estimate must be fed by its IMU (none for MAX_IMU_GAP_S of the drone's
        own clock: lost) and within ``lost_pos_sigma_m`` (coasting without GPS grows it)."""
        link, limit_m = self.link, self.config.mission.lost_pos_sigma_m
        for sysid in self.both:
            estimator = link.pair.estimators[sysid]
            last_imu_s = estimator.last_imu_s
            if last_imu_s is None or link.clocks_s[sysid] - last_imu_s > MAX_IMU_GAP_S:
                raise PositionFaultError(
                    f"the estimate of drone {sysid} is lost: no {estimator.imu_type} since "
                    f"t = {last_imu_s or 0.0:.1f} s of its clock"
                )
            if estimator.pos_sigma_m > limit_m:
                raise PositionFaultError(
                    f"the estimate of drone {sysid} is lost: its position's 1-sigma is "
                    f"{estimator.pos_sigma_m:.1f} m, over mission.lost_pos_sigma_m ({limit_m:g} m)"
                )

    def _require_own_link(self) -> None:
        if self.link.master_sysid in self.link.stale():
            raise MissionError(f"telemetry from drone {self.link.master_sysid} is stale")

    def _ride_out_radio_outage(self) -> None:
        """Hold both (the own drone surely, drone 2 if a setpoint gets through; otherwise its
        relay holds it after FS_TIMEOUT) until drone 2 is heard and estimated again; then put
        it back in GUIDED and carry on. Unheard past ``radio_lost_land_s``: MissionError."""
        link, cfg = self.link, self.config
        slave = link.slave_sysid
        since_s = link.last_seen_s.get(slave, link.time_s)
        give_up_s = cfg.mission.radio_lost_land_s
        self.say("radio lost", f"drone {slave} unheard since t = {since_s:.1f} s: holding both")
        resend_s = 1.0 / cfg.actions.resend_hz
        next_send_s = link.time_s
        while slave in link.stale() or not link.pair.estimators[slave].initialised:
            if link.time_s - since_s > give_up_s:
                raise MissionError(
                    f"radio link to drone {slave} lost: unheard for more than {give_up_s:g} s "
                    f"(an outage from t = {since_s:.1f} s)"
                )
            self._require_own_link()
            if link.time_s >= next_send_s:
                self.hold()
                next_send_s = link.time_s + resend_s
            link.poll()
        # Its relay may have put it in BRAKE meanwhile, and its heartbeat saying so may not be
        # in yet: GUIDED again, whatever it is in (the command is harmless in GUIDED).
        link.command((slave,), mavlink.MAV_CMD_DO_SET_MODE, *mode_params(Mode.GUIDED))
        self.say(
            "radio back",
            f"drone {slave} heard again after {link.time_s - since_s:.1f} s: GUIDED, carrying on",
        )
