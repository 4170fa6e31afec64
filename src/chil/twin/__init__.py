"""Digital twin of a microring weight bank: physics, fabrication, bench."""

from chil.twin.ambient import ConstantTemperature
from chil.twin.bank import WeightBank
from chil.twin.params import BankParams, generated_bank, paper_4x4, parse_param
from chil.twin.presets import PRESETS, preset
from chil.twin.twin_chip import TwinChip, make_twin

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
