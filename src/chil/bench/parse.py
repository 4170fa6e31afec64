"""Validation of a parsed bench file into a :class:`~chil.bench.config.BenchConfig`.

Every check raises ValueError naming the file, the table and the field, what was wrong and what
is allowed (tests/bench/test_bench_config.py has one case per check).
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from chil.bench.config import BenchConfig, ChannelRef, InputSpec, InstrumentSpec
from chil.bench.drivers import DRIVERS
from chil.bench.drivers.meter import RANGES_DBM
from chil.bench.faults import FAULT_KINDS, check_fault
from chil.bench.fields import Where
from chil.bench.link.visa import check_address

__all__ = ["parse", "load_bench", "parse_bench", "check_fault", "FAULT_KINDS"]

_TABLES = {"name", "instruments", "heaters", "detector", "inputs", "spectrum", "safety", "virtual"}
_INSTRUMENT_FIELDS = {"driver", "address", "timeout_s"}


def _option(w: Where, t: dict, key: str, spec: tuple, where: str):
    kind, allowed, default = spec
    if key not in t:
        return default
    v = t[key]
    if kind == "choice":
        return w.string(t, key, where, choices=allowed)
    if kind == "int":
        return w.number(t, key, where, low=allowed[0], high=allowed[1], integer=True)
    if kind == "int-list":
        if not (
            isinstance(v, list)
            and v
            and all(isinstance(n, int) and not isinstance(n, bool) for n in v)
            and all(allowed[0] <= n <= allowed[1] for n in v)
            and len(set(v)) == len(v)
        ):
            raise w.error(
                f"{where} {key}", f"must be a list of distinct integers in {allowed[0]}..{allowed[1]}, got {v!r}"
            )
        return list(v)
    if kind == "slots":
        if not (isinstance(v, dict) and v and all(str(s).isdigit() and m in allowed for s, m in v.items())):
            raise w.error(
                f"{where} {key}",
                f'must map slot numbers to modules, e.g. {{1 = "81635A"}}; modules: {", ".join(allowed)}; got {v!r}',
            )
        return {int(s): m for s, m in v.items()}
    raise AssertionError(kind)


def _instruments(w: Where, data: dict) -> dict:
    table = data.get("instruments")
    if not isinstance(table, dict) or not table:
        raise w.error("[instruments]", "table is missing or empty; add one [instruments.<name>] per instrument")
    out = {}
    for name, t in table.items():
        where = f"[instruments.{name}]"
        if not isinstance(t, dict):
            raise w.error(where, "must be a table")
        if ":" in name:
            raise w.error(where, "instrument names cannot contain ':' (it separates instrument and channel)")
        driver = w.string(t, "driver", where, choices=tuple(DRIVERS))
        info = DRIVERS[driver]
        w.no_unknown(t, _INSTRUMENT_FIELDS | set(info.options), where)
        address = w.string(t, "address", where)
        try:
            check_address(address)
        except ValueError as e:
            raise w.error(f"{where} address", str(e)) from None
        options = {k: _option(w, t, k, spec, where) for k, spec in info.options.items()}
        timeout = float(w.number(t, "timeout_s", where, low=0.01, high=600.0, default=5.0))
        out[name] = InstrumentSpec(name, driver, address, options, timeout)
    return out


def _instrument_of(w, instruments, name, kind, where):
    if name not in instruments:
        raise w.error(where, f"names instrument {name!r}, which is not in [instruments] ({', '.join(instruments)})")
    if instruments[name].kind != kind:
        raise w.error(where, f"instrument {name!r} is a {instruments[name].kind}, expected a {kind}")
    return instruments[name]


def _names(w, t, key, where, instruments, kind) -> list:
    v = t.get(key)
    names = [v] if isinstance(v, str) else v
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise w.error(f"{where} {key}", f"must name a {kind} (or a list of them), got {v!r}")
    return [_instrument_of(w, instruments, n, kind, f"{where} {key}").name for n in names]


def _ref(w, value, names, instruments, where) -> ChannelRef:
    if isinstance(value, bool) or not isinstance(value, (int, str)):
        raise w.error(where, f"a channel is a number or 'instrument:channel', got {value!r}")
    text = str(value)
    if ":" in text:
        name, cid = text.split(":", 1)
        if name not in names:
            raise w.error(where, f"channel {text!r} names {name!r}, which is not one of {', '.join(names)}")
    elif len(names) == 1:
        name, cid = names[0], text
    else:
        raise w.error(where, f"channel {text!r} is ambiguous with several instruments; write 'instrument:channel'")
    ids = instruments[name].channel_ids
    if cid not in ids:
        raise w.error(where, f"{name!r} has no channel {cid!r}; its channels are {', '.join(ids)}")
    return ChannelRef(name, cid)


def _heaters(w: Where, data: dict, instruments: dict) -> dict:
    h = w.table(
        data,
        "heaters",
        {
            "source",
            "channels",
            "i_max_mA",
            "resistance_ohm",
            "total_power_mW",
            "compliance_V",
            "ramp_step_mA",
            "ramp_dwell_s",
            "settle_time_s",
            "current_tolerance_mA",
        },
    )
    sources = _names(w, h, "source", "[heaters]", instruments, "source")
    ch = h.get("channels")
    if not (
        isinstance(ch, list) and ch and all(isinstance(r, list) and r for r in ch) and len({len(r) for r in ch}) == 1
    ):
        raise w.error(
            "[heaters] channels",
            'must be a rows x cols array of channels, e.g. [[1, 2], [3, 4]] or [["smu:1a", "smu:1b"]]',
        )
    refs = tuple(tuple(_ref(w, v, sources, instruments, "[heaters] channels") for v in row) for row in ch)
    flat = [r for row in refs for r in row]
    if len(set(flat)) != len(flat):
        raise w.error("[heaters] channels", "a source channel is mapped to more than one ring")
    shape = (len(refs), len(refs[0]))
    limits = {n: instruments[n].info.source_limits(instruments[n].options) for n in sources}
    range_mA = np.array([[limits[r.instrument][0] for r in row] for row in refs])
    i_max = w.per(h.get("i_max_mA"), shape, "[heaters] i_max_mA", low=0.0, high=np.inf)
    if np.any(i_max > range_mA):
        k = tuple(int(v) for v in np.argwhere(i_max > range_mA)[0])
        raise w.error(
            "[heaters] i_max_mA",
            f"ring {k}: {i_max[k]} mA exceeds the range of {refs[k[0]][k[1]]} "
            f"({instruments[refs[k[0]][k[1]].instrument].driver}: {range_mA[k]:g} mA)",
        )
    r_ohm = w.per(h.get("resistance_ohm"), shape, "[heaters] resistance_ohm", low=1e-3, high=1e7)
    v_max = min(limits[n][1] for n in sources)
    compliance = float(w.number(h, "compliance_V", "[heaters]", low=0.0, high=v_max))
    need_v = float(np.max(i_max * 1e-3 * r_ohm))
    if compliance < need_v * 1.05:
        raise w.error(
            "[heaters] compliance_V",
            f"= {compliance} V cannot drive i_max_mA through resistance_ohm: "
            f"needs at least {need_v * 1.05:.3g} V (I_max R + 5 %)",
        )
    return dict(
        heater_refs=refs,
        i_max_mA=i_max,
        heater_resistance_ohm=r_ohm,
        compliance_V=compliance,
        total_power_mW=float(w.number(h, "total_power_mW", "[heaters]", low=0.0, high=1e7)),
        ramp_step_mA=float(w.number(h, "ramp_step_mA", "[heaters]", low=1e-3, high=1e5)),
        ramp_dwell_s=float(w.number(h, "ramp_dwell_s", "[heaters]", low=0.0, high=60.0, default=0.0)),
        settle_time_s=float(w.number(h, "settle_time_s", "[heaters]", low=0.0, high=600.0)),
        current_tolerance_mA=float(w.number(h, "current_tolerance_mA", "[heaters]", low=1e-4, high=1e3, default=0.1)),
    )


def _detector(w: Where, data: dict, instruments: dict, rows: int) -> dict:
    d = w.table(
        data, "detector", {"meter", "channels", "averaging_time_s", "range_dBm", "wavelength_nm", "insertion_loss_dB"}
    )
    meters = _names(w, d, "meter", "[detector]", instruments, "meter")
    ch = d.get("channels")
    if not (isinstance(ch, list) and len(ch) == rows):
        raise w.error("[detector] channels", f"must list one meter channel per output row ({rows} rows)")
    refs = tuple(_ref(w, v, meters, instruments, "[detector] channels") for v in ch)
    if len(set(refs)) != len(refs):
        raise w.error("[detector] channels", "channels must be distinct (one meter channel per row)")
    rng = w.number(d, "range_dBm", "[detector]", low=-30, high=10, integer=True)
    if rng not in RANGES_DBM:
        raise w.error("[detector] range_dBm", f"= {rng} must be one of {RANGES_DBM}")
    return dict(
        row_refs=refs,
        range_dBm=int(rng),
        averaging_time_s=float(w.number(d, "averaging_time_s", "[detector]", low=1e-6, high=10.0)),
        meter_wavelength_nm=float(w.number(d, "wavelength_nm", "[detector]", low=1250.0, high=1650.0)),
        insertion_loss_dB=w.per(
            d.get("insertion_loss_dB"), (rows,), "[detector] insertion_loss_dB", low=0.0, high=80.0
        ),
    )


def _tuning(w, t, where, laser) -> tuple:
    cls = laser.info.cls
    if "tuning_range_nm" not in t:
        if "tuning_step_nm" in t:
            raise w.error(f"{where} tuning_step_nm", "needs tuning_range_nm (absent: the laser is fixed)")
        return None, None
    lo, hi = cls.wavelength_range_nm
    v = t["tuning_range_nm"]
    if v == "laser":
        rng = (float(lo), float(hi))
    elif (
        isinstance(v, list)
        and len(v) == 2
        and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
        and lo <= v[0] < v[1] <= hi
    ):
        rng = (float(v[0]), float(v[1]))
    else:
        raise w.error(
            f"{where} tuning_range_nm",
            f"must be [min, max] nm within {laser.driver}'s range [{lo}, {hi}] "
            f'nm, or "laser" for all of it; got {v!r}',
        )
    step = float(
        w.number(t, "tuning_step_nm", where, low=cls.wavelength_step_nm, high=10.0, default=cls.wavelength_step_nm)
    )
    return rng, step


def _inputs(w: Where, data: dict, instruments: dict, cols: int) -> tuple:
    inputs_t = data.get("inputs")
    if not isinstance(inputs_t, list) or len(inputs_t) != cols:
        raise w.error("[[inputs]]", f"give one [[inputs]] table per column ({cols} columns)")
    inputs, voa_used = [], set()
    for j, t in enumerate(inputs_t):
        where = f"[[inputs]] #{j}"
        w.no_unknown(
            t, {"laser", "wavelength_nm", "power_dBm", "voa", "voa_channel", "tuning_range_nm", "tuning_step_nm"}, where
        )
        laser = _instrument_of(w, instruments, w.string(t, "laser", where), "laser", f"{where} laser")
        voa = _instrument_of(w, instruments, w.string(t, "voa", where), "attenuator", f"{where} voa")
        vch = _ref(w, t.get("voa_channel"), [voa.name], instruments, f"{where} voa_channel").id
        if (voa.name, vch) in voa_used:
            raise w.error(f"{where} voa_channel", f"VOA {voa.name!r} channel {vch} is already used by another input")
        voa_used.add((voa.name, vch))
        lo, hi = laser.info.cls.wavelength_range_nm
        wl = float(w.number(t, "wavelength_nm", where, low=lo, high=hi))
        rng, step = _tuning(w, t, where, laser)
        if rng is not None and not rng[0] <= wl <= rng[1]:
            raise w.error(f"{where} wavelength_nm", f"= {wl} nm is outside its tuning_range_nm {list(rng)}")
        inputs.append(
            InputSpec(
                laser.name, wl, float(w.number(t, "power_dBm", where, low=-20.0, high=13.0)), voa.name, vch, rng, step
            )
        )
    if len({i.laser for i in inputs}) != len(inputs):
        raise w.error("[[inputs]] laser", "each input needs its own laser")
    if np.any(np.diff([i.wavelength_nm for i in inputs]) <= 0):
        raise w.error("[[inputs]] wavelength_nm", "must increase strictly from column to column")
    return tuple(inputs)


def _spectrum(w: Where, data: dict, instruments: dict, row_refs, cols: int) -> dict:
    s = w.table(data, "spectrum", {"method", "input", "averaging_time_s", "max_speed_nm_s"}, required=False)
    can_log = {r.instrument: instruments[r.instrument].info.cls.can_log for r in row_refs}
    default = "laser-sweep" if all(can_log.values()) else "stepped"
    method = w.string(s, "method", "[spectrum]", choices=("laser-sweep", "stepped"), default=default)
    if method == "laser-sweep" and not all(can_log.values()):
        bad = [n for n, ok in can_log.items() if not ok]
        raise w.error(
            "[spectrum] method",
            f'"laser-sweep" needs meters that log on a trigger; {", ".join(bad)} cannot: use method = "stepped"',
        )
    return dict(
        spectrum_method=method,
        sweep_input=int(w.number(s, "input", "[spectrum]", low=0, high=cols - 1, integer=True, default=0)),
        sweep_averaging_time_s=float(w.number(s, "averaging_time_s", "[spectrum]", low=1e-6, high=1.0, default=1e-4)),
        sweep_max_speed_nm_s=float(w.number(s, "max_speed_nm_s", "[spectrum]", low=0.5, high=200.0, default=50.0)),
    )


def _safety(w: Where, data: dict) -> dict:
    sf = w.table(data, "safety", {"on_error", "on_close", "record", "outputs_off", "lasers_off"}, required=False)
    record = sf.get("record")
    if record is not None and not isinstance(record, str):
        raise w.error("[safety] record", f"must be a file path string, got {record!r}")
    on_close = w.string(sf, "on_close", "[safety]", choices=("zero", "hold"), default="zero")
    outputs_off = w.boolean(sf, "outputs_off", "[safety]", default=on_close == "zero")
    if outputs_off and on_close != "zero":
        raise w.error(
            "[safety] outputs_off",
            'needs on_close = "zero": outputs are switched off only after the heaters have been ramped to zero',
        )
    return dict(
        on_error=w.string(sf, "on_error", "[safety]", choices=("zero", "hold"), default="zero"),
        on_close=on_close,
        outputs_off=outputs_off,
        lasers_off=w.boolean(sf, "lasers_off", "[safety]", default=on_close == "zero"),
        record=record,
    )


def _virtual(w: Where, data: dict, instruments: dict) -> dict:
    v = w.table(data, "virtual", {"preset", "seed", "params", "current_limit_mA", "faults"}, required=False)
    if "preset" in v:
        w.string(v, "preset", "[virtual]")
    if "seed" in v:
        w.number(v, "seed", "[virtual]", low=0, high=2**63 - 1, integer=True)
    if "current_limit_mA" in v:
        w.number(v, "current_limit_mA", "[virtual]", low=1e-6, high=1e5)
    if not (isinstance(v.get("params", []), list) and all(isinstance(p, str) for p in v.get("params", []))):
        raise w.error("[virtual] params", 'must be a list of "NAME=VALUE" strings, e.g. ["crosstalk_scale=1.5"]')
    for f in w.strings(v, "faults", "[virtual]"):
        try:
            check_fault(f, instruments)
        except ValueError as e:
            raise w.error("[virtual] faults", str(e)) from None
    return dict(v)


def parse(data: dict, *, source: str = "<bench>") -> BenchConfig:
    """Validate a parsed bench file (a dict as from ``tomllib``)."""
    w = Where(source)
    w.no_unknown(data, _TABLES, "top level")
    instruments = _instruments(w, data)
    heaters = _heaters(w, data, instruments)
    rows, cols = len(heaters["heater_refs"]), len(heaters["heater_refs"][0])
    detector = _detector(w, data, instruments, rows)
    inputs = _inputs(w, data, instruments, cols)
    spectrum = _spectrum(w, data, instruments, detector["row_refs"], cols)
    return BenchConfig(
        source=source,
        name=str(data.get("name", Path(source).stem)),
        instruments=instruments,
        inputs=inputs,
        virtual=_virtual(w, data, instruments),
        **heaters,
        **detector,
        **spectrum,
        **_safety(w, data),
    )


def load_bench(path) -> BenchConfig:
    """Read and validate a bench file."""
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"bench file {p} does not exist; start from one of the examples/*.toml bench files")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{p}: not valid TOML ({e})") from None
    return parse_bench(data, source=str(p))


def parse_bench(data: dict, *, source: str = "<bench>") -> BenchConfig:
    """Validate a parsed bench file (a dict as from ``tomllib``)."""
    return parse(data, source=source)
