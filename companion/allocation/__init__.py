"""Allocation: virtual controls → rotor thrusts (and tilts) → motor commands; motor gains."""

from companion.allocation.mixer import Mixer, MixOutput, desaturate
from companion.allocation.motor_gain import MotorGainConfig, MotorGainEstimator
from companion.allocation.trirotor import TriRotorAllocation, TriRotorOutput

__all__ = ["Mixer", "MixOutput", "desaturate", "MotorGainConfig", "MotorGainEstimator",
           "TriRotorAllocation", "TriRotorOutput"]
