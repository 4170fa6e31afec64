"""Bench files: the examples load; every mistake is refused with a message naming its field; with_wavelengths."""

import copy
import tomllib

import numpy as np
import pytest
from benchfiles import EXAMPLE, EXAMPLE_FILES, EXAMPLES, paper_bench_dict

from chil.bench import ChannelRef, load_bench, parse_bench, with_wavelengths


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=[p.stem for p in EXAMPLE_FILES])
def test_every_example_bench_file_loads(path):
    c = load_bench(path)
    assert c.rows * c.cols == len({r for row in c.heater_refs for r in row})
    assert c.on_error == "zero" and c.record == "bench-run.json"


def test_the_paper_bench_file():
    c = load_bench(EXAMPLE)
    assert (c.rows, c.cols) == (4, 4) and c.heater_sources == ("heaters",) and c.meters == ("meter",)
    np.testing.assert_allclose(c.wavelengths_nm, [1542.2, 1542.9, 1543.6, 1544.3])
    assert c.heater_refs[3][3] == ChannelRef("heaters", "15") and c.row_refs[0] == ChannelRef("meter", "1")
    assert c.spectrum_method == "laser-sweep" and c.inputs[0].tuning_range_nm == (1541.5, 1542.6)


def test_several_sources_and_meters():
    c = load_bench(EXAMPLES / "b2902a-pm100-bench.toml")
    assert c.heater_sources == ("smu1", "smu2") and c.meters == ("pm0", "pm1") and c.spectrum_method == "stepped"
    k = load_bench(EXAMPLES / "keithley-8164-bench.toml")
    assert k.heater_refs[1][1] == ChannelRef("k2400", "1") and k.row_refs[1] == ChannelRef("mainframe", "1.2")
    assert k.inputs[0].tuning_range_nm == (1480.0, 1620.0) and k.inputs[0].tuning_step_nm == 1e-4


def _broken(edit, base=None):
    d = copy.deepcopy(base or paper_bench_dict())
    edit(d)
    return d


CASES = [
    (lambda d: d.pop("heaters"), r"\[heaters\]: table is missing"),
    (lambda d: d["heaters"].update(i_maxx_mA=3), r"unknown field 'i_maxx_mA'; did you mean i_max_mA"),
    (lambda d: d["instruments"]["meter"].update(driver="agilent-8163"), r"\[instruments.meter\] driver"),
    (lambda d: d["instruments"]["meter"].update(driver="scpi-current-source"), r"scpi-current-source.*not allowed"),
    (lambda d: d["instruments"]["meter"].pop("address"), r"\[instruments.meter\] address.*required"),
    (lambda d: d["instruments"]["heaters"].update(channels=0), r"\[instruments.heaters\] channels"),
    (lambda d: d["instruments"]["meter"].update(model="N7744C"), r"unknown field 'model'"),
    (lambda d: d["heaters"].update(channels=[[1, 2, 3, 4]] * 4), r"mapped to more than one ring"),
    (lambda d: d["heaters"].update(channels=[[0, 1], [2, 99]]), r"'heaters' has no channel '99'"),
    (lambda d: d["heaters"].update(channels=[[0, 1], [2]]), r"\[heaters\] channels.*rows x cols"),
    (lambda d: d["heaters"].update(channels="0-15"), r"\[heaters\] channels.*rows x cols"),
    (lambda d: d["heaters"].update(channels=[["nobody:1"] * 4] * 4), r"names 'nobody'"),
    (lambda d: d["heaters"].update(i_max_mA=30.0), r"\[heaters\] i_max_mA"),  # the Q8iv's 24 mA
    (lambda d: d["heaters"].update(i_max_mA=[1.0, 2.0]), r"\[heaters\] i_max_mA.*shape"),
    (lambda d: d["heaters"].update(compliance_V=2.0), r"\[heaters\] compliance_V.*needs at least"),
    (lambda d: d["heaters"].update(compliance_V=20.0), r"\[heaters\] compliance_V.*outside"),  # Q8iv: 12 V
    (lambda d: d["heaters"].update(source="meter"), r"\[heaters\] source.*is a meter, expected a source"),
    (lambda d: d["heaters"].update(settle_time_s=-1), r"\[heaters\] settle_time_s.*outside"),
    (lambda d: d["detector"].update(channels=[1, 2, 3]), r"\[detector\] channels.*4 rows"),
    (lambda d: d["detector"].update(channels=[1, 1, 2, 3]), r"\[detector\] channels.*distinct"),
    (lambda d: d["detector"].update(channels=[1, 2, 3, 9]), r"'meter' has no channel '9'"),
    (lambda d: d["detector"].update(range_dBm=-15), r"\[detector\] range_dBm"),
    (lambda d: d["detector"].update(insertion_loss_dB="twenty"), r"\[detector\] insertion_loss_dB"),
    (lambda d: d.update(inputs=d["inputs"][:3]), r"\[\[inputs\]\].*4 columns"),
    (lambda d: d["inputs"][2].update(wavelength_nm=1500.0, tuning_range_nm="laser"), r"increase strictly"),
    (lambda d: d["inputs"][1].update(voa_channel=1), r"voa_channel.*already used"),
    (lambda d: d["inputs"][1].update(voa_channel=5), r"\[\[inputs\]\] #1 voa_channel"),
    (lambda d: d["inputs"][1].update(laser="laser1"), r"each input needs its own laser"),
    (lambda d: d["inputs"][0].update(tuning_range_nm=[1400.0, 1550.0]), r"#0 tuning_range_nm.*1480"),
    (lambda d: d["inputs"][0].update(tuning_range_nm=[1543.0, 1544.0]), r"#0 wavelength_nm.*outside its tuning"),
    (
        lambda d: d["inputs"][0].pop("tuning_range_nm") and d["inputs"][0].update(tuning_step_nm=0.01),
        r"tuning_step_nm.*needs tuning_range_nm",
    ),
    (lambda d: d["inputs"][0].update(tuning_step_nm=1e-6), r"#0 tuning_step_nm.*outside"),
    (lambda d: d["safety"].update(on_error="panic"), r"\[safety\] on_error.*zero, hold"),
    (lambda d: d["safety"].update(outputs_off=True, on_close="hold"), r"outputs_off.*on_close"),
    (lambda d: d["safety"].update(lasers_off="yes"), r"\[safety\] lasers_off.*true or false"),
    (lambda d: d["spectrum"].update(method="ase-osa"), r"\[spectrum\] method.*laser-sweep, stepped"),
    (lambda d: d.update(extras={}), r"top level: unknown field 'extras'"),
    (lambda d: d["virtual"].update(params="q_loaded=5000"), r"\[virtual\] params.*NAME=VALUE"),
    (lambda d: d["virtual"].update(seed=-1), r"\[virtual\] seed"),
    (lambda d: d["virtual"].update(faults=["melt:heaters:1"]), r"\[virtual\] faults.*unknown fault 'melt"),
]


@pytest.mark.parametrize("edit, message", CASES)
def test_mistakes_name_the_field(edit, message):
    with pytest.raises(ValueError, match=message) as e:
        parse_bench(_broken(edit), source="my-bench.toml")
    assert str(e.value).startswith("my-bench.toml: ")


def test_a_pm100_bench_cannot_ask_for_laser_sweeps():
    d = tomllib.loads((EXAMPLES / "b2902a-pm100-bench.toml").read_text())
    d["spectrum"]["method"] = "laser-sweep"
    with pytest.raises(ValueError, match=r"log on a trigger; pm0, pm1 cannot"):
        parse_bench(d, source="pm.toml")
    d["heaters"]["channels"] = [[1, 2], [3, 4]]
    with pytest.raises(ValueError, match="ambiguous"):
        parse_bench(d, source="pm.toml")


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_bench(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[heaters\nsource = 1")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_bench(bad)


def test_with_addresses_replaces_only_the_named_instruments():
    c = load_bench(EXAMPLE)
    c2 = c.with_addresses({"meter": "TCPIP::127.0.0.1::5000::SOCKET"})
    assert c2.instruments["meter"].address.endswith("5000::SOCKET")
    assert c2.instruments["heaters"].address == c.instruments["heaters"].address


def test_with_wavelengths_rewrites_the_inputs_and_keeps_everything_else(tmp_path):
    text = EXAMPLE.read_text()
    new = with_wavelengths(text, [1542.25, 1542.95, 1543.65, 1544.2])
    assert len(new.splitlines()) == len(text.splitlines())
    assert [a for a, b in zip(text.splitlines(), new.splitlines(), strict=True) if a != b] == [
        "wavelength_nm = 1542.2",
        "wavelength_nm = 1542.9",
        "wavelength_nm = 1543.6",
        "wavelength_nm = 1544.3",
    ]
    (tmp_path / "b.toml").write_text(new)
    np.testing.assert_allclose(load_bench(tmp_path / "b.toml").wavelengths_nm, [1542.25, 1542.95, 1543.65, 1544.2])
    assert "wavelength_nm = 1543.0" in new  # the [detector] wavelength is not an input's
    commented = with_wavelengths("[[inputs]]\nwavelength_nm = 1.0  # nm\n", [1550.0])
    assert commented == "[[inputs]]\nwavelength_nm = 1550.0000  # nm\n"
    with pytest.raises(ValueError, match="4 \\[\\[inputs\\]\\] tables; 3 wavelengths"):
        with_wavelengths(text, [1542.0, 1543.0, 1544.0])
    with pytest.raises(ValueError, match="increase"):
        with_wavelengths(text, [1542.0, 1541.0, 1544.0, 1545.0])
    with pytest.raises(ValueError, match="no wavelength_nm line"):
        with_wavelengths("[[inputs]]\nlaser = 'x'\n", [1550.0])
