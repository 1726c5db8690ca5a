"""Named condition sets: what the plant is run under, apart from the arm's own table.

- `thesis`: chapter IV as stated: 0.01 s sampling, Table 4.1's friction (exact Coulomb,
  stick-slip, fs2 = 0.004 N m, fv2 = 0.006 N m s), no actuator limit (the thesis states none
  in simulation) and the torque command applied as is.
- `realistic`: the same sampling and friction, the 1.41 N m stall-torque limit, and the
  motor of Table 5.2 between the command and the joint (eqs. 5.5-5.6): the command becomes
  the armature voltage that would give it at the present speed, clipped to the 12 V supply,
  so back-EMF takes torque away at speed.

The physics of both is in model.py (`integrate(..., motor=...)`); this module only names the
choices.  `simulate(**conditions.simulate_kwargs())`, the plant node (config/conditions_<name>.yaml,
or `bringup --conditions NAME`) and reproduce_thesis use the same sets.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .model import PROTOTYPE_MOTOR, DCMotor
from .errors import ParameterError

STALL_TORQUE = 1.41   # N m at the gearbox output (Table 5.2 section)
NO_LIMIT = 0.0        # saturate(): a non-positive limit means none


@dataclass(frozen=True)
class Conditions:
    name: str
    control_rate: float = 100.0
    physics_rate: float = 1000.0
    torque_limit: float = NO_LIMIT
    motor: DCMotor | None = None

    def __post_init__(self):
        from .closed_loop import Rates
        Rates(self.control_rate, self.physics_rate)
        if not isinstance(self.torque_limit, (int, float)) or math.isnan(self.torque_limit):
            raise ParameterError(f"torque_limit must be a number, got {self.torque_limit!r}")

    @property
    def motor_in_loop(self) -> bool:
        return self.motor is not None

    def rates(self, control_rate: float | None = None):
        """The set's rates; another control rate keeps the physics rate if it is a multiple,
        else runs one physics step per control period at least."""
        from .closed_loop import Rates
        if control_rate is None:
            return Rates(self.control_rate, self.physics_rate)
        sub = max(1, round(self.physics_rate / control_rate))
        return Rates(control_rate, control_rate * sub)

    def simulate_kwargs(self, control_rate: float | None = None) -> dict:
        return {"rates": self.rates(control_rate), "torque_limit": self.torque_limit, "motor": self.motor}

    def plant_parameters(self) -> dict:
        """The plant node's parameters for this set (what config/conditions_<name>.yaml holds)."""
        return {"control_rate": self.control_rate, "physics_rate": self.physics_rate,
                "torque_limit": self.torque_limit, "motor_in_loop": self.motor_in_loop}


THESIS = Conditions("thesis")
REALISTIC = Conditions("realistic", torque_limit=STALL_TORQUE, motor=PROTOTYPE_MOTOR)
CONDITION_SETS = {c.name: c for c in (THESIS, REALISTIC)}


def condition_set(name: str) -> Conditions:
    try:
        return CONDITION_SETS[name]
    except (KeyError, TypeError):
        raise ParameterError(f"condition set must be one of {sorted(CONDITION_SETS)}, got {name!r}") from None
