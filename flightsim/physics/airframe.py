"""One JSBSim F450 with a tether hook and the ArduCopter-style rate loop.

The F450 is the quad shipped in the ``jsbsim`` package. Its files are used in place: a small
wrapper model, written to a private temporary folder, includes them by absolute path and adds
an external force (the tether) and ``aircraft/rate_mixer.xml``.
"""

from __future__ import annotations

import atexit
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import jsbsim

from flightsim.config.copter_params import CopterParams
from flightsim.physics.payload import TetherEnd
from mav_common.errors import UserError
from mav_common.geo import EARTH_RADIUS_M, GeoOrigin

FT_M = 0.3048
LBF_N = 4.4482216152605
G_MPS2 = 9.80665
RATE_MIXER_XML = Path(__file__).resolve().parents[1] / "aircraft" / "rate_mixer.xml"
GROUND_REACTIONS_XML = Path(__file__).resolve().parents[1] / "aircraft" / "ground_reactions.xml"
WRAPPER_NAME = "carry_quad"
TURBULENCE_NONE = 0  # atmosphere/turb-type: JSBSim's own turbulence off (world/turbulence.py)

# Files of the packaged model the wrapper includes; its FlightControl.xml is replaced by
# rate_mixer.xml, its Gear.xml by ground_reactions.xml, and its sensor systems (absent from
# the package) are not needed.
_MODEL_PARTS = (
    ("metrics", "Metrics.xml"),
    ("mass_balance", "Mass.xml"),
    ("propulsion", "Propulsion.xml"),
)


_READ = (
    "position/lat-geod-rad",
    "position/long-gc-rad",
    "position/h-sl-meters",
    "velocities/v-north-fps",
    "velocities/v-east-fps",
    "velocities/v-down-fps",
    "attitude/phi-rad",
    "attitude/theta-rad",
    "attitude/psi-rad",
    "velocities/p-rad_sec",
    "velocities/q-rad_sec",
    "velocities/r-rad_sec",
    "accelerations/Nx",
    "accelerations/Ny",
    "accelerations/Nz",
    "atmosphere/total-wind-north-fps",
    "atmosphere/total-wind-east-fps",
    "atmosphere/total-wind-down-fps",
)
_WRITE = (
    "ap/armed",
    "ap/throttle",
    "ap/rate-i-reset",
    "ap/roll-rate-target-rps",
    "ap/pitch-rate-target-rps",
    "ap/yaw-rate-target-rps",
    "external_reactions/tether/magnitude",
    "external_reactions/tether/x",
    "external_reactions/tether/y",
    "external_reactions/tether/z",
    "atmosphere/gust-north-fps",
    "atmosphere/gust-east-fps",
    "atmosphere/gust-down-fps",
)


class ModelError(UserError):
    """The JSBSim model could not be found or loaded."""


EXTERNAL_ARMED_OUTPUT = 0.05  # an outside autopilot's motor output this high: it is armed


class AirframeState(NamedTuple):
    """Truth of one airframe, local NED from the world origin."""

    pos_ned_m: tuple[float, float, float]
    vel_ned_mps: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_frd_rps: tuple[float, float, float]
    specific_force_frd_mps2: tuple[float, float, float]


@contextmanager
def _native_output_captured() -> Iterator[list[str]]:
    """Redirect the C++ library's stdout and stderr; yields a list that receives the text."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    captured: list[str] = []
    with tempfile.TemporaryFile(mode="w+b") as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield captured
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            sink.seek(0)
            captured.append(sink.read().decode(errors="replace"))


_wrapper_dirs: dict[tuple[str, float], Path] = {}


def _wrapper_aircraft_dir(model: str, attach_below_cg_m: float) -> Path:
    """Write (once per process) the wrapper model around the packaged ``model``."""
    key = (model, attach_below_cg_m)
    if key in _wrapper_dirs:
        return _wrapper_dirs[key]
    model_dir = Path(jsbsim.get_default_root_dir()) / "aircraft" / model
    for _, part in _MODEL_PARTS:
        if not (model_dir / part).is_file():
            raise ModelError(
                f"JSBSim model {model!r} cannot be used: {model_dir / part} does not exist"
            )
    root = Path(tempfile.mkdtemp(prefix="flightsim-aircraft-"))
    atexit.register(shutil.rmtree, root, True)
    parts = "\n".join(f'  <{tag} file="{model_dir / part}"/>' for tag, part in _MODEL_PARTS)
    (root / WRAPPER_NAME).mkdir()
    (root / WRAPPER_NAME / f"{WRAPPER_NAME}.xml").write_text(
        f"""<?xml version="1.0"?>
<fdm_config name="{WRAPPER_NAME}" version="2.0" release="ALPHA">
  <fileheader/>
{parts}
  <ground_reactions file="{GROUND_REACTIONS_XML}"/>
  <system file="{RATE_MIXER_XML}"/>
  <system file="{model_dir / "Effectors.xml"}"/>
  <aerodynamics file="{model_dir / "Aero.xml"}"/>
  <external_reactions>
    <force name="tether" frame="LOCAL" unit="LBS">
      <location unit="M"><x>0</x><y>0</y><z>{-attach_below_cg_m}</z></location>
      <direction><x>0</x><y>0</y><z>1</z></direction>
    </force>
  </external_reactions>
</fdm_config>
"""
    )
    _wrapper_dirs[key] = root
    return root


class Airframe:
    """A JSBSim F450 above ``origin`` by ``start_height_m`` (its centre of gravity; on the
    ground, the gear height), facing ``heading_rad``.

    Positions are local NED from ``origin``.
    """

    def __init__(
        self,
        model: str,
        origin: GeoOrigin,
        heading_rad: float,
        dt_s: float,
        attach_below_cg_m: float,
        start_height_m: float,
    ) -> None:
        aircraft_dir = _wrapper_aircraft_dir(model, attach_below_cg_m)
        root = jsbsim.get_default_root_dir()
        self._lat0_rad = math.radians(origin.lat_deg)
        self._lon0_rad = math.radians(origin.lon_deg)
        self._east_m_per_rad = EARTH_RADIUS_M * math.cos(self._lat0_rad)
        self._alt0_m = origin.alt_m
        with _native_output_captured() as output:
            jsbsim.FGJSBBase().debug_lvl = 0
            fdm = jsbsim.FGFDMExec(root_dir=root)
            fdm.set_debug_level(0)
            fdm.set_aircraft_path(str(aircraft_dir))
            fdm.set_engine_path(os.path.join(root, "engine"))
            fdm.set_systems_path(os.path.join(root, "systems"))
            try:
                loaded = fdm.load_model(WRAPPER_NAME)
            except Exception as exc:  # JSBSim raises its own base exception types
                loaded = False
                output.append(str(exc))
        if not loaded:
            detail = " ".join("".join(output).split())[:400]
            raise ModelError(f"JSBSim could not load model {model!r}: {detail or 'no detail'}")
        self.fdm = fdm
        self.driven = False  # an autopilot outside spins its motors (drive_motors)
        fdm.set_dt(dt_s)
        fdm["ic/lat-geod-deg"] = origin.lat_deg
        fdm["ic/long-gc-deg"] = origin.lon_deg
        fdm["ic/terrain-elevation-ft"] = origin.alt_m / FT_M
        fdm["ic/h-agl-ft"] = start_height_m / FT_M
        fdm["ic/psi-true-deg"] = math.degrees(heading_rad)
        with _native_output_captured():
            if not fdm.run_ic():
                raise ModelError(f"JSBSim could not initialise model {model!r}")
        self._attach_z_m = attach_below_cg_m
        # Bound property accessors: a node call costs a fraction of fdm[name].
        get = {name: self._node(name).get_double_value for name in _READ}
        put = {name: self._node(name).set_double_value for name in _WRITE}
        self._lat, self._lon, self._alt = (
            get["position/lat-geod-rad"],
            get["position/long-gc-rad"],
            get["position/h-sl-meters"],
        )
        self._vn, self._ve, self._vd = (
            get["velocities/v-north-fps"],
            get["velocities/v-east-fps"],
            get["velocities/v-down-fps"],
        )
        self._phi, self._theta, self._psi = (
            get["attitude/phi-rad"],
            get["attitude/theta-rad"],
            get["attitude/psi-rad"],
        )
        self._p, self._q, self._r = (
            get["velocities/p-rad_sec"],
            get["velocities/q-rad_sec"],
            get["velocities/r-rad_sec"],
        )
        self._nx, self._ny, self._nz = (
            get["accelerations/Nx"],
            get["accelerations/Ny"],
            get["accelerations/Nz"],
        )
        self._wn, self._we, self._wd = (
            get["atmosphere/total-wind-north-fps"],
            get["atmosphere/total-wind-east-fps"],
            get["atmosphere/total-wind-down-fps"],
        )
        self._set_gust = (
            put["atmosphere/gust-north-fps"],
            put["atmosphere/gust-east-fps"],
            put["atmosphere/gust-down-fps"],
        )
        self._set_armed = put["ap/armed"]
        self._set_throttle = put["ap/throttle"]
        self._set_reset = put["ap/rate-i-reset"]
        self._set_rates = (
            put["ap/roll-rate-target-rps"],
            put["ap/pitch-rate-target-rps"],
            put["ap/yaw-rate-target-rps"],
        )
        self._set_force = (
            put["external_reactions/tether/magnitude"],
            put["external_reactions/tether/x"],
            put["external_reactions/tether/y"],
            put["external_reactions/tether/z"],
        )

    def set_wind(self, velocity_ne_mps: tuple[float, float]) -> None:
        """JSBSim's steady wind; its own turbulence stays off (the gusts: ``set_gust``)."""
        fdm = self.fdm
        fdm["atmosphere/wind-north-fps"] = velocity_ne_mps[0] / FT_M
        fdm["atmosphere/wind-east-fps"] = velocity_ne_mps[1] / FT_M
        fdm["atmosphere/turb-type"] = TURBULENCE_NONE

    def set_gust(self, gn_mps: float, ge_mps: float, gd_mps: float) -> None:
        """The gust on top of the steady wind, NED, until the next call."""
        set_n, set_e, set_d = self._set_gust
        set_n(gn_mps / FT_M)
        set_e(ge_mps / FT_M)
        set_d(gd_mps / FT_M)

    def set_motor_multipliers(self, multipliers: list[float]) -> None:
        """Scale each ESC's command (motor 1 first, ArduCopter's quad-X order)."""
        for motor, multiplier in enumerate(multipliers, start=1):
            self.fdm[f"sim/motor-{motor}-mul"] = multiplier

    def drive_motors(self, outputs: tuple[float, ...]) -> None:
        """Each ESC's command from an autopilot outside (0..1, motor 1 first, ArduCopter's
        quad-X order), beside this one's own (then disarmed: 0)."""
        for motor, output in enumerate(outputs, start=1):
            self.fdm[f"ap/ext-motor-{motor}"] = output
        # Armed, its motors at MOT_SPIN_ARM (0.1) at least; disarmed, at MOT_PWM_MIN (0).
        self.driven = any(output >= EXTERNAL_ARMED_OUTPUT for output in outputs)

    def air_velocity_ned_mps(self) -> tuple[float, float, float]:
        """The air's velocity where the drone is, steady wind and turbulence together."""
        return self._wn() * FT_M, self._we() * FT_M, self._wd() * FT_M

    def _node(self, name: str) -> jsbsim.FGPropertyNode:
        node = self.fdm.get_property_manager().get_node(name)
        if node is None:
            raise ModelError(f"the JSBSim model has no property {name!r}")
        return node

    def set_gains(self, params: CopterParams) -> None:
        """Copy the ATC_RAT_* gains into the JSBSim rate loop."""
        fdm = self.fdm
        for axis, name in (("rll", "RLL"), ("pit", "PIT"), ("yaw", "YAW")):
            for term in ("p", "i", "d"):
                fdm[f"ap/rat-{axis}-{term}"] = getattr(params, f"ATC_RAT_{name}_{term.upper()}")

    def command(
        self,
        armed: bool,
        throttle: float,
        rate_targets_frd_rps: tuple[float, float, float],
        reset_integrators: bool,
    ) -> None:
        self._set_armed(1.0 if armed else 0.0)
        self._set_throttle(throttle)
        self._set_reset(1.0 if reset_integrators else 0.0)
        set_p, set_q, set_r = self._set_rates
        set_p(rate_targets_frd_rps[0])
        set_q(rate_targets_frd_rps[1])
        set_r(rate_targets_frd_rps[2])

    def apply_force_ned(self, fn: float, fe: float, fd: float) -> None:
        """The tether force at the attach point, in the local NED frame, newtons."""
        mag = math.sqrt(fn * fn + fe * fe + fd * fd)
        set_mag, set_x, set_y, set_z = self._set_force
        set_mag(mag / LBF_N)
        if mag > 0.0:
            set_x(fn / mag)
            set_y(fe / mag)
            set_z(fd / mag)

    def position_ned_m(self) -> tuple[float, float, float]:
        return (
            (self._lat() - self._lat0_rad) * EARTH_RADIUS_M,
            (self._lon() - self._lon0_rad) * self._east_m_per_rad,
            self._alt0_m - self._alt(),
        )

    def attach_point(
        self, offset_ned_m: tuple[float, float, float], state: AirframeState | None = None
    ) -> TetherEnd:
        """The attach point's position (local NED plus ``offset_ned_m``; the body's rotation
        included) and velocity (the centre of gravity's), flat. ``state``: this airframe's
        ``state()`` if it was read since the last step, so that nothing is read twice."""
        if state is None:
            pn, pe, pd = self.position_ned_m()
            phi, theta, psi = self._phi(), self._theta(), self._psi()
            vn, ve, vd = self._vn() * FT_M, self._ve() * FT_M, self._vd() * FT_M
        else:
            (pn, pe, pd), (vn, ve, vd) = state.pos_ned_m, state.vel_ned_mps
            phi, theta, psi = state.roll_rad, state.pitch_rad, state.yaw_rad
        z = self._attach_z_m
        # Third column of the body-to-NED rotation, times the offset along body z.
        cphi, sphi = math.cos(phi), math.sin(phi)
        cth, sth = math.cos(theta), math.sin(theta)
        cpsi, spsi = math.cos(psi), math.sin(psi)
        return (
            pn + z * (cphi * sth * cpsi + sphi * spsi) + offset_ned_m[0],
            pe + z * (cphi * sth * spsi - sphi * cpsi) + offset_ned_m[1],
            pd + z * (cphi * cth) + offset_ned_m[2],
            vn,
            ve,
            vd,
        )

    def state(self) -> AirframeState:
        g = G_MPS2
        # tuple.__new__ builds the NamedTuple without its Python-level __new__: the physics
        # step builds several of these at every autopilot loop.
        return tuple.__new__(
            AirframeState,
            (
                self.position_ned_m(),
                (self._vn() * FT_M, self._ve() * FT_M, self._vd() * FT_M),
                self._phi(),
                self._theta(),
                self._psi(),
                (self._p(), self._q(), self._r()),
                (self._nx() * g, self._ny() * g, -self._nz() * g),
            ),
        )
