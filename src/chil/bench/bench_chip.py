"""``BenchChip``: the lab bench of a bench file as a :class:`chil.chip.Chip`.

Controllers program a real chip exactly as they program the twin. What the bench adds:

* ``set_controls(P)``: ``chil.chip.check_controls`` refuses bad P before anything is written
  (and every heater channel refuses, on its own, anything above its ring's limit); currents
  I = sqrt(P) are ramped (:class:`~chil.bench.heaters.HeaterBank`), then after
  ``settle_time_s`` every heater's measured current and compliance state are checked (a
  :class:`~chil.bench.errors.HeaterFault` names the ring) and the sources' error queues read;
* ``measure(x)``: VOAs set and settled (``*OPC?``), every row read fresh (one
  ``:READ:POWer:ALL?`` block per N77xx), normalised by the full-channel power and the row's
  insertion loss: y = W x;
* ``read_spectra(wavelengths, rows)``: every requested row from ONE laser sweep
  (:mod:`chil.bench.sweep`), charged as one spectrum; ``read_spectrum(row, ...)`` serves the
  other rows of the same sweep from it at no further cost;
* ``set_channel_wavelengths``: validated against ``laser_tuning`` (``[[inputs]]
  tuning_range_nm``) before anything is tuned, each laser tuned and settled, VOAs recalibrated;
* safety: a context manager owns connect/close (nothing in ``__init__`` talks to hardware,
  nothing relies on ``__del__``). On any exception, Ctrl-C, SIGTERM or SIGHUP inside the
  ``with`` block every link is marked out of step (its next message resynchronises, so no late
  reply of an interrupted query is ever parsed), the heaters go to the configured safe state
  source by source (``zero``: read back, ramp down from there, confirm; a source that fails is
  skipped and named, every other one still reaches zero; ``hold``: leave them), then close applies
  ``on_close``, shuts the VOAs, switches the heater outputs and the lasers off (the defaults unless
  the bench file says ``hold``) and writes the run record atomically to a file no earlier run wrote
  (``bench-run.json``, else ``bench-run-2.json``, …).

Instruments: opened from the bench file's addresses with PyVISA, given already open
(``instruments={name: pymeasure instrument}``: a lab's own objects; chil builds its driver on
their adapter and does not close them), or emulated (:meth:`BenchChip.dry_run`).
Lab time (``counters.lab_time_s``) is the wall-clock time spent inside interface calls.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from chil.bench.closing import bench_message_stats, close_bench, free_record_path, run_record
from chil.bench.config import BenchConfig
from chil.bench.detectors import Detectors
from chil.bench.errors import BenchInterrupted, LinkError
from chil.bench.heaters import HeaterBank
from chil.bench.inputs import Inputs
from chil.bench.link.adapters import EmulatorAdapter
from chil.bench.link.visa import describe_open_failure, open_visa_adapter
from chil.bench.parse import load_bench
from chil.bench.signals import RECORD_SCHEMA, TerminationSignals, now_utc
from chil.bench.sweep import check_grid, laser_sweep, stepped_sweep
from chil.chip import Chip, ChipLimits, Counters, check_controls, check_wavelengths

__all__ = ["BenchChip", "RECORD_SCHEMA"]


class BenchChip(Chip):
    """A chip on the bench described by ``config``.

    open_adapter : ``spec -> pymeasure Adapter`` (default: PyVISA, '@py' backend).
    instruments : already-open instruments by bench-file name (pymeasure objects; not closed by chip).
    record_path : where the run record goes (default: the bench file's ``[safety] record``).
    sleep : function used for settle and dwell times (s).
    """

    def __init__(
        self,
        config: BenchConfig,
        *,
        open_adapter=None,
        instruments: dict | None = None,
        record_path=None,
        sleep=time.sleep,
    ):
        self.config = config
        self.rows, self.cols = config.rows, config.cols
        self.batch_shape = ()
        self.channel_wavelengths_nm = config.wavelengths_nm.copy()
        self.laser_tuning = config.laser_tuning()
        self.limits = ChipLimits(
            p_max_mA2=config.i_max_mA**2,
            heater_resistance_ohm=config.heater_resistance_ohm,
            total_power_mW=config.total_power_mW,
        )
        self.counters = Counters()
        self.record_path = record_path if record_path is not None else config.record
        self.record_extra: dict = {}
        self.events: list = []
        self.instruments: dict = {}
        self.sleep = sleep
        self._given = dict(instruments or {})
        unknown = set(self._given) - set(config.instruments)
        if unknown:
            raise ValueError(
                f"instruments {sorted(unknown)} are not in the bench file ({', '.join(config.instruments)})"
            )
        self._open_adapter = open_adapter
        self._owned: list = []
        self._connected = False
        self._signals = TerminationSignals()
        self._version = 0
        self._sweep_cache: tuple | None = None
        self._refused = 0
        self._started: str | None = None
        self.unreachable: set[str] = set()
        self.record_written: str | None = None
        ref_mW = 10 ** (config.reference_power_dBm / 10)
        self._full_row_mW = ref_mW * 10 ** (-config.insertion_loss_dB / 10)  # (rows,)
        self.heaters: HeaterBank | None = None
        self.inputs: Inputs | None = None
        self.detectors: Detectors | None = None

    @classmethod
    def from_file(cls, path, **kwargs) -> BenchChip:
        return cls(load_bench(path), **kwargs)

    @classmethod
    def dry_run(cls, config: BenchConfig, *, stream=None, bench=None, echo: bool = True, **kwargs) -> BenchChip:
        """A BenchChip on the virtual bench in this process: every message printed (``echo``) as
        ``name> message`` to ``stream`` (default stdout). Settle and dwell waits are skipped."""
        from chil.bench.virtual import VirtualBench, virtual_twin

        vb = bench if bench is not None else VirtualBench(config, virtual_twin(config))
        kwargs.setdefault("sleep", lambda seconds: None)
        chip = cls(
            config,
            open_adapter=lambda spec: EmulatorAdapter(
                vb.responder(spec.name), name=spec.name, echo=echo, stream=stream
            ),
            **kwargs,
        )
        chip.virtual_bench = vb  # type: ignore[attr-defined]
        return chip

    # ------------------------------------------------------------------------------ connection
    def _where(self, name: str) -> str:
        return f"[instruments.{name}] in {self.config.source}"

    def _open(self, name, spec):
        if self._open_adapter is not None:
            return self._open_adapter(spec)
        try:
            return open_visa_adapter(
                spec.address, timeout_s=spec.timeout_s, serial=getattr(spec.info.cls, "serial_settings", None)
            )
        except Exception as e:  # every way an open fails, named: instrument, address, bench-file table
            raise LinkError(
                f"{name} ({spec.address}; {self._where(name)}): cannot open the connection: "
                + describe_open_failure(e, spec.address, spec.timeout_s),
                instrument=name,
                address=spec.address,
                field=self._where(name),
            ) from e

    def _build(self, name, spec):
        if name in self._given:
            inst = self._given[name]
            inst = inst if isinstance(inst, spec.info.cls) else spec.build(inst.adapter)
        else:
            adapter = self._open(name, spec)
            self._owned.append(adapter)
            inst = spec.build(adapter)
        inst.link_address, inst.link_field = spec.address, self._where(name)
        return inst

    def connect(self) -> BenchChip:
        """Open and configure every instrument; arm the heaters (measured, made safe without a step)."""
        if self._connected:
            return self
        self._started = now_utc()
        if self.record_path:
            self.record_path = str(free_record_path(self.record_path))
        try:
            for name, spec in self.config.instruments.items():
                self.instruments[name] = self._build(name, spec)
            self._connected = True
            idn = {name: str(d.id) for name, d in self.instruments.items()}
            for d in self.instruments.values():
                d.clear()
            self.events.append({"event": "connected", "time": now_utc(), "idn": idn})
            heaters = self.heaters = HeaterBank(self.config, self.instruments, sleep=self.sleep, events=self.events)
            inputs = self.inputs = Inputs(self.config, self.instruments, events=self.events)
            detectors = self.detectors = Detectors(self.config, self.instruments)
            heaters.prepare()
            heaters.arm()
            detectors.configure()
            inputs.configure()
        except BaseException as e:
            self._connected = True
            self._mark_out_of_step()
            self.close(status="connect failed", error=f"{type(e).__name__}: {e}")
            self._note_record(e)
            raise
        return self

    @property
    def source(self):
        """The heater source driver, when the bank has one source (``chip.source.channel(1).current_mA``)."""
        if len(self.config.heater_sources) != 1:
            raise AttributeError(
                f"this bench has {len(self.config.heater_sources)} heater sources "
                f"({', '.join(self.config.heater_sources)}): use chip.instruments[name]"
            )
        self._require()
        return self.instruments[self.config.heater_source]

    def _require(self) -> tuple[HeaterBank, Inputs, Detectors]:
        """The connected bench's parts; RuntimeError before ``connect``."""
        if not self._connected or self.heaters is None or self.inputs is None or self.detectors is None:
            raise RuntimeError("the bench is not connected: use `with BenchChip.from_file(...) as chip:`")
        return self.heaters, self.inputs, self.detectors

    def _changed(self) -> None:
        self._version += 1
        self._sweep_cache = None

    def _mark_out_of_step(self) -> None:
        """An exchange may have been cut short: every link resynchronises before its next message."""
        for inst in self.instruments.values():
            mark = getattr(inst, "mark_out_of_step", None)
            if mark is not None:
                mark()

    @contextlib.contextmanager
    def _io(self, *, changes: bool = False):
        """Lab time of the block; an exception leaves every link to resynchronise; ``changes``: the bench state
        changed (cached sweeps are stale)."""
        t0 = time.perf_counter()
        try:
            yield
        except BaseException:
            self._mark_out_of_step()
            raise
        finally:
            if changes:
                self._changed()
            self.counters.lab_time_s += time.perf_counter() - t0

    # ------------------------------------------------------------------------------ Chip interface
    def set_controls(self, p_mA2) -> None:
        try:
            p = check_controls(p_mA2, shape=self.control_shape, limits=self.limits)
        except ValueError:
            self._refused += 1
            raise
        heaters, _, _ = self._require()
        with self._io(changes=True):
            heaters.ramp(np.sqrt(p))
            if self.config.settle_time_s > 0:
                self.sleep(self.config.settle_time_s)
            heaters.check()
            heaters.check_errors()
        self.counters.control_updates += 1

    def controls(self) -> np.ndarray:
        return self.heater_currents_mA() ** 2

    def heater_currents_mA(self) -> np.ndarray:
        """The currents last written to (or read back from) every ring's heater (rows, cols), mA."""
        return np.zeros((self.rows, self.cols)) if self.heaters is None else self.heaters.i_mA.copy()

    def read_back_mA(self) -> np.ndarray:
        """Every heater's setpoint read back from its source now (rows, cols), mA."""
        return self._require()[0].read_back_mA()

    def _check_x(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.cols,):
            raise ValueError(f"input vector has shape {x.shape}; expected ({self.cols},) relative channel powers")
        if not np.all(np.isfinite(x)) or np.any(x < 0) or np.any(x > 1):
            raise ValueError("input powers must be finite relative powers in [0, 1] per channel")
        return x

    def measure(self, x, *, n_average: int | None = None) -> np.ndarray:
        x = self._check_x(x)
        n_avg = 1 if n_average is None else int(n_average)
        if n_avg < 1:
            raise ValueError(f"n_average must be >= 1, got {n_average}")
        _, inputs, detectors = self._require()
        with self._io():
            inputs.set_x(x)
            detectors.set_averaging(self.config.averaging_time_s * n_avg)
            p_W = detectors.read_W(state=(self._version, tuple(x.tolist()), n_avg))
        self.counters.readings += 1
        self.counters.raw_readings += n_avg
        return p_W * 1e3 / self._full_row_mW

    def read_spectra(self, wavelengths_nm, *, rows=None) -> np.ndarray:
        """Through-port spectra of ``rows`` (default all) from one laser sweep: (n_rows, L)."""
        rows = list(range(self.rows)) if rows is None else [int(r) for r in rows]
        for r in rows:
            if not 0 <= r < self.rows:
                raise ValueError(f"row {r} out of range 0..{self.rows - 1}")
        return self._spectra(wavelengths_nm)[rows].copy()

    def read_spectrum(self, row: int, wavelengths_nm) -> np.ndarray:
        return self.read_spectra(wavelengths_nm, rows=[row])[0]

    def _spectra(self, wavelengths_nm) -> np.ndarray:
        wl = np.asarray(wavelengths_nm, dtype=float)
        check_grid(self, wl)
        self._require()
        key = (self._version, float(wl[0]), float(wl[-1]), len(wl))
        if self._sweep_cache is None or self._sweep_cache[0] != key:
            with self._io():
                sweep = laser_sweep if self.config.spectrum_method == "laser-sweep" else stepped_sweep
                p_W = sweep(self, wl)
            self._sweep_cache = (key, p_W * 1e3 / self._full_row_mW[:, None])
            self.counters.spectra += 1
        return self._sweep_cache[1]

    def set_channel_wavelengths(self, wavelengths_nm) -> None:
        wl = check_wavelengths(wavelengths_nm, cols=self.cols, tuning=self.laser_tuning)
        _, inputs, _ = self._require()
        try:
            with self._io(changes=True):
                inputs.tune(wl)
        finally:
            self.channel_wavelengths_nm = inputs.wavelengths_nm.copy()
        self.events.append({"event": "lasers tuned", "time": now_utc(), "wavelengths_nm": wl.tolist()})

    def wait(self, seconds: float) -> None:
        """Let ``seconds`` pass with the controls held (the bench's own sleep: skipped in a dry run)."""
        if not seconds >= 0:
            raise ValueError(f"seconds must be >= 0 s, got {seconds}")
        self.sleep(seconds)
        self.counters.lab_time_s += seconds

    # ------------------------------------------------------------------------------ safety
    def safe_state(self) -> None:
        """Configured safe state: 'zero' reads back, ramps every heater to 0 mA and confirms, source by source
        (a source that fails is named; the others still reach zero); 'hold' leaves them."""
        heaters, _, _ = self._require()
        if self.config.on_error == "zero":
            with self._io(changes=True):
                try:
                    heaters.zero(skip=self.unreachable)
                except Exception as e:
                    for name, err in getattr(e, "failed", {}).items():
                        if isinstance(err, LinkError):
                            self.unreachable.add(name)
                    raise
        self.events.append({"event": f"safe state ({self.config.on_error})", "time": now_utc()})

    def message_stats(self) -> dict:
        """Messages per instrument: writes and queries (round-trips), with totals (instruments chil opened)."""
        return bench_message_stats(self.instruments)

    def close(self, *, status: str = "ok", error: str | None = None) -> None:
        """Apply the close actions, release the instruments chil opened, write the run record."""
        if not self._connected:
            return
        self._signals.deferred = True
        try:
            close_bench(self, status, error)
        finally:
            self._connected = False
            self._signals.restore()
            self._signals.deferred = False

    def run_record(self, status: str = "running", error: str | None = None, stats: dict | None = None) -> dict:
        """The bench's run record (schema ``RECORD_SCHEMA``): what ran, counters, messages, events, final currents."""
        return run_record(self, status, error, stats)

    def _note_record(self, exc: BaseException) -> None:
        if self.record_written and hasattr(exc, "add_note"):
            exc.add_note(f"run record: {self.record_written}")

    def __enter__(self):
        self._signals.install()
        try:
            return self.connect()
        except BaseException:
            self._signals.restore()
            raise

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
            self._signals.raise_pending()  # a signal that arrived while closing: the heaters are safe now
            return False
        self._signals.deferred = True
        if issubclass(exc_type, BenchInterrupted):
            status = f"interrupted ({exc.signal_name})"
        else:
            status = "interrupted" if issubclass(exc_type, KeyboardInterrupt) else "error"
        try:
            if self._connected:
                self._mark_out_of_step()
                self.safe_state()
        except BaseException as e:  # never mask the original exception
            self.events.append({"event": "safe state failed", "error": repr(e)})
            status += "; safe state failed"
        finally:
            self.close(status=status, error=f"{exc_type.__name__}: {exc}")
            self._note_record(exc)
        return False
