"""Control: one-ring model, initialisation, and every programming method behind one driver.

``program(chip, target, model, method=...)`` is the entry point (``chil.control.program``);
``registry.METHODS`` lists the methods, ``DEFAULT_METHOD`` is what users get.
"""

from .chil import ChilOptimizer, ChilState
from .driver import RunState, drive, safe_on_error
from .fast import FastChil
from .initialise import InitResult, initialise
from .lut import LookupTable, build_lut
from .method import Ask, StartHint
from .model import OneRingModel, build_model
from .monitor import HealthConfig
from .program import checked_target, program
from .registry import DEFAULT_METHOD, METHODS, get_method
from .result import History, ProgramResult, Status
from .stop import StopRule
from .weights import read_weights

__all__ = [
    "ChilOptimizer",
    "ChilState",
    "FastChil",
    "RunState",
    "drive",
    "safe_on_error",
    "InitResult",
    "initialise",
    "LookupTable",
    "build_lut",
    "Ask",
    "StartHint",
    "OneRingModel",
    "build_model",
    "HealthConfig",
    "program",
    "checked_target",
    "DEFAULT_METHOD",
    "METHODS",
    "get_method",
    "History",
    "ProgramResult",
    "Status",
    "StopRule",
    "read_weights",
]
