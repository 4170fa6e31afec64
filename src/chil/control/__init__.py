"""The programming loop: every method behind one driver, the stop rule, the health monitor, the result.

``program(chip, target, model, method=...)`` runs one method on a prepared chip (``chil.prepare`` is
the front door that prepares it); ``METHODS`` lists the methods, ``DEFAULT_METHOD`` is what users get.
Subpackages: ``methods`` (every method, by its registry name), ``model`` (the one-ring model),
``bringup`` (identification, channel plan, initialisation), ``tracking`` (drift).
"""

from chil.control.driver import drive
from chil.control.method import Ask, Problem, StartHint
from chil.control.model.one_ring import OneRingModel
from chil.control.monitor import HealthConfig
from chil.control.program import program
from chil.control.registry import DEFAULT_METHOD, METHODS, get_method
from chil.control.result import History, Outcome, ProgramResult, StopReason
from chil.control.state import RunState
from chil.control.stop import StopRule
from chil.control.weights import read_weights

__all__ = [
    "program",
    "drive",
    "Problem",
    "Ask",
    "StartHint",
    "OneRingModel",
    "HealthConfig",
    "DEFAULT_METHOD",
    "METHODS",
    "get_method",
    "History",
    "ProgramResult",
    "Outcome",
    "StopReason",
    "RunState",
    "StopRule",
    "read_weights",
]
