"""config/params.toml is refused when it is read: the one loader (mrseat.paramschema.load_params) checks every row
and raises ConfigError naming the file, the key (`[NAME] key`) and what is allowed; codegen, the mirror, the store
and the CLI all go through it, so none of them runs (or crashes) on a bad file.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from mrseat import paramschema
from mrseat.config import REPO_ROOT, ConfigError
from mrseat.paramschema import load_params

CONFIG = REPO_ROOT / "config"

GOOD = """\
[CTL_RATE_HZ]
type = "f32"
default = 2000.0
min = 500.0
max = 10000.0
unit = "Hz"
doc = "control loop rate"

[SET_TICKS]
type = "u16"
default = 40
min = 1
max = 10000
unit = "ticks"
doc = "ticks before SETTLED"

[IMP_HOLD]
type = "u8"
default = 4
min = 1
max = 50
unit = ""
doc = "consecutive ticks"
"""


def write(tmp_path: Path, text: str) -> Path:
    (tmp_path / "params.toml").write_text(text)
    return tmp_path


def refused(tmp_path: Path, old: str, new: str) -> ConfigError:
    assert old in GOOD, old
    with pytest.raises(ConfigError) as err:
        load_params(write(tmp_path, GOOD.replace(old, new, 1)))
    assert err.value.file == str(tmp_path / "params.toml")
    return err.value


def test_good_file_loads_in_order_with_values_as_written(tmp_path):
    rows = load_params(write(tmp_path, GOOD))
    assert [(p.name, p.type, p.default, p.min, p.max) for p in rows] == [
        ("CTL_RATE_HZ", "f32", 2000.0, 500.0, 10000.0), ("SET_TICKS", "u16", 40, 1, 10000),
        ("IMP_HOLD", "u8", 4, 1, 50)]
    assert isinstance(rows[1].default, int) and isinstance(rows[0].default, float)
    assert paramschema.defaults(rows) == {"CTL_RATE_HZ": np.float32(2000.0), "SET_TICKS": 40, "IMP_HOLD": 4}
    assert rows[2].unit == "" and rows[0].field == "ctl_rate_hz"


def test_the_repository_file_is_valid():
    rows = load_params(CONFIG)
    assert len(rows) == len({p.name for p in rows}) > 40


def test_unknown_key(tmp_path):
    err = refused(tmp_path, 'doc = "consecutive ticks"', 'doc = "consecutive ticks"\nscale = 2')
    assert err.key == "[IMP_HOLD] scale"
    assert "unknown key" in err.reason and "type, default, min, max, unit, doc" in err.reason


def test_missing_key(tmp_path):
    err = refused(tmp_path, "max = 50\n", "")
    assert err.key == "[IMP_HOLD] max" and "missing" in err.reason and "[0, 255]" in err.reason


def test_unknown_type(tmp_path):
    err = refused(tmp_path, 'type = "u8"', 'type = "i32"')
    assert err.key == "[IMP_HOLD] type" and "'i32' is not one of" in err.reason and "f32, u16, u8" in err.reason


def test_missing_type(tmp_path):
    err = refused(tmp_path, 'type = "u8"\n', "")
    assert err.key == "[IMP_HOLD] type" and "missing" in err.reason


def test_string_default(tmp_path):
    err = refused(tmp_path, "default = 2000.0", 'default = "2000"')
    assert err.key == "[CTL_RATE_HZ] default" and "expected a number, got '2000'" in err.reason
    assert "finite float32" in err.reason


def test_boolean_is_not_a_number(tmp_path):
    err = refused(tmp_path, "default = 4\n", "default = true\n")
    assert err.key == "[IMP_HOLD] default" and "expected a number" in err.reason


@pytest.mark.parametrize("literal", ["nan", "inf", "-inf", "1e39"])
def test_non_finite_or_beyond_float32(tmp_path, literal):
    err = refused(tmp_path, "default = 2000.0", f"default = {literal}")
    assert err.key == "[CTL_RATE_HZ] default" and "is not a finite float32" in err.reason
    assert "3.40282e+38" in err.reason


def test_nan_bound(tmp_path):
    err = refused(tmp_path, "max = 10000.0", "max = nan")
    assert err.key == "[CTL_RATE_HZ] max" and "finite float32" in err.reason


@pytest.mark.parametrize("literal", ["4.5", "4.0"])
def test_integer_type_needs_an_integer(tmp_path, literal):
    err = refused(tmp_path, "default = 4\n", f"default = {literal}\n")
    assert err.key == "[IMP_HOLD] default" and "is not an integer" in err.reason and "[0, 255]" in err.reason


def test_u8_range(tmp_path):
    err = refused(tmp_path, "max = 50", "max = 256")
    assert err.key == "[IMP_HOLD] max" and "256 is outside the u8 range [0, 255]" in err.reason
    err = refused(tmp_path, "min = 1\nmax = 50", "min = -1\nmax = 50")
    assert err.key == "[IMP_HOLD] min" and "u8 range [0, 255]" in err.reason


def test_u16_range(tmp_path):
    err = refused(tmp_path, "max = 10000\n", "max = 65536\n")
    assert err.key == "[SET_TICKS] max" and "65536 is outside the u16 range [0, 65535]" in err.reason
    assert load_params(write(tmp_path, GOOD.replace("max = 10000\n", "max = 65535\n")))[1].max == 65535


def test_min_greater_than_max(tmp_path):
    err = refused(tmp_path, "min = 500.0", "min = 20000.0")
    assert err.key == "[CTL_RATE_HZ] min" and "min 20000.0 is greater than max 10000.0" in err.reason


@pytest.mark.parametrize("default", ["60", "0"])
def test_default_outside_min_max(tmp_path, default):
    err = refused(tmp_path, "default = 4\n", f"default = {default}\n")
    assert err.key == "[IMP_HOLD] default" and "outside the allowed range [1, 50]" in err.reason


def test_float_default_outside_min_max(tmp_path):
    err = refused(tmp_path, "default = 2000.0", "default = 499.9")
    assert err.key == "[CTL_RATE_HZ] default" and "[500.0, 10000.0]" in err.reason


def test_name_longer_than_16(tmp_path):
    err = refused(tmp_path, "[IMP_HOLD]", "[IMP_HOLD_TICKS_LONG]")
    assert err.key == "[IMP_HOLD_TICKS_LONG]" and "19 characters; at most 16" in err.reason


@pytest.mark.parametrize("name", ["Imp_Hold", "IMPHOLD", "IMP_", "_IMP_HOLD", "IMPULSE_HOLD", "IMP-HOLD"])
def test_name_not_upper_snake_with_a_prefix(tmp_path, name):
    err = refused(tmp_path, "[IMP_HOLD]", f'["{name}"]')
    assert err.key == f"[{name}]" and "upper snake with a group prefix" in err.reason


def test_name_that_shadows_a_method_of_params(tmp_path):
    err = refused(tmp_path, "[IMP_HOLD]", "[AS_DICT]")
    assert err.key == "[AS_DICT]" and "reserved" in err.reason


def test_row_that_is_not_a_table(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_params(write(tmp_path, "CTL_RATE_HZ = 2000.0\n" + GOOD.split("\n\n", 1)[1]))
    assert err.value.key == "[CTL_RATE_HZ]" and "expected a table" in err.value.reason


@pytest.mark.parametrize("old, new, key", [
    ('doc = "control loop rate"', 'doc = ""', "[CTL_RATE_HZ] doc"),
    ('doc = "control loop rate"', 'doc = "rate */ int x;"', "[CTL_RATE_HZ] doc"),
    ('doc = "control loop rate"', 'doc = "two\\nlines"', "[CTL_RATE_HZ] doc"),
    ('unit = "Hz"', "unit = 1", "[CTL_RATE_HZ] unit"),
])
def test_doc_and_unit_are_one_line_strings(tmp_path, old, new, key):
    assert refused(tmp_path, old, new).key == key


def test_empty_file_and_syntax_error(tmp_path):
    with pytest.raises(ConfigError) as err:
        load_params(write(tmp_path, "# nothing\n"))
    assert err.value.key == "<file>" and "no parameters" in err.value.reason
    with pytest.raises(ConfigError) as err:
        load_params(write(tmp_path, "[CTL_RATE_HZ\n"))
    assert err.value.key == "<syntax>"
    with pytest.raises(ConfigError) as err:
        load_params(tmp_path / "absent")
    assert err.value.key == "<file>" and "not found" in err.value.reason


def test_a_rewrite_is_seen_at_once(tmp_path):
    """The loader caches on the file's bytes: a fix (or a breakage) written within the same clock tick is read."""
    assert load_params(write(tmp_path, GOOD))[2].min == 1
    with pytest.raises(ConfigError) as err:  # the same size: min 5 above the default 4
        load_params(write(tmp_path, GOOD.replace("min = 1\nmax = 50", "min = 5\nmax = 50")))
    assert err.value.key == "[IMP_HOLD] default"
    assert load_params(write(tmp_path, GOOD))[2].min == 1


# ------------------------------------------------------------------ every reader goes through the loader

BAD_DEFAULT = ("default = 2000.0", "default = nan")


@pytest.fixture
def bad_config(tmp_path) -> Path:
    """A copy of config/ whose params.toml has a NaN default for CTL_RATE_HZ."""
    config = tmp_path / "config"
    shutil.copytree(CONFIG, config)
    text = (config / "params.toml").read_text()
    start = text.index("[CTL_RATE_HZ]")
    line = text.index("default = 2000.0", start)
    (config / "params.toml").write_text(text[:line] + "default = nan" + text[line + len("default = 2000.0"):])
    return config


def assert_refused(err: ConfigError, config: Path) -> None:
    assert err.file == str(config / "params.toml") and err.key == "[CTL_RATE_HZ] default"
    assert "finite float32" in err.reason


def test_the_mirror_refuses_it(bad_config):
    from mrseat.control.params import load_defaults, load_metadata

    for reader in (load_metadata, load_defaults):
        with pytest.raises(ConfigError) as err:
            reader(bad_config)
        assert_refused(err.value, bad_config)


def test_the_store_refuses_it(bad_config):
    from mrseat.control.lut import Lut
    from mrseat.control.params import load_defaults
    from mrseat.link import store

    with pytest.raises(ConfigError) as err:
        store.store_image(load_defaults(), Lut.from_toml(), bad_config)
    assert_refused(err.value, bad_config)
    with pytest.raises(ConfigError) as err:
        store.load_store_image(b"\xff" * 64, bad_config)
    assert_refused(err.value, bad_config)


def test_codegen_refuses_it(bad_config):
    from mrseat.codegen.generate import render, render_python

    for renderer in (render, render_python):
        with pytest.raises(ConfigError) as err:
            renderer(bad_config)
        assert_refused(err.value, bad_config)


def test_the_cli_refuses_it_with_exit_2(bad_config, tmp_path, capsys):
    from mrseat.cli import main

    assert main(["codegen", "--config", str(bad_config), "--out", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err
    assert str(bad_config / "params.toml") in err and "[CTL_RATE_HZ] default" in err and "Traceback" not in err
    assert not (tmp_path / "gen").exists() or not any((tmp_path / "gen").iterdir())
    assert main(["sim", "--scenario", "drop-tower", "--mode", "firmware", "--config", str(bad_config)]) == 2
    err = capsys.readouterr().err
    assert str(bad_config / "params.toml") in err and "[CTL_RATE_HZ] default" in err and "Traceback" not in err


def test_a_parameter_list_other_than_the_generated_one_is_refused_by_the_mirror(tmp_path):
    """Valid rows, but not the fields params_gen.py was generated for: the mirror says to run codegen."""
    from mrseat.control.params import load_metadata

    with pytest.raises(ConfigError) as err:
        load_metadata(write(tmp_path, GOOD))
    assert err.value.key == "[SET_TICKS]" and "run `mrseat codegen`" in err.value.reason
