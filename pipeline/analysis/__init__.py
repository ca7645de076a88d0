"""Analysis of one movie's kinematics: wingbeats, aerodynamic torque, timing, controller fit,
and the paper's further analyses (docs/analysis.md): which wing angle corrects, the peak
corrective acceleration, the controller model comparison, tethered sinusoidal fits.

Works on a ``kinematics.csv`` table (docs/conventions.md) from hullrec or any other tracker, and
on the simulator's ``truth.csv``.
"""

from .acceleration import PeakAcceleration, peak_pitch_acceleration
from .attribution import Attribution, wing_angle_attribution
from .control import ControllerFit, fit_controller
from .models import ModelComparison, compare_controllers
from .sinusoid import SinusoidFit, fit_sinusoid
from .summary import analyze_file, analyze_table, attribute_table
from .timing import Timing, perturbation_timing
from .torque import quasi_steady_torque
from .wingbeats import Wingbeats, find_wingbeats

__all__ = [
    "Attribution",
    "ControllerFit",
    "ModelComparison",
    "PeakAcceleration",
    "SinusoidFit",
    "Timing",
    "Wingbeats",
    "analyze_file",
    "analyze_table",
    "attribute_table",
    "compare_controllers",
    "find_wingbeats",
    "fit_controller",
    "fit_sinusoid",
    "peak_pitch_acceleration",
    "perturbation_timing",
    "quasi_steady_torque",
    "wing_angle_attribution",
]
