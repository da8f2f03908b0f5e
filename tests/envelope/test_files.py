"""Envelope files are checked at load: a bad one exits 2 naming the file, the key and the allowed range."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mrseat.cli import main
from mrseat.envelope.spec import drop_inputs, load_envelope, noise_seed

REPO = Path(__file__).resolve().parents[2]

GOOD_HEAD = '[envelope]\nname = "x"\nscenario = "sink-rate"\ncontroller = "ttc"\nsampling = "monte-carlo"\n'


@pytest.mark.parametrize("body, key, words", [
    (GOOD_HEAD + "samples = 4\nseed = 1\ncolour = 3\n", "envelope.colour", "unknown key"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[vary]\nv0 = { dist = \"uniform\", low = 4 }\n", "vary.v0.high",
     "missing"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[vary]\nv0 = { dist = \"normal\", mean = 8 }\n", "vary.v0.sd", "missing"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[vary]\nv0 = { dist = \"uniform\", low = 4, high = 40 }\n",
     "vary.v0.high", "(0, 30] m/s"),
    (GOOD_HEAD + "samples = 0\nseed = 1\n", "envelope.samples", "[1, 10000000]"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[vary]\nbody_mass = { dist = \"list\", values = [\"5 kg\"] }\n",
     "vary.body_mass", "[10, 300] kg"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[vary]\ndrop_height = 1.0\n", "vary.drop_height",
     "does not apply to the sink-rate"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[vary.params]\nFF_G1 = { dist = \"uniform\", low = 0, high = 99 }\n",
     "vary.params.FF_G1.high", "[0, 20]"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[set]\nNOT_A_PARAM = 1\n", "set.NOT_A_PARAM", "params.toml"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[vary]\nfield_lag = { dist = \"uniform\", low = 0.001, high = 0.003 }\n",
     "vary.field_lag", "TTC lookup table"),
    (GOOD_HEAD + "samples = 4\nseed = 1\n[vary]\nv0 = { dist = \"weibull\", low = 4, high = 5 }\n",
     "vary.v0.dist", "is not one of"),
])
def test_bad_envelope_exits_2_naming_file_key_and_range(tmp_path, capsys, body, key, words):
    path = tmp_path / "bad.toml"
    path.write_text(body)
    status = main(["envelope", "run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert status == 2
    assert str(path) in err and key in err and words in err, err
    assert not (tmp_path / "out" / "results.json").exists()


def test_zero_samples_on_the_command_line_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["envelope", "run", str(REPO / "config/envelopes/drop_tower_tolerances.toml"), "--samples", "0",
              "--out", str(tmp_path / "o")])
    assert stop.value.code == 2 and "--samples: 0 is outside [1" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["sink_rate_population", "drop_tower_tolerances"])
def test_shipped_envelopes_load_and_sample_inside_their_ranges(name):
    env = load_envelope(REPO / "config/envelopes" / f"{name}.toml")
    inputs = drop_inputs(env.with_samples(64))
    for axis in env.varied:
        values = np.array([d[axis.name] for d in inputs])
        lo = axis.low if axis.dist in ("uniform", "normal") else min(axis.values)
        hi = axis.high if axis.dist in ("uniform", "normal") else max(axis.values)
        assert np.all(values >= lo) and np.all(values <= hi), axis.name
        assert np.ptp(values) > 0, axis.name
    if name == "sink_rate_population":
        masses = np.array([d["body_mass"] for d in inputs])
        assert 54.0 < masses.min() and masses.max() < 101.2  # 120 lb .. 223 lb
        assert env.scenario == "sink-rate"


def test_a_drop_depends_on_seed_and_index_only(small_envelope):
    env = load_envelope(small_envelope(5))
    more = env.with_samples(9)
    assert drop_inputs(env) == drop_inputs(more)[:5]  # monte-carlo: drop i does not depend on the count
    assert [noise_seed(env, i) for i in range(5)] == [noise_seed(more, i) for i in range(5)]
    assert len({noise_seed(env, i) for i in range(5)}) == 5
    from dataclasses import replace
    assert drop_inputs(replace(env, seed=8)) != drop_inputs(env)


def test_grid_sampling_enumerates_the_product(tmp_path):
    path = tmp_path / "g.toml"
    path.write_text('[envelope]\nname = "g"\nscenario = "drop-tower"\ncontroller = "cslc"\nsampling = "grid"\n'
                    'seed = 1\n[vary]\npayload_mass = { dist = "list", values = ["240 lb", "340 lb"] }\n'
                    'drop_height = { dist = "grid", low = "35 in", high = "60 in", points = 3 }\n')
    env = load_envelope(path)
    assert env.samples == 6
    assert len({(d["payload_mass"], d["drop_height"]) for d in drop_inputs(env)}) == 6
