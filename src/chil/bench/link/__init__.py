"""How drivers reach an instrument, and how the virtual bench is reached.

* ``adapters`` - the in-process emulator adapter (dry runs), message counts, block replies;
* ``visa`` - a PyVISA link with every I/O bounded in time, closed links detected, no ``clear()``;
  the checks of a bench file's addresses;
* ``session`` - the mixin every driver has: named link errors, resynchronisation after an
  interrupted exchange, the hook of the heater sources' command guard;
* ``hislip`` - the server side of HiSLIP, so that the virtual bench serves ``::INSTR`` addresses.
"""
