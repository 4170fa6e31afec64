"""Digital twin of a microring weight bank: physics, fabrication, bench."""

from .ambient import ConstantTemperature
from .bank import WeightBank
from .chip import TwinChip, make_twin
from .params import PRESETS, BankParams, generated_bank, paper_4x4, parse_param, preset

__all__ = [
    "WeightBank",
    "TwinChip",
    "make_twin",
    "BankParams",
    "paper_4x4",
    "generated_bank",
    "preset",
    "PRESETS",
    "parse_param",
    "ConstantTemperature",
]
