"""Shared CLI pieces: options, parameter parsing, exit codes, error reporting."""

from __future__ import annotations

import functools
import json
import sys

import click
import numpy as np

from chil.cli.values import SEED, FiniteRange
from chil.records import to_jsonable

#: Documented exit codes of every chil command.
EXIT_CODES = {
    0: "success (programming: the requested precision was reached, whatever rule ended the run)",
    2: "bad input (file, option or parameter)",
    3: "requested precision not reached, or some rings cannot reach their targets (the message names them)",
    4: "hardware fault or limit violation (heaters left in their safe state)",
    130: "interrupted (Ctrl-C, SIGTERM, SIGHUP); heaters left in their safe state, the partial record kept",
}
EXIT_BAD_INPUT, EXIT_NOT_CONVERGED, EXIT_HARDWARE, EXIT_INTERRUPTED = 2, 3, 4, 130


#: ``--param NAME=VALUE`` (repeatable): a physical parameter of the twin overridden (``chil params`` lists them).
param_option = click.option(
    "--param",
    "params",
    multiple=True,
    metavar="NAME=VALUE",
    help="override a physical parameter (repeatable); `chil params` lists them",
)

#: ``--model FILE``: the one-ring model to use instead of characterising one ring first.
model_option = click.option(
    "--model",
    "model_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="one-ring model JSON, or a preparation file's model (default: characterise one ring first)",
)


def json_option(what: str):
    """``--json``: print ``what`` as one JSON object instead of the report for people."""
    return click.option("--json", "as_json", is_flag=True, help=f"print {what}")


def paper_method_option(what: str):
    """``--method chil|chil-fast`` of a reproduction: the programming method of ``what`` (default the paper's rule)."""
    return click.option(
        "--method",
        type=click.Choice(["chil", "chil-fast"]),
        default="chil",
        show_default=True,
        help=f"programming method of {what} (chil: the paper's rule)",
    )


def chip_options(f):
    """--preset/--rows/--cols/--seed/--param options shared by commands that build a twin."""
    f = param_option(f)
    f = click.option("--seed", type=SEED, default=0, show_default=True, help="fabrication and noise seed")(f)
    f = click.option("--cols", type=click.IntRange(1, 4096), default=None, help="columns of a generated bank")(f)
    f = click.option("--rows", type=click.IntRange(1, 4096), default=None, help="rows of a generated bank")(f)
    f = click.option(
        "--preset", default="paper-4x4", show_default=True, help="chip preset (see `chil params --presets`)"
    )(f)
    return f


def _scpi_log(ctx, param, value):
    if value is not None:
        from chil.run_folder import check_file

        try:
            check_file(value, option="--scpi-log", force=True)
        except ValueError as e:
            raise click.BadParameter(str(e)) from None
        ctx.meta["chil.scpi_log"] = value
    return value


def bench_options(f):
    """--bench FILE / --dry-run / --scpi-log FILE: run on the lab bench of a bench file instead of the twin."""
    f = click.option(
        "--scpi-log",
        type=click.Path(dir_okay=False),
        default=None,
        expose_value=False,
        callback=_scpi_log,
        help="with --dry-run: write the SCPI stream to this file instead of stderr",
    )(f)
    f = click.option(
        "--dry-run",
        is_flag=True,
        help="with --bench: send the SCPI to stderr (or --scpi-log FILE) instead of the instruments (the virtual "
        "bench answers); stdout keeps the command's own output, e.g. clean JSON with --json",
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


def stop_rule_options(f):
    """``--target-bits``, ``--patience``, ``--max-iterations``, ``--max-lab-time`` and ``--average`` of a
    programming command (docs/cli.md, "The stop rule")."""
    options = [
        click.option(
            "--target-bits",
            type=FiniteRange(0.0, 50.0, min_open=True),
            default=None,
            help="the precision required (bit; default 9): a run stops once it measures this plus a margin "
            "(0.5 bit) and confirms it with a verification reading; without it the run goes on while it gains",
        ),
        click.option(
            "--patience",
            type=click.IntRange(1, 1000),
            default=None,
            help="iterations without a 2 % RMSE gain before the run stops (default: the method's)",
        ),
        click.option(
            "--max-iterations",
            type=click.IntRange(0, 10_000),
            default=None,
            help="control updates at most (default: the method's)",
        ),
        click.option(
            "--max-lab-time",
            "max_lab_time_s",
            type=FiniteRange(0.0, 1e7, min_open=True),
            default=None,
            help="lab-time budget of the programming (s): the run stops before it would exceed it",
        ),
        click.option(
            "--average",
            "n_average",
            type=click.IntRange(1, 100_000),
            default=None,
            help="readings averaged per measurement (default: the method chooses, more near its noise floor)",
        ),
    ]
    for option in reversed(options):
        f = option(f)
    return f


def stop_options(target_bits, patience, max_iterations, max_lab_time_s, n_average) -> dict:
    """``program``'s keyword arguments for the stop-rule options that were given."""
    given = {
        "target_bits": target_bits,
        "patience": patience,
        "max_iterations": max_iterations,
        "max_lab_time_s": max_lab_time_s,
        "n_average": n_average,
    }
    return {k: v for k, v in given.items() if v is not None}


def _is_hardware_error(e: BaseException) -> bool:
    """An instrument, VISA or connection error (the bench layer's, PyVISA's or pymeasure's)."""
    if isinstance(e, BrokenPipeError):  # the reader of our output went away, not an instrument
        return False
    if isinstance(e, (TimeoutError, ConnectionError)):
        return True
    bench = any(c.__module__.startswith("chil.bench") and c.__name__ == "InstrumentError" for c in type(e).__mro__)
    return bench or (type(e).__module__ or "").startswith(("pyvisa", "pymeasure"))  # HeaterFault, OverRangeError too


def _notes(e: BaseException) -> str:
    """Notes the bench added to an exception (e.g. ``run record: PATH``), one per line."""
    return "".join(f"\n{n}" for n in getattr(e, "__notes__", ()))


def handle_errors(f):
    """Exit codes for every command: hardware errors 4, bad input 2, Ctrl-C / SIGTERM / SIGHUP 130.

    A file that cannot be read or written (permissions, a disk full, a damaged file) is bad input (2); the notes
    of an exception (the bench's run record, the heaters' safe state, a partial record and how to resume it)
    are printed under its message.
    """

    @functools.wraps(f)
    def wrapper(*args, **kwargs):
        from chil.chip import LimitError

        try:
            with interrupt_signals():
                return f(*args, **kwargs)
        except LimitError as e:
            click.echo(f"error: hardware limit: {e}{_notes(e)}", err=True)
            sys.exit(EXIT_HARDWARE)
        except (ValueError, FileNotFoundError) as e:
            click.echo(f"error: {e}{_notes(e)}", err=True)
            sys.exit(EXIT_BAD_INPUT)
        except KeyboardInterrupt as e:
            click.echo(f"interrupted{_notes(e)}", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except Exception as e:
            if _is_hardware_error(e):
                click.echo(f"error: hardware: {e} (see the run record){_notes(e)}", err=True)
                sys.exit(EXIT_HARDWARE)
            if isinstance(e, OSError) and not isinstance(e, BrokenPipeError):
                where = f" ({e.filename})" if getattr(e, "filename", None) else ""
                click.echo(f"error: file{where}: {e.strerror or e}{_notes(e)}", err=True)
                sys.exit(EXIT_BAD_INPUT)
            raise

    return wrapper


def keeps_record(e: BaseException) -> bool:
    """Whether a run stopped by ``e`` keeps its partial record (an interrupt, a hardware error or limit)."""
    from chil.chip import LimitError

    return isinstance(e, (KeyboardInterrupt, LimitError)) or _is_hardware_error(e)


def record_folder(path, *, option: str, force: bool = False, resume: bool = False, resumable: bool = True):
    """The :class:`chil.run_folder.RecordFolder` of a command's output (checked now, before any lab time)."""
    from chil.run_folder import RecordFolder

    return RecordFolder(path, option=option, force=force, resume=resume, resumable=resumable, keep=keeps_record)


def cli_config() -> dict:
    """The invocation's options as plain data (what ``chil resume`` passes back to the command)."""
    ctx = click.get_current_context()
    params = {k: v for k, v in ctx.params.items() if k not in ("resume", "force")}
    return {"cli": to_jsonable(params)}


def start_record(folder, *, command: str, seed=None, **fields):
    """Create the run.json of a resumable command in ``folder`` (status running; its options for ``chil resume``)."""
    from chil.records import RunRecord

    return RunRecord.create(folder, command=command, config=cli_config(), seed=seed, **fields)


#: ``--force``: replace an existing record at the output path (the rule of docs/cli.md, "Records").
force_option = click.option(
    "--force", is_flag=True, help="replace an existing record at the output path (removed once the new run ends)"
)

#: ``--resume``: continue the interrupted record at the output path.
resume_option = click.option(
    "--resume", is_flag=True, help="continue the interrupted record at the output path (as `chil resume PATH`)"
)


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
    """Exit code of a programming result, from its outcome: 0 reached, 4 hardware fault, 3 otherwise (not
    reached, or rings that cannot reach their targets)."""
    name = result.outcome.name
    return 0 if name == "REACHED" else (EXIT_HARDWARE if name == "FAULT" else EXIT_NOT_CONVERGED)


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
