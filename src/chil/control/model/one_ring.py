"""The one-ring model (Supplementary 4): tuning efficiency and gradient range, shared by every ring.

:class:`OneRingModel` is what the controller knows of a ring; :func:`chil.control.model.build.build_model`
measures it on one ring of a chip.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from chil.control.model.lineshape import LineShape
from chil.files import atomic_write_text, parse_record, read_text_file

__all__ = ["OneRingModel", "MODEL_SCHEMA"]

MODEL_SCHEMA = "chil.one-ring-model/1"


@dataclass(frozen=True)
class OneRingModel:
    """Parameters shared by every ring.

    gamma_nm_per_mA2 : resonance shift per unit P = I^2 (nm/mA^2).
    g_min_per_mA2, g_max_per_mA2 : clamp range of |dW/dP| (1/mA^2).
    p_switch_mA2 : P applied to move a ring onto the right branch (mA^2; paper: 20).
    ring : (row, col) of the characterised ring.
    """

    gamma_nm_per_mA2: float
    g_min_per_mA2: float
    g_max_per_mA2: float
    p_switch_mA2: float = 20.0
    ring: tuple = (0, 0)
    data: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        for name in ("gamma_nm_per_mA2", "g_min_per_mA2", "g_max_per_mA2", "p_switch_mA2"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"model field {name} must be a positive finite number, got {v!r}")
        if self.g_min_per_mA2 >= self.g_max_per_mA2:
            raise ValueError(
                f"model gradient range is empty: g_min_per_mA2 = {self.g_min_per_mA2} must be below "
                f"g_max_per_mA2 = {self.g_max_per_mA2}"
            )

    @property
    def linewidth_mA2(self) -> float:
        """Resonance FWHM expressed in P (mA^2), from the steepest slope of the tuning curve.

        For a Lorentzian dip of unit depth (:class:`chil.control.model.lineshape.LineShape`),
        FWHM_P = 2 * 0.6495 / G_max.
        """
        return LineShape.from_model(self, full_depth=True).fwhm_mA2

    @classmethod
    def paper(cls) -> OneRingModel:
        """The model reported in the paper (Supplementary 4): gamma = 0.0247, [0.02, 0.22]."""
        return cls(gamma_nm_per_mA2=0.0247, g_min_per_mA2=0.02, g_max_per_mA2=0.22)

    # ------------------------------------------------------------------ JSON
    def to_json(self) -> str:
        d = asdict(self)
        d["ring"] = list(self.ring)
        d["data"] = {k: np.asarray(v).tolist() for k, v in self.data.items()}
        return json.dumps({"schema": MODEL_SCHEMA, **d}, indent=2)

    def save(self, path) -> None:
        atomic_write_text(path, self.to_json())

    @classmethod
    def from_json(cls, text: str, *, source: str = "<string>") -> OneRingModel:
        d = parse_record(text, schema=MODEL_SCHEMA, what="one-ring model", source=source)
        missing = [k for k in ("gamma_nm_per_mA2", "g_min_per_mA2", "g_max_per_mA2") if k not in d]
        if missing:
            raise ValueError(f"{source}: model is missing field(s) {', '.join(missing)}")
        ring = d.get("ring", [0, 0])
        if not (
            isinstance(ring, (list, tuple))
            and len(ring) == 2
            and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in ring)
        ):
            raise ValueError(f"{source}: model field ring must be [row, col] (two integers >= 0), got {ring!r}")
        if not isinstance(d.get("data", {}), dict):
            raise ValueError(f"{source}: model field data must be an object of named arrays, got {d['data']!r}")
        try:
            return cls(
                gamma_nm_per_mA2=d["gamma_nm_per_mA2"],
                g_min_per_mA2=d["g_min_per_mA2"],
                g_max_per_mA2=d["g_max_per_mA2"],
                p_switch_mA2=d.get("p_switch_mA2", 20.0),
                ring=tuple(d.get("ring", (0, 0))),
                data=d.get("data", {}),
            )
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None

    @classmethod
    def load(cls, path) -> OneRingModel:
        text = read_text_file(path, what="model", how_to_make=f"create one with `chil calibrate --out {path}`")
        return cls.from_json(text, source=str(path))
