"""Control: one-ring model, initialisation, and every programming method behind one driver.

``program(chip, target, model, method=...)`` is the entry point (``chil.control.program``);
``registry.METHODS`` lists the methods, ``DEFAULT_METHOD`` is what users get.
"""

from chil.control.bringup.initialise import InitResult, initialise
from chil.control.driver import drive, safe_on_error
from chil.control.method import Ask, StartHint
from chil.control.methods.chil import Chil, ChilState
from chil.control.methods.chil_lineshape import ChilLineshape
from chil.control.methods.lut import LookupTable, build_lut
from chil.control.model.build import build_model
from chil.control.model.one_ring import OneRingModel
from chil.control.monitor import HealthConfig
from chil.control.program import checked_target, program
from chil.control.registry import DEFAULT_METHOD, METHODS, get_method
from chil.control.result import History, ProgramResult, Status
from chil.control.state import RunState
from chil.control.stop import StopRule
from chil.control.weights import read_weights

__all__ = [
    "Chil",
    "ChilState",
    "ChilLineshape",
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
