"""Analysis of one movie's kinematics: wingbeats, aerodynamic torque, timing, controller fit.

Works on a ``kinematics.csv`` table (docs/conventions.md) from hullrec or any other tracker, and
on the simulator's ``truth.csv``.
"""

from .control import ControllerFit, fit_controller
from .summary import analyze_file, analyze_table
from .timing import Timing, perturbation_timing
from .torque import quasi_steady_torque
from .wingbeats import Wingbeats, find_wingbeats

__all__ = [
    "ControllerFit",
    "Timing",
    "Wingbeats",
    "analyze_file",
    "analyze_table",
    "find_wingbeats",
    "fit_controller",
    "perturbation_timing",
    "quasi_steady_torque",
]
