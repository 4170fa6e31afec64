"""chil: chip-in-the-loop programming of microring weight banks.

The front door is ``chil.prepare(chip) -> Session`` (:mod:`chil.session`); ``session.program(target)``
programs a target with the default method.
"""

from chil.session import Session, prepare

__version__ = "0.1.0"

__all__ = ["prepare", "Session", "__version__"]
