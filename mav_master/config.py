"""The master's configuration (``params/master.toml``), checked on load."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from mav_common.config import PARAMS_DIR, load_toml, require
from mav_common.errors import UserError

DEFAULT_MASTER = PARAMS_DIR / "master.toml"
FRAMES = ("goal-heading", "goal", "home")  # the frames the state's x, y, z can be measured in


@dataclass(frozen=True)
class LinkConfig:
    sysid: int
    compid: int
    slave_sysid: int
    heartbeat_hz: float


@dataclass(frozen=True)
class ActionConfig:
    forward_speed_mps: float
    turn_deg: float
    period_s: float
    separation_m: float
    resend_hz: float

    def __post_init__(self) -> None:
        require(self.period_s > 0.0, "actions.period_s must be positive")
        require(self.separation_m > 0.0, "actions.separation_m must be positive")
        require(self.resend_hz >= 2.0, "actions.resend_hz must be at least 2 (GUID_TIMEOUT)")


@dataclass(frozen=True)
class MissionConfig:
    goal_n_m: float
    goal_e_m: float
    takeoff_alt_m: float
    takeoff_tolerance_m: float
    takeoff_climb_mps: float
    takeoff_slack_alt_m: float
    takeoff_height_gap_m: float
    takeoff_share_gap_n: float
    goal_radius_m: float
    settle_s: float
    stale_s: float
    radio_lost_land_s: float
    takeoff_radio_lost_s: float
    ready_timeout_s: float
    arm_ready_timeout_s: float
    ready_pos_sigma_m: float
    lost_pos_sigma_m: float
    max_link_lag_s: float
    max_flight_s: float
    max_goal_distance_m: float
    max_goal_alt_m: float

    def __post_init__(self) -> None:
        require(self.goal_radius_m > 0.0, "mission.goal_radius_m must be positive")
        require(
            0.0 < self.takeoff_alt_m <= self.max_goal_alt_m,
            "mission.takeoff_alt_m must be positive and at most max_goal_alt_m",
        )
        require(self.takeoff_tolerance_m > 0.0, "mission.takeoff_tolerance_m must be positive")
        require(0.0 < self.takeoff_climb_mps <= 2.5, "mission.takeoff_climb_mps lies within 0..2.5")
        require(
            0.5 <= self.takeoff_slack_alt_m < self.takeoff_alt_m,
            "mission.takeoff_slack_alt_m lies between 0.5 m and takeoff_alt_m",
        )
        require(self.takeoff_height_gap_m > 0.0, "mission.takeoff_height_gap_m must be positive")
        require(self.takeoff_share_gap_n > 0.0, "mission.takeoff_share_gap_n must be positive")
        require(
            self.lost_pos_sigma_m > self.ready_pos_sigma_m,
            "mission.lost_pos_sigma_m must be above ready_pos_sigma_m",
        )
        require(
            0.0 < self.max_link_lag_s < 2.0 * self.stale_s,
            "mission.max_link_lag_s (a round trip) must be positive and below twice stale_s",
        )

    def goal_ned_m(self, goal: tuple[float, ...] | None = None) -> tuple[float, float, float]:
        """The goal (N, E[, ALT] metres from home; default: this file's) as NED, checked
        against the mission's limits: a goal the pair cannot reach is refused before anything
        starts."""
        n, e, *alt = goal if goal is not None else (self.goal_n_m, self.goal_e_m)
        alt_m = alt[0] if alt else self.takeoff_alt_m
        values = (n, e, alt_m)
        if not all(math.isfinite(v) for v in values):
            raise UserError(f"the goal {values} is not a finite position")
        if math.hypot(n, e) > self.max_goal_distance_m:
            raise UserError(
                f"the goal {n:g} N, {e:g} E is {math.hypot(n, e):.1f} m from home, beyond the "
                f"mission's limit of {self.max_goal_distance_m:g} m (mission.max_goal_distance_m)"
            )
        if not 0.0 < alt_m <= self.max_goal_alt_m:
            raise UserError(
                f"the goal's altitude {alt_m:g} m is not within (0, {self.max_goal_alt_m:g}] m "
                "(mission.max_goal_alt_m)"
            )
        return n, e, -alt_m


@dataclass(frozen=True)
class EstimatorConfig:
    accel_noise_psd_m2ps3: float
    gps_pos_noise_m: float
    gps_alt_noise_m: float
    gps_vel_noise_mps: float
    noise_memory_fixes: float
    gate_sigma: float
    imu_rate_hz: float
    radio_imu_rate_hz: float

    def __post_init__(self) -> None:
        require(self.noise_memory_fixes >= 1.0, "estimator.noise_memory_fixes must be >= 1")


@dataclass(frozen=True)
class StateConfig:
    frame: str

    def __post_init__(self) -> None:
        require(self.frame in FRAMES, f"state.frame is one of {', '.join(FRAMES)}")


@dataclass(frozen=True)
class PairFailsafeConfig:
    """When either drone leaves the master's control, how the other comes down with it
    (mav_master/mission/pair_failsafe.py)."""

    motor_imbalance_pwm: float
    motor_window_s: float
    follow_gain_per_s: float
    follow_max_speed_mps: float
    follow_max_descent_mps: float
    follow_land_height_m: float
    follow_timeout_s: float

    def __post_init__(self) -> None:
        require(self.motor_imbalance_pwm > 0.0, "pair_failsafe.motor_imbalance_pwm must be > 0")
        require(self.motor_window_s > 0.0, "pair_failsafe.motor_window_s must be positive")
        require(self.follow_gain_per_s > 0.0, "pair_failsafe.follow_gain_per_s must be > 0")
        require(self.follow_max_speed_mps > 0.0, "pair_failsafe.follow_max_speed_mps must be > 0")
        require(
            self.follow_max_descent_mps > 0.0, "pair_failsafe.follow_max_descent_mps must be > 0"
        )
        require(self.follow_timeout_s > 0.0, "pair_failsafe.follow_timeout_s must be positive")


@dataclass(frozen=True)
class FormationConfig:
    """How the pair keeps its shape (mav_master/mission/formation.py)."""

    deadband_m: float
    gain_per_s: float
    max_mps: float

    def __post_init__(self) -> None:
        require(self.deadband_m >= 0.0, "formation.deadband_m must not be negative")
        require(self.gain_per_s >= 0.0, "formation.gain_per_s must not be negative")
        require(self.max_mps >= 0.0, "formation.max_mps must not be negative")


@dataclass(frozen=True)
class GeometryConfig:
    """The pair as one body (mav_master/estimation/pair_geometry.py)."""

    max_separation_m: float
    glitch_fixes: int
    glitch_min_m: float
    shape_tolerance_m: float
    witness_fixes: int
    step_fixes: int
    step_sigmas: float

    def __post_init__(self) -> None:
        require(self.max_separation_m > 0.0, "pair_geometry.max_separation_m must be > 0")
        require(self.glitch_fixes >= 1, "pair_geometry.glitch_fixes must be at least 1")
        require(self.glitch_min_m >= 0.0, "pair_geometry.glitch_min_m must not be negative")
        require(self.shape_tolerance_m > 0.0, "pair_geometry.shape_tolerance_m must be > 0")
        require(self.witness_fixes >= 1, "pair_geometry.witness_fixes must be at least 1")
        require(self.step_fixes >= 2, "pair_geometry.step_fixes must be at least 2")
        require(self.step_sigmas > 0.0, "pair_geometry.step_sigmas must be > 0")


@dataclass(frozen=True)
class LoadConfig:
    """Each drone's share of the object, and what it tells
    (mav_master/estimation/load_estimator.py)."""

    drone_mass_kg: float
    thrust_lin_n: float
    thrust_quad_n: float
    pwm_min: float
    pwm_max: float
    measurement_noise_n: float
    median_samples: int
    process_noise_n2ps: float
    lifted_n: float
    dropped_fraction: float
    confirm_s: float
    dropped_confirm_s: float
    lower_m: float
    report_hz: float

    def __post_init__(self) -> None:
        require(self.drone_mass_kg > 0.0, "load.drone_mass_kg must be > 0")
        require(self.pwm_max > self.pwm_min, "load.pwm_max must be above load.pwm_min")
        require(self.measurement_noise_n > 0.0, "load.measurement_noise_n must be > 0")
        require(self.median_samples >= 1, "load.median_samples must be 1 or more")
        require(self.process_noise_n2ps > 0.0, "load.process_noise_n2ps must be > 0")
        require(self.lifted_n > 0.0, "load.lifted_n must be > 0")
        require(0.0 < self.dropped_fraction < 1.0, "load.dropped_fraction is between 0 and 1")
        require(self.confirm_s > 0.0, "load.confirm_s must be positive")
        require(self.dropped_confirm_s > 0.0, "load.dropped_confirm_s must be positive")
        require(self.lower_m > 0.0, "load.lower_m must be positive")
        require(self.report_hz > 0.0, "load.report_hz must be positive")


@dataclass(frozen=True)
class MasterConfig:
    link: LinkConfig
    actions: ActionConfig
    mission: MissionConfig
    estimator: EstimatorConfig
    state: StateConfig
    pair_failsafe: PairFailsafeConfig
    pair_geometry: GeometryConfig
    formation: FormationConfig
    load: LoadConfig

    def __post_init__(self) -> None:
        require(
            self.formation.max_mps < self.actions.forward_speed_mps / 2.0,
            "formation.max_mps must be under half actions.forward_speed_mps",
        )


def load_master(path: Path = DEFAULT_MASTER) -> MasterConfig:
    return load_toml(MasterConfig, Path(path))
