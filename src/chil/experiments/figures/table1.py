"""The paper's Table 1 on one twin: every method on the same chip, noise and targets.

Columns as the paper's: precision x scale (measured bits on the paper-4x4 twin, 16
rings), calibration complexity as the measured count of calibration measurements
(readings + spectra) next to the programming measurements, and temperature robustness
(largest tested chip-temperature offset at which 9 bits are still reached with the
calibration taken at 0 K; "N/A" when the method does not reach 9 bits at all).
"""

from __future__ import annotations

from chil.control import METHODS
from chil.experiments.compare import compare_size

__all__ = ["table1_rows"]


def table1_rows(*, trials: int = 10, seed: int = 0, methods=METHODS) -> list[dict]:
    """One row per method on the paper-4x4 twin."""
    rows = []
    for rec in compare_size(4, 4, trials=trials, seed=seed, methods=methods):
        rows.append(
            {
                "method": rec["method"],
                "precision_x_scale": f"{rec['bits']:.1f}-bit x {rec['rows'] * rec['cols']}",
                "bits": rec["bits"],
                "true_bits": rec["true_bits"],
                "calibration_measurements": rec["calibration_measurements"],
                "programming_measurements": rec["measurements"] - rec["calibration_measurements"],
                "delta_T_C": rec["delta_T_C"],
                "iterations_to_9bit": rec["iterations_to_9bit"],
            }
        )
    return rows
