"""`mrseat sim --mode firmware --fault TABLE`: one hardware fault of analysis/hardware.py with the keys and units of
an envelope's [faults.NAME] (config/scenarios/faults.toml), checked by the same validator (exit 2 naming the
flag, the key and the range), refused with --impl native and in ideal mode before anything runs; the JSON gains
the fault it ran, placed from the impact tick as the campaign's window_of places it."""
from __future__ import annotations

import json
import math
from dataclasses import replace

import pytest

from mrseat.analysis.firmware import impact_tick, prepare, simulate_firmware
from mrseat.analysis.hardware import FaultDef, HardwareFault, ticks_after_impact
from mrseat.cli import main
from mrseat.cli.errors import UsageError
from mrseat.cli.sim import fault_option
from mrseat.config import REPO_ROOT, ConfigError
from mrseat.control.core import FAULT_BITS
from mrseat.envelope.spec import load_envelope
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.scenarios import InputError, build
from mrseat.results import SIM_JSON_KEYS

# a rigid 240 lb payload from 30 in: a short drop
DROP = ["sim", "--scenario", "drop-tower", "--payload-mass", "108.86", "--drop-height", "0.762", "--controller", "ttc",
        "--mode", "firmware"]


def run_cli(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# (table, key, words of the reason): every one refused by --fault and, as a [faults.NAME] table, by the envelope
BAD = [
    ('kind = "lost-frames"', "kind", "is not a hardware fault"),
    ('kind = "coil-open", to = 0.5', "to", "belongs to a supply-sag fault"),
    ('kind = "supply-sag", to = 1.5', "to", "outside the allowed range [0, 1]"),
    ('kind = "supply-sag"', "to", "missing"),
    ('kind = "supply-sag", to = 0.4, ramp = "20 s"', "ramp", "[0, 10]"),
    ('kind = "coil-open", start = "11 s"', "start", "[-10, 10]"),
    ('kind = "coil-open", duration = "0 s"', "duration", "(0, 10]"),
    ('kind = "coil-short", r_short = "0 ohm"', "r_short", "(0, 1000]"),
    ('kind = "coil-short", r_short = "5 V"', "r_short", "is not a resistance"),
    ('kind = "coil-open", colour = 1', "colour", "unknown key"),
    ('kind = "sensor-drift"', "scale", "needs a scale error"),
    ('kind = "sensor-drift", offset = 0.03', "reference", "a nonzero offset is a load-cell drift"),
    ('kind = "sensor-drift", signal = "accel", scale = 0.1', "signal", "is not one of"),
    ('kind = "sensor-drift", scale = 0.9', "scale", "[-0.5, 0.5]"),
]


@pytest.mark.parametrize("table, key, words", BAD)
def test_a_bad_fault_exits_2_naming_the_flag_key_and_range(capsys, table, key, words):
    code, out, err = run_cli(capsys, *DROP, "--fault", table, "--json")
    assert code == 2 and out == ""
    assert "--fault" in err and f"key {key!r}" in err and words in err, err
    assert "Traceback" not in err


@pytest.mark.parametrize("table, key, words", BAD)
def test_the_envelope_refuses_the_same_table_for_the_same_reason(tmp_path, capsys, table, key, words):
    """One validator: the reason --fault gives is the envelope's for the same [faults.NAME] table."""
    path = tmp_path / "bad.toml"
    path.write_text('[envelope]\nname = "f"\nscenario = "drop-tower"\ncontroller = "ttc"\nsampling = "grid"\n'
                    f'[faults.x]\n{table.replace(", ", chr(10))}\n'
                    '[vary]\nfault = { dist = "list", values = ["none", "x"] }\n')
    with pytest.raises(ConfigError) as caught:
        load_envelope(path)
    assert caught.value.key == f"faults.x.{key}"
    assert words in caught.value.reason
    code, _, err = run_cli(capsys, *DROP, "--fault", table)
    assert code == 2 and caught.value.reason.split(" (or ")[0] in err, (caught.value.reason, err)


@pytest.mark.parametrize("argv, words", [
    (["--impl", "native"], "--impl native cannot run --fault"),
    (["--mode", "ideal"], "--fault applies to --mode firmware only"),
])
def test_native_and_ideal_mode_are_refused_up_front(capsys, tmp_path, argv, words):
    plot = tmp_path / "p.png"
    code, out, err = run_cli(capsys, *DROP, *argv, "--fault", 'kind = "coil-open"', "--plot", str(plot))
    assert code == 2 and out == "" and words in err and not plot.exists()


@pytest.mark.parametrize("text", ["kind = ", "{ kind = \"coil-open\"", "[1, 2]", "kind = \"coil-open\"\nstart = 0"])
def test_a_fault_that_is_not_an_inline_table_says_what_is_expected(capsys, text):
    code, _, err = run_cli(capsys, *DROP, "--fault", text)
    assert code == 2 and "--fault" in err and "inline" in err and "kind" in err, err


def test_a_coil_open_runs_as_the_campaign_places_it(capsys):
    """The JSON gains the fault as written and its model; the run is simulate_firmware with the HardwareFault the
    campaign's window_of makes (impact tick + round(start / tick)), bit for bit."""
    code, out, _ = run_cli(capsys, *DROP, "--fault", '{ kind = "coil-open", start = "10 ms" }', "--json")
    assert code == 4  # the firmware ends in FAULT: the outcome rule's status
    record = json.loads(out)
    for key in SIM_JSON_KEYS:
        assert key in record, key
    assert record["fault"] == {"kind": "coil-open", "start_s": 0.01, "duration_s": None,
                               "table": '{ kind = "coil-open", start = "0.01 s" }'}
    assert record["fault_codes"] & FAULT_BITS["COIL_OPEN"] and record["final_mode"] == "FAULT"

    settings = load_step_settings()
    scenario = build("drop-tower", {"payload_mass": 108.86, "drop_height": 0.762})
    fw, params, _ = prepare(scenario, "ttc", settings)
    tick_s = 1.0 / float(params.ctl_rate_hz)
    first = impact_tick(fw, tick_s) + round(0.01 / tick_s)
    _, _, by_hand = simulate_firmware(scenario, "ttc", "c", settings,
                                      hardware=HardwareFault("coil-open", first, math.inf, tick_s))
    assert record["hardware"]["first_tick"] == first and record["hardware"]["onset_tick"] == first
    by_hand = json.loads(json.dumps(by_hand, default=float))
    for key in ("stroke_m", "pelvis_peak_g", "peak_stroking_load_N", "end_stop_impact", "fault_codes",
                "impact_detected_after_s", "v0_estimate_m_s", "energy_absorbed_J"):
        assert record[key] == by_hand[key], key


def test_a_run_without_a_fault_says_none_and_keeps_its_keys(capsys):
    code, out, _ = run_cli(capsys, *DROP, "--json")
    record = json.loads(out)
    assert code == 0 and record["fault"] is None and "hardware" not in record
    for key in SIM_JSON_KEYS:
        assert key in record, key


def test_the_summary_names_the_injected_fault(capsys):
    code, out, _ = run_cli(capsys, *DROP, "--impl", "python", "--fault",
                           'kind = "supply-sag", to = 0.4, ramp = "5 ms", start = "5 ms", duration = "50 ms"')
    assert code == 0
    assert "injected fault: supply-sag from 5.0 ms after the impact for 50.0 ms" in out
    assert "SUPPLY" in out


@pytest.mark.parametrize("duration_s, ticks", [(0.2e-3, 1), (0.25e-3, 1), (0.76e-3, 2), (5e-3, 10)])
def test_a_fault_shorter_than_a_tick_still_acts_on_one(duration_s, ticks):
    """A duration is accepted as > 0: one shorter than half a tick must not be an empty window (a fault the
    record says was injected and that never acted); the campaign's window_of puts it the same way."""
    from mrseat_hil.faults import window_of

    hardware = FaultDef("x", "coil-open", start_s=1e-3, duration_s=duration_s).hardware(100, 5e-4)
    assert (hardware.first_tick, hardware.end_tick) == (102, 102 + ticks)
    window = window_of(type("F", (), {"start_s": 1e-3, "duration_s": duration_s})(), 100, 5e-4)
    assert (window.first_tick, window.end_tick) == (hardware.first_tick, hardware.end_tick)


# ---------------------------------------------------------------------------------------------------------------
# A fault must be able to act: a run lasts from its first tick (the pre-impact time) to at most max_duration after
# the impact (config/plant.toml, 1 s); a start at or past that, or a window that closes before the first tick, is
# refused (exit 2 naming --fault, the key and the range), never run as an empty `hardware` record.

@pytest.mark.parametrize("start", ["5 s", "1 s", "1000 ms"])
def test_a_start_past_the_end_of_every_run_exits_2_with_the_allowed_range(capsys, start):
    code, out, err = run_cli(capsys, *DROP, "--fault", f'kind = "coil-open", start = "{start}"', "--json")
    assert code == 2 and out == "" and "Traceback" not in err
    assert "--fault: key 'start'" in err and "never act" in err, err
    assert "max_duration = 1 s" in err and "allowed [-10, 1) s from the impact" in err and "config/plant.toml" in err


def test_a_start_before_the_end_is_accepted_and_the_bound_follows_the_configs_plant_toml(tmp_path):
    assert fault_option('kind = "coil-open", start = "0.9 s"').start_s == 0.9
    tree = tmp_path / "cfg"
    tree.mkdir()
    text = (REPO_ROOT / "config" / "plant.toml").read_text()
    (tree / "plant.toml").write_text(text.replace('max_duration = "1.0 s"', 'max_duration = "2 s"'))
    assert fault_option('kind = "coil-open", start = "1.5 s"', tree).run_end_s == 2.0
    (tree / "plant.toml").write_text(text.replace('max_duration = "1.0 s"', 'max_duration = "0.5 s"'))
    with pytest.raises(UsageError) as caught:
        fault_option('kind = "coil-open", start = "0.6 s"', tree)
    assert "allowed [-10, 0.5) s" in str(caught.value) and str(tree / "plant.toml") in str(caught.value)


def test_a_window_that_closes_before_the_runs_first_tick_exits_2(capsys):
    """sink-rate starts its run 30 ms before the impact (firmware_mode.toml pre_impact): a fault from -2 s for 1 s
    is over before it; without a duration, -2 s is the campaign's "from the start of the run" and acts at tick 0."""
    sink = ["sim", "--scenario", "sink-rate", "--v0", "4", "--payload-mass", "108.86", "--controller", "ttc",
            "--mode", "firmware"]
    code, out, err = run_cli(capsys, *sink, "--fault", 'kind = "coil-open", start = "-2 s", duration = "1 s"')
    assert code == 2 and out == "" and "--fault: key 'duration'" in err and "never act" in err, err
    assert "0.03 s before the impact" in err and "must end after -0.03 s from the impact" in err
    early = FaultDef("--fault", "coil-open", start_s=-2.0).hardware(60, 5e-4)
    assert early.first_tick == 0 and math.isinf(early.end_tick)


def test_the_last_tick_bound_is_run_loops_own(capsys):
    """FaultDef.hardware refuses exactly the starts that fall past run_loop's last tick: in a run cut 10 ms after
    the impact, a fault on the last tick acts (its onset is recorded) and one a tick later is refused."""
    settings = load_step_settings()
    scenario = build("drop-tower", {"payload_mass": 108.86, "drop_height": 0.762})
    end_s = 0.01
    _, trace, _ = simulate_firmware(scenario, "ttc", "c", settings, max_after_impact_s=end_s)
    ticks = len(trace.tick_t_s) - trace.impact_tick  # ticks from the impact tick on, as run_loop ran them
    tick_s = float(trace.tick_t_s[1] - trace.tick_t_s[0])
    assert ticks == ticks_after_impact(end_s, tick_s) == 20
    last = FaultDef("--fault", "coil-open", start_s=(ticks - 1) * tick_s, run_end_s=end_s)
    _, _, record = simulate_firmware(scenario, "ttc", "c", settings, max_after_impact_s=end_s, fault=last)
    assert record["hardware"]["onset_tick"] == trace.impact_tick + ticks - 1
    with pytest.raises(InputError, match=r"key 'start'.*past the run's last one \(19,.*never act"):
        replace(last, start_s=ticks * tick_s).hardware(trace.impact_tick, tick_s)
    assert replace(last, start_s=(ticks - 0.6) * tick_s).hardware(trace.impact_tick, tick_s).first_tick == \
        trace.impact_tick + ticks - 1


def test_a_run_cut_short_bounds_its_fault_by_its_own_end():
    """A fault read against plant.toml (run_end_s = max_duration, 1 s) in a run that stops 10 ms after the impact
    (max_after_impact_s): a start past that run's last tick is refused as never acting, naming the run's limit,
    not run as an empty hardware record; one on its last tick acts."""
    settings = load_step_settings()
    scenario = build("drop-tower", {"payload_mass": 108.86, "drop_height": 0.762})
    fault = FaultDef("--fault", "coil-open", start_s=0.02, run_end_s=settings.max_duration_s)
    with pytest.raises(InputError, match=r"key 'start'.*this run stops 0.01 s after the impact.*never act"):
        simulate_firmware(scenario, "ttc", "c", settings, max_after_impact_s=0.01, fault=fault)
    _, trace, record = simulate_firmware(scenario, "ttc", "c", settings, max_after_impact_s=0.01,
                                         fault=replace(fault, start_s=0.0095))
    assert record["hardware"]["onset_tick"] == len(trace.tick_t_s) - 1  # the run's last tick
