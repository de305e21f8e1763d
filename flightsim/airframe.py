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
from dataclasses import dataclass
from pathlib import Path

import jsbsim

from flightsim.copter_params import CopterParams
from flightsim.errors import ModelError
from flightsim.geo import EARTH_RADIUS_M, GeoOrigin

FT_M = 0.3048
LBF_N = 4.4482216152605
G_MPS2 = 9.80665
RATE_MIXER_XML = Path(__file__).resolve().parent / "aircraft" / "rate_mixer.xml"
WRAPPER_NAME = "carry_quad"

# Files of the packaged model the wrapper includes; its FlightControl.xml is replaced by
# rate_mixer.xml, and its sensor systems (absent from the package) are not needed.
_MODEL_PARTS = (
    ("metrics", "Metrics.xml"),
    ("mass_balance", "Mass.xml"),
    ("ground_reactions", "Gear.xml"),
    ("propulsion", "Propulsion.xml"),
)


@dataclass
class AirframeState:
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
    """A JSBSim F450 standing on the ground at ``origin``, facing ``heading_rad``.

    Positions are local NED from ``origin``.
    """

    def __init__(
        self,
        model: str,
        origin: GeoOrigin,
        heading_rad: float,
        dt_s: float,
        attach_below_cg_m: float,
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
        fdm.set_dt(dt_s)
        fdm["ic/lat-geod-deg"] = origin.lat_deg
        fdm["ic/long-gc-deg"] = origin.lon_deg
        fdm["ic/terrain-elevation-ft"] = origin.alt_m / FT_M
        fdm["ic/h-agl-ft"] = 0.16 / FT_M
        fdm["ic/psi-true-deg"] = math.degrees(heading_rad)
        with _native_output_captured():
            if not fdm.run_ic():
                raise ModelError(f"JSBSim could not initialise model {model!r}")
        self._attach_z_m = attach_below_cg_m

    def set_gains(self, params: CopterParams) -> None:
        """Copy the ATC_RAT_* gains into the JSBSim rate loop."""
        fdm = self.fdm
        for axis, name in (("rll", "RLL"), ("pit", "PIT"), ("yaw", "YAW")):
            for term in ("p", "i", "d"):
                fdm[f"ap/rat-{axis}-{term}"] = params.get(f"ATC_RAT_{name}_{term.upper()}")

    def command(
        self,
        armed: bool,
        throttle: float,
        rate_targets_frd_rps: tuple[float, float, float],
        reset_integrators: bool,
    ) -> None:
        fdm = self.fdm
        fdm["ap/armed"] = 1.0 if armed else 0.0
        fdm["ap/throttle"] = throttle
        fdm["ap/rate-i-reset"] = 1.0 if reset_integrators else 0.0
        fdm["ap/roll-rate-target-rps"] = rate_targets_frd_rps[0]
        fdm["ap/pitch-rate-target-rps"] = rate_targets_frd_rps[1]
        fdm["ap/yaw-rate-target-rps"] = rate_targets_frd_rps[2]

    def apply_force_ned(self, force_ned_n: tuple[float, float, float]) -> None:
        """The tether force at the attach point, in the local NED frame, newtons."""
        fn, fe, fd = force_ned_n
        mag = math.sqrt(fn * fn + fe * fe + fd * fd)
        fdm = self.fdm
        fdm["external_reactions/tether/magnitude"] = mag / LBF_N
        if mag > 0.0:
            fdm["external_reactions/tether/x"] = fn / mag
            fdm["external_reactions/tether/y"] = fe / mag
            fdm["external_reactions/tether/z"] = fd / mag

    def step(self) -> None:
        self.fdm.run()

    def position_ned_m(self) -> tuple[float, float, float]:
        fdm = self.fdm
        return (
            (fdm["position/lat-geod-rad"] - self._lat0_rad) * EARTH_RADIUS_M,
            (fdm["position/long-gc-rad"] - self._lon0_rad) * self._east_m_per_rad,
            self._alt0_m - fdm["position/h-sl-meters"],
        )

    def attach_point_ned_m(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """Attach point position and velocity, NED (the body's rotation is included)."""
        fdm = self.fdm
        pn, pe, pd = self.position_ned_m()
        phi = fdm["attitude/phi-rad"]
        theta = fdm["attitude/theta-rad"]
        psi = fdm["attitude/psi-rad"]
        z = self._attach_z_m
        # Third column of the body-to-NED rotation, times the offset along body z.
        cphi, sphi = math.cos(phi), math.sin(phi)
        cth, sth = math.cos(theta), math.sin(theta)
        cpsi, spsi = math.cos(psi), math.sin(psi)
        on = z * (cphi * sth * cpsi + sphi * spsi)
        oe = z * (cphi * sth * spsi - sphi * cpsi)
        od = z * (cphi * cth)
        vn = fdm["velocities/v-north-fps"] * FT_M
        ve = fdm["velocities/v-east-fps"] * FT_M
        vd = fdm["velocities/v-down-fps"] * FT_M
        return (pn + on, pe + oe, pd + od), (vn, ve, vd)

    def state(self) -> AirframeState:
        fdm = self.fdm
        return AirframeState(
            pos_ned_m=self.position_ned_m(),
            vel_ned_mps=(
                fdm["velocities/v-north-fps"] * FT_M,
                fdm["velocities/v-east-fps"] * FT_M,
                fdm["velocities/v-down-fps"] * FT_M,
            ),
            roll_rad=fdm["attitude/phi-rad"],
            pitch_rad=fdm["attitude/theta-rad"],
            yaw_rad=fdm["attitude/psi-rad"],
            rates_frd_rps=(
                fdm["velocities/p-rad_sec"],
                fdm["velocities/q-rad_sec"],
                fdm["velocities/r-rad_sec"],
            ),
            specific_force_frd_mps2=(
                fdm["accelerations/Nx"] * G_MPS2,
                fdm["accelerations/Ny"] * G_MPS2,
                -fdm["accelerations/Nz"] * G_MPS2,
            ),
        )
