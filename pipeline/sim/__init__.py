"""The simulator: flight dynamics under PI control, a 3D fly model, a backlit renderer, and
complete synthetic movie directories with exact ground truth."""

from .dynamics import (
    CONTROLLERS,
    Controller,
    FlightConfig,
    FlightResult,
    Pulse,
    WingStroke,
    cycle_mean_load,
    mean_pitch_acceleration,
    simulate,
    trim,
)
from .flymodel import FlyModel, FlyState
from .generate import GenerateOptions, generate_movie
from .render import Optics, Renderer
from .scenarios import SCENARIOS, Scenario, flight_states, pulse_for_deflection

__all__ = [
    "CONTROLLERS",
    "SCENARIOS",
    "Controller",
    "FlightConfig",
    "FlightResult",
    "FlyModel",
    "FlyState",
    "GenerateOptions",
    "Optics",
    "Pulse",
    "Renderer",
    "Scenario",
    "WingStroke",
    "cycle_mean_load",
    "flight_states",
    "generate_movie",
    "mean_pitch_acceleration",
    "pulse_for_deflection",
    "simulate",
    "trim",
]
