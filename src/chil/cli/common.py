"""Shared CLI pieces: options, parameter parsing, exit codes, error reporting."""

from __future__ import annotations

import functools
import json
import sys

import click
import numpy as np

from chil import progress
from chil.records import to_jsonable

#: Documented exit codes of every chil command.
EXIT_CODES = {
    0: "success (programming: the requested precision was reached, whatever rule ended the run)",
    2: "bad input (file, option or parameter)",
    3: "requested precision not reached, or some rings cannot reach their targets (the message names them)",
    4: "hardware fault or limit violation (heaters left in their safe state)",
    130: "interrupted (Ctrl-C, SIGTERM, SIGHUP); heaters left in their safe state",
}
EXIT_BAD_INPUT, EXIT_NOT_CONVERGED, EXIT_HARDWARE, EXIT_INTERRUPTED = 2, 3, 4, 130


def chip_options(f):
    """--preset/--rows/--cols/--seed/--param options shared by commands that build a twin."""
    f = click.option(
        "--param",
        "params",
        multiple=True,
        metavar="NAME=VALUE",
        help="override a physical parameter (repeatable); `chil params` lists them",
    )(f)
    f = click.option("--seed", type=int, default=0, show_default=True, help="fabrication and noise seed")(f)
    f = click.option("--cols", type=click.IntRange(1, 4096), default=None, help="columns of a generated bank")(f)
    f = click.option("--rows", type=click.IntRange(1, 4096), default=None, help="rows of a generated bank")(f)
    f = click.option(
        "--preset", default="paper-4x4", show_default=True, help="chip preset (see `chil params --presets`)"
    )(f)
    return f


def bench_options(f):
    """--bench FILE / --dry-run: run on the lab bench of a bench file instead of the twin."""
    f = click.option(
        "--dry-run", is_flag=True, help="with --bench: print the SCPI instead of sending it (the virtual bench answers)"
    )(f)
    f = click.option(
        "--bench",
        "bench_path",
        type=click.Path(dir_okay=False),
        default=None,
        help="run on the lab bench of this bench file (TOML) instead of the twin",
    )(f)
    return f


def method_option(f):
    """--method NAME: a programming method of the registry (default: the default method)."""
    from chil.control import DEFAULT_METHOD, METHODS

    text = "; ".join(f"{name}: {spec.summary}" for name, spec in METHODS.items())
    return click.option(
        "--method",
        type=click.Choice(list(METHODS)),
        default=DEFAULT_METHOD,
        show_default=True,
        help=f"programming method ({text})",
    )(f)


def build_params(preset: str, rows, cols, params):
    """BankParams from a preset, or a generated bank when --rows/--cols are given, plus --param overrides."""
    from chil.twin.params import generated_bank, parse_param
    from chil.twin.presets import preset as get_preset

    overrides: dict = dict(parse_param(p) for p in params)
    if rows is not None or cols is not None:
        if rows is None or cols is None:
            raise click.BadParameter("give both --rows and --cols for a generated bank")
        return generated_bank(rows=rows, cols=cols, **overrides)
    return get_preset(preset, **overrides)


def _is_hardware_error(e: BaseException) -> bool:
    """An instrument, VISA or connection error (the bench layer's, PyVISA's or pymeasure's)."""
    if isinstance(e, BrokenPipeError):  # the reader of our output went away, not an instrument
        return False
    if isinstance(e, (TimeoutError, ConnectionError)):
        return True
    bench = any(c.__module__.startswith("chil.bench") and c.__name__ == "InstrumentError" for c in type(e).__mro__)
    return bench or (type(e).__module__ or "").startswith(("pyvisa", "pymeasure"))  # HeaterFault, OverRangeError too


def handle_errors(f):
    """Exit codes for every command: hardware errors 4, bad input 2, Ctrl-C / SIGTERM / SIGHUP 130."""

    @functools.wraps(f)
    def wrapper(*args, **kwargs):
        from chil.chip import LimitError

        try:
            with interrupt_signals():
                return f(*args, **kwargs)
        except LimitError as e:
            click.echo(f"error: hardware limit: {e}", err=True)
            sys.exit(EXIT_HARDWARE)
        except (ValueError, FileNotFoundError) as e:
            click.echo(f"error: {e}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except KeyboardInterrupt:
            click.echo("interrupted: heaters set to their safe state", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except Exception as e:
            if not _is_hardware_error(e):
                raise
            click.echo(f"error: hardware: {e} (heaters set to their safe state; see the run record)", err=True)
            sys.exit(EXIT_HARDWARE)

    return wrapper


class interrupt_signals:
    """Within the block, SIGTERM and SIGHUP raise KeyboardInterrupt like Ctrl-C (safe state, exit 130)."""

    def __enter__(self):
        import signal
        import threading

        self._old = {}
        if threading.current_thread() is not threading.main_thread():
            return self
        for name in ("SIGTERM", "SIGHUP"):
            sig = getattr(signal, name, None)
            if sig is not None:
                self._old[sig] = signal.signal(sig, _raise_interrupt)
        return self

    def __exit__(self, *exc):
        import signal

        for sig, handler in self._old.items():
            signal.signal(sig, handler)
        return False


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def exit_code_for(result) -> int:
    """Exit code of a programming result: 0 when the requested precision was reached, 4 for a hardware
    fault (a trial ended FAULT), 3 otherwise (not reached, or rings that cannot reach their targets)."""
    from chil.control.result import Status

    if Status.FAULT in (result.trial_status or (result.status,)):
        return EXIT_HARDWARE
    return 0 if result.reached else EXIT_NOT_CONVERGED


def echo_json(obj) -> None:
    """Print ``obj`` as one indented JSON object (NumPy values made plain)."""
    click.echo(json.dumps(to_jsonable(obj), indent=2))


def preparation_args(plan: str) -> dict:
    """``chil.prepare``'s arguments for ``--plan check|none|auto|fixed|FILE``: a bring-up by name, or a plan file."""
    from chil.control.bringup.preparation import BRINGUPS

    return {"bringup": plan} if plan in BRINGUPS else {"plan": plan}


#: ``--plan`` of the commands that prepare a chip: the bring-up (``chil.prepare``'s ``bringup``) or a plan file.
plan_option = click.option(
    "--plan",
    "plan",
    default="check",
    show_default=True,
    metavar="check|none|auto|fixed|FILE",
    help="bring-up before programming: 'check' (the default) decides from the cold spectra and the "
    "initialisation whether the rings need identifying and the channels a plan, and does it where they do "
    "(lasers tuned where they are tunable); 'auto' always identifies every ring and sets the lasers to a "
    "channel plan, 'fixed' plans at the present lasers, 'none' never (the paper's procedure), FILE applies a "
    "plan written by `chil plan`; the rings a plan rules out are reported in the result ('plan')",
)


def load_target(spec: str, shape, rng: np.random.Generator) -> np.ndarray:
    """Target weights: 'random' (uniform in the default target range) or a .npy/.csv/.json (rows, cols) file."""
    from chil.experiments.targets import load_target_file, random_targets

    if spec == "random":
        return random_targets(rng, shape)
    try:
        return load_target_file(spec, shape)
    except ValueError as e:
        if str(spec) in str(e):
            raise
        raise ValueError(
            f"target file {spec}: {e}; expected a {shape[0]} x {shape[1]} array of numbers in [0, 1]"
        ) from None


class TerminalProgress(progress.Reporter):
    """A :class:`chil.progress.Reporter` for a terminal: one line on stderr per task, updated in place as it
    advances (what was done, the estimate of the time left, the last step's note), kept when it finishes."""

    def __init__(self, stream=None):
        self.stream = sys.stderr if stream is None else stream

    def _line(self, t, text: str, end: str = "") -> None:
        self.stream.write(f"\r\033[K{t.name}: {text}{end}")
        self.stream.flush()

    def start(self, t) -> None:
        """Show the task."""
        self._line(t, "started" + ("" if t.total is None else f" (0/{t.total})"))

    def update(self, t, note: str) -> None:
        """Show the steps done, the time left where the size is known, and the note."""
        left = (
            f", about {t.elapsed_s / t.done * (t.total - t.done):.0f} s left"
            if t.total and 0 < t.done < t.total
            else ""
        )
        of = "" if t.total is None else f"/{t.total}"
        self._line(t, f"{t.done}{of}{left}" + (f" ({note})" if note else ""))

    def finish(self, t) -> None:
        """Keep the task's last line, with its wall time."""
        self._line(t, f"done in {t.elapsed_s:.1f} s", end="\n")


def install_progress(ctx: click.Context) -> None:
    """Show chil's progress (:mod:`chil.progress`) on stderr for the rest of the command when stderr is a terminal
    (elsewhere the default reporter logs one line per step on the ``chil.progress`` logger)."""
    if sys.stderr.isatty():
        ctx.with_resource(progress.use(TerminalProgress()))
