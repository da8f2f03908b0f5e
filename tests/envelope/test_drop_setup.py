"""What an envelope drop's set-up skips changes nothing: parsed TOML is reused only for the same bytes (an edited file
is parsed again, even at the same size and mtime), each caller gets its own copy, a drop's files are rewritten
when their text changes, and the sensor-bias injector gives what dataclasses.replace gave."""
from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np
import pytest

from mrseat.canmsg import SENSOR_SIGNALS, message_set
from mrseat.config import ConfigError, load
from mrseat.control import core
from mrseat.envelope import drop
from mrseat.envelope.run import drop_specs
from mrseat.envelope.spec import load_envelope


def test_an_edited_file_is_parsed_again_at_the_same_size_and_mtime(tmp_path):
    path = tmp_path / "a.toml"
    path.write_text("[s]\nseed = 11\n")
    stat = path.stat()
    assert load(path).sub("s").integer("seed", 0, 99) == 11
    path.write_text("[s]\nseed = 12\n")  # same size
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # and the same mtime
    assert load(path).sub("s").integer("seed", 0, 99) == 12


def test_each_load_gets_its_own_tables(tmp_path):
    path = tmp_path / "b.toml"
    path.write_text("[s]\nx = [1.0, 2.0]\n[s.t]\ny = 3\n")
    first = load(path)
    first.data["s"]["x"].append(9.0)
    first.data["s"]["t"]["y"] = 4
    again = load(path)
    assert again.data == {"s": {"x": [1.0, 2.0], "t": {"y": 3}}}
    assert again.file == str(path)


def test_a_bad_file_is_still_refused_every_time(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("x = = 1\n")
    for _ in range(2):  # nothing is cached for a file that does not parse
        with pytest.raises(ConfigError, match="<syntax>"):
            load(path)
    path.write_bytes(b"x = '\xe9'\n")
    with pytest.raises(ConfigError, match="not a UTF-8 text file"):
        load(path)


def test_drop_files_are_rewritten_when_their_text_changes(small_envelope):
    env = load_envelope(small_envelope(3))
    specs = drop_specs(env, "c")
    snap = drop.snapshot()
    root = drop._tree(snap)
    for spec in (specs[0], specs[1], specs[1], specs[2], specs[0]):
        drop._write_drop_files(spec, snap, root)
        for name, text in drop.drop_files(spec, snap).items():
            assert (root / name).read_text(encoding="utf-8") == text, name


def test_a_shorter_rewrite_leaves_nothing_of_the_longer_text(tmp_path):
    path = tmp_path / "d.toml"
    for text in ("seed = 123456\nx = 'é'\n", "seed = 1\n", "", "seed = 22\n"):
        drop._overwrite(path, text)
        assert path.read_bytes() == text.encode("utf-8")


def test_bias_injector_equals_dataclasses_replace(tmp_path):
    spec = drop.DropSpec(0, "drop-tower", "ttc", "c", "study", "50th-male",
                         {"load_bias": 37.25, "accel_bias": -0.75, "stroke_bias": 0.0}, 1, {})
    inject = drop._bias_injector(spec, None)
    messages = message_set(None)
    codecs = {key: messages.signal(*SENSOR_SIGNALS[key]) for key in ("load_N", "seat_accel_ms2")}
    bias = {"load_N": 37.25, "seat_accel_ms2": -0.75}
    rng = np.random.default_rng(5)
    cases = [core.Inputs(*rng.normal(0.0, [3e3, 0.1, 50.0, 2.0, 5.0, 80.0]), 7, 3, bus_voltage_V=69.5)
             for _ in range(200)]
    cases += [core.Inputs(math.nan, 0.0, math.inf, 0.0, 0.0, 0.0, 1, 0, bus_voltage_V=math.nan),
              core.Inputs(1e39, 0.0, -1e39, 0.0, 0.0, 0.0, 0, 0, bus_voltage_V=70.0)]
    for inputs in cases:
        before = {name: np.asarray(value).tobytes() for name, value in vars(inputs).items()}
        got = inject(3, inputs)
        want = replace(inputs, **{key: codecs[key].quantised(getattr(inputs, key) + b) for key, b in bias.items()})
        assert type(got) is type(want)
        for name, value in vars(want).items():
            assert type(vars(got)[name]) is type(value), name
            assert np.asarray(vars(got)[name]).tobytes() == np.asarray(value).tobytes(), name
        assert got is not inputs  # the tick's inputs untouched
        assert {name: np.asarray(value).tobytes() for name, value in vars(inputs).items()} == before
