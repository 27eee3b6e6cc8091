"""The vehicles the bundled SITL can fly (``sitl-vehicle --controller``): an airframe, the position
control that flies it, and what of both the autopilot's parameters set.

* ``ideal``: the Iris (``airframe.IRIS``) under the cascade of ``controller.py`` with its
  own gains and the airframe's drag model fed forward: it tracks a setpoint within centimetres, as no
  real autopilot does (for coordination-only studies).  Either personality.
* ``arducopter``: ArduCopter's GUIDED position control (``guided_psc.py``, PSC_* / WPNAV_* / ANGLE_MAX)
  on the drag of ArduPilot's own SITL quadrotor (``airframe.ARDUCOPTER_SITL_QUAD``); the ArduCopter
  personality, and its default.  Fitted against ArduCopter SITL (``bench/guided_response.py``).
* ``px4``: PX4's multicopter position control (``px4_mpc.py``: the offboard setpoint held as it came,
  MPC_XY_P / MPC_Z_P, the MPC_XY_VEL_P/I/D_ACC velocity PID with D on the measured acceleration, PX4's
  decoupled tilt MPC_ACC_DECOUPLE, MPC_TILTMAX_AIR, tracking anti-windup; no drag model) flying the state
  of PX4 SIH's estimator (``px4_estimator.py``: a position leading the airframe by EKF2_GPS_DELAY times
  its speed, a wandering heading error), on PX4 SIH's quadrotor (``airframe.PX4_SIH_QUAD``: 1 kg,
  1 N/(m/s) of linear drag), whose SIH_MASS and SIH_KDV the vehicle reports as PX4 SIH does (so an agent
  feeds that drag forward as it does on PX4 SIH); the PX4 personality, and its default.  Measured
  against PX4 SIH (``bench/fidelity.py --pairs px4 [--drag-ff]``): far closer to it than ``ideal`` on
  every figure, within 25 % of it on the line with nothing fed forward; with the drag fed forward its
  cruise error is a third of PX4 SIH's (whose estimator also biases its vertical velocity at a lean, not
  modelled) and it stops sooner after the offboard stream ends (PX4 SIH coasts, no horizontal control,
  where the PX4 personality holds).

:func:`build_vehicle` makes the vehicle core from a model and a parameter table, :func:`apply_params`
applies a PARAM_SET to a running one; the process (``sitl_vehicle.process.cli``) and the in-process fleet
both build their vehicles here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from sitl_vehicle.autopilot.params import Param, ParamTable, psc_params, px4_mc_params, sih_params
from sitl_vehicle.dynamics.airframe import (
    ARDUCOPTER_SITL_QUAD,
    IRIS,
    PX4_SIH_QUAD,
    STANDARD_GRAVITY,
    Airframe,
)
from sitl_vehicle.dynamics.controller import ControllerLimits
from sitl_vehicle.dynamics.vehicle import Vehicle
from sitl_vehicle.dynamics.wind import WindModel


@dataclass(frozen=True)
class FlightModel:
    """One entry of the module docstring: its name, airframe, the personality it needs (None: either),
    and whether it flies ArduCopter's GUIDED control (``psc``) or PX4's position control (``px4``)."""

    name: str
    airframe: Airframe
    personality: str | None = None
    psc: bool = False
    px4: bool = False

    def extra_params(self) -> dict[str, Param]:
        """The parameters the vehicle answers besides its personality's (PX4 SIH's airframe figures)."""
        return sih_params(self.airframe) if self.px4 else {}


MODELS: dict[str, FlightModel] = {
    "ideal": FlightModel("ideal", IRIS),
    "arducopter": FlightModel("arducopter", ARDUCOPTER_SITL_QUAD, "ardupilot", psc=True),
    "px4": FlightModel("px4", PX4_SIH_QUAD, "px4", px4=True),
}


#: Each personality's model when none is named: the faithful one where it is fitted (module doc).
DEFAULT_MODELS = {"ardupilot": "arducopter", "px4": "px4"}


def flight_model(name: str | None, personality: str) -> FlightModel:
    """The model ``name`` (None: the personality's default, ``DEFAULT_MODELS``) for a vehicle of
    ``personality``; a ValueError naming the mismatch otherwise."""
    if name is None:
        name = DEFAULT_MODELS.get(personality, "ideal")
    model = MODELS.get(name)
    if model is None:
        raise ValueError(f"position control {name!r}: expected one of {', '.join(MODELS)}")
    if model.personality is not None and model.personality != personality:
        raise ValueError(
            f"position control {name} needs the {model.personality} personality, not {personality}"
        )
    return model


def default_vehicle(
    name: str, wind: WindModel | None = None, rate_hz: float = 400.0, sysid: int = 1
) -> Vehicle:
    """The vehicle core of model ``name`` with its personality's default parameters (the personality the
    model needs; ardupilot for ``ideal``): what a bench flies."""
    model = MODELS[name]
    personality = model.personality or "ardupilot"
    return build_vehicle(model, param_table(model, personality, sysid), wind, rate_hz)


def param_table(model: FlightModel, personality: str, sysid: int, speedup: float = 1.0) -> ParamTable:
    """The vehicle's parameter table: its personality's (for a simulation at ``speedup``), plus what the
    model adds."""
    return ParamTable(personality, sysid, model.extra_params(), speedup)


def controller_limits(params: ParamTable, base: ControllerLimits | None = None) -> ControllerLimits:
    """The controller's tilt and speed limits from the parameters that set them on the real autopilot
    (PX4 bounds its velocity controller's horizontal output by the tilt limit alone, g tan
    MPC_TILTMAX_AIR: MPC_ACC_HOR shapes its own trajectories, not an offboard setpoint's)."""
    base = base or ControllerLimits()
    if params.px4:
        tilt = math.radians(params.get("MPC_TILTMAX_AIR"))
        return dataclasses.replace(
            base,
            max_tilt=tilt,
            max_accel_xy=STANDARD_GRAVITY * math.tan(tilt),
            max_speed_xy=params.get("MPC_XY_VEL_MAX"),
            max_speed_up=params.get("MPC_Z_VEL_MAX_UP"),
            max_speed_down=params.get("MPC_Z_VEL_MAX_DN"),
        )
    return dataclasses.replace(base, max_tilt=math.radians(params.get("ANGLE_MAX") / 100.0))


def build_vehicle(
    model: FlightModel, params: ParamTable, wind: WindModel | None = None, rate_hz: float = 400.0
) -> Vehicle:
    """The vehicle core of ``model`` with the parameters' limits and gains, stepped at ``rate_hz``."""
    return Vehicle(
        model.airframe,
        wind=wind,
        rate_hz=rate_hz,
        limits=controller_limits(params),
        psc=psc_params(params) if model.psc else None,
        px4=px4_mc_params(params) if model.px4 else None,
    )


def apply_params(vehicle: Vehicle, model: FlightModel, params: ParamTable) -> None:
    """After a PARAM_SET: the controller's limits, and ArduCopter's or PX4's position-control parameters."""
    ctrl = vehicle.controller
    ctrl.limits = controller_limits(params, ctrl.limits)
    if model.psc and ctrl.psc is not None:
        ctrl.psc.params = psc_params(params)
    if model.px4 and ctrl.px4 is not None:
        ctrl.px4.params = px4_mc_params(params)
