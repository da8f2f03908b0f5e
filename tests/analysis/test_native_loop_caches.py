"""What the native loop's set-up reuses between drops (issue 16: the Python around the one C call) gives what
building it afresh gives: the sensor model read again when its file changes (keyed by os.stat), configured's
structs fresh and equal to an uncached build (and not cached for a -0.0), a force law packed by value the same bytes
as by identity, the masses and link rows of the pack the values SeatSystem has. And a drop with every cache warm is
the drop with every cache cleared, tick for tick."""
from __future__ import annotations

import ctypes
import os
import shutil
from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from mrseat.analysis import native_loop
from mrseat.analysis.firmware import prepare
from mrseat.config import REPO_ROOT
from mrseat.control import cimpl
from mrseat.physics import native
from mrseat.physics.integrate import load_step_settings
from mrseat.physics.occupant import LAWS, scaled
from mrseat.physics.scenarios import build

SINK = ("sink-rate", {"v0": 7.5, "occupant": "50th-male"}, "ttc")


@pytest.fixture(scope="module")
def settings():
    return load_step_settings()


def _equal(a, b) -> bool:
    return (np.array_equal(a.t_s, b.t_s) and all(np.array_equal(a.signals[k], b.signals[k]) for k in a.signals)
            and all(np.array_equal(a.ticks[k], b.ticks[k], equal_nan=True) for k in a.ticks))


def _run(settings, name=SINK[0], inputs=SINK[1], controller=SINK[2], config=None):
    fw, params, lut = prepare(build(name, inputs), controller, settings)
    return native_loop.run(fw, params, lut, settings, 1.0 / float(params.ctl_rate_hz), config=config)


def test_an_edited_sensor_model_is_read_again(tmp_path, settings):
    config = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", config)
    path = config / "controller" / "firmware_mode.toml"
    first = native_loop._sensor_model(config)
    assert native_loop._sensor_model(config) is first  # unchanged file: the cached model
    text = path.read_text()
    assert 'load_noise = "20 N"' in text
    path.write_text(text.replace('load_noise = "20 N"', 'load_noise = "30 N"'))  # the same size
    stat = os.stat(path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))  # a new mtime even on a coarse clock
    second = native_loop._sensor_model(config)
    assert second is not first and second.load_noise_N == 30.0 and first.load_noise_N == 20.0


def test_a_sensor_model_edited_within_one_mtime_tick_is_read_again(tmp_path, settings):
    """An in-place edit of the same size that leaves os.stat as it was (the file's clock ticks coarsely: a few ms
    on Linux, 2 s on FAT): the file was modified about when it was read, so its bytes are compared. The mtime is set
    an hour ahead so that "about when it was read" does not depend on how fast the test runs."""
    import time

    config = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", config)
    path = config / "controller" / "firmware_mode.toml"
    stamp_ns = time.time_ns() + 3600 * 10**9
    os.utime(path, ns=(stamp_ns, stamp_ns))
    first = native_loop._sensor_model(config)
    assert native_loop._sensor_model(config) is first  # unchanged bytes: still the cached model
    before = os.stat(path)
    path.write_text(path.read_text().replace('load_noise = "20 N"', 'load_noise = "30 N"'))  # the same size
    os.utime(path, ns=(stamp_ns, stamp_ns))  # the same tick of the file's clock
    after = os.stat(path)
    assert (after.st_mtime_ns, after.st_size, after.st_ino) == (before.st_mtime_ns, before.st_size, before.st_ino)
    second = native_loop._sensor_model(config)
    assert second.load_noise_N == 30.0 and first.load_noise_N == 20.0


def test_a_changed_sensor_model_changes_the_drop(tmp_path, settings):
    config = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", config)
    path = config / "controller" / "firmware_mode.toml"
    before = _run(settings, config=config)
    model = native_loop._sensor_model(config)
    lines = path.read_text().splitlines()
    # the seed line rewritten: another noise draw
    seeds = [i for i, line in enumerate(lines) if line.strip().startswith("seed")]
    assert seeds, "firmware_mode.toml has a [sensors] seed"
    lines[seeds[0]] = f"seed = {int(model.seed) + 1}"
    path.write_text("\n".join(lines) + "\n")
    stat = os.stat(path)
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))
    after = _run(settings, config=config)
    assert native_loop._sensor_model(config).seed == model.seed + 1
    assert not np.array_equal(before.ticks["load_N"], after.ticks["load_N"])


def test_a_missing_sensor_model_names_the_file(tmp_path):
    from mrseat.config import ConfigError

    config = tmp_path / "config"
    shutil.copytree(REPO_ROOT / "config", config)
    (config / "controller" / "firmware_mode.toml").unlink()
    with pytest.raises((ConfigError, OSError)) as info:
        native_loop._sensor_model(config)
    assert "firmware_mode.toml" in str(info.value)


def _uncached(lib, values, lut, crc):
    cimpl._CONFIGURED.clear()
    params, table, _, code = cimpl.configured(lib, values, lut, crc)
    cimpl._CONFIGURED.clear()
    return bytes(params), bytes(table), code


def test_configured_structs_are_fresh_and_equal_to_an_uncached_build(settings):
    lib = native_loop.library()
    _, params, lut = prepare(build(*SINK[:2]), SINK[2], settings)
    values = {k.upper(): v for k, v in params.as_dict().items()}
    reference = _uncached(lib, values, lut, None)
    first = cimpl.configured(lib, values, lut, None)
    second = cimpl.configured(lib, values, lut, None)
    assert (bytes(second[0]), bytes(second[1]), second[3]) == reference
    assert first[0] is not second[0] and first[1] is not second[1]
    assert ctypes.addressof(second[2].contents) == ctypes.addressof(second[1])
    first[0].ff_g1 = 123.0  # the caller's struct is its own: the next call is not changed by it
    assert bytes(cimpl.configured(lib, values, lut, None)[0]) == reference[0]
    # another value, another struct and CRC; a given CRC is the CRC
    other = dict(values, FF_G1=float(values["FF_G1"]) * 1.5)
    changed = cimpl.configured(lib, other, lut, None)
    assert (bytes(changed[0]), changed[3]) == _uncached(lib, other, lut, None)[::2]
    assert changed[3] != reference[2]
    assert cimpl.configured(lib, values, lut, 0x1234)[3] == 0x1234


def test_configured_does_not_take_minus_zero_for_zero(settings):
    lib = native_loop.library()
    _, _, lut = prepare(build(*SINK[:2]), SINK[2], settings)
    zero = [name for name, kind in cimpl.PARAM_FIELDS if kind == "f32"][0].upper()
    plus = cimpl.configured(lib, {zero: 0.0}, lut, None)
    assert cimpl._CONFIGURED  # kept
    minus = cimpl.configured(lib, {zero: -0.0}, lut, None)
    assert bytes(plus[0]) != bytes(minus[0])  # float32 -0.0 is another bit pattern
    assert bytes(minus[0]) == _uncached(lib, {zero: -0.0}, lut, None)[0]
    # equal values of other types are one entry and one struct (what _set_param makes of them)
    assert bytes(cimpl.configured(lib, {zero: np.float32(0.5)}, lut, None)[0]) == \
        bytes(cimpl.configured(lib, {zero: 0.5}, lut, None)[0])


def test_configured_still_refuses_bad_values():
    lib = native_loop.library()
    with pytest.raises(KeyError):
        cimpl.configured(lib, {"NO_SUCH_PARAMETER": 1.0}, None, None)
    with pytest.raises(KeyError):  # not remembered as good the second time either
        cimpl.configured(lib, {"NO_SUCH_PARAMETER": 1.0}, None, None)


def test_a_law_packed_by_value_is_the_law_packed_afresh():
    first, second = build(*SINK[:2]).system, build(*SINK[:2]).system
    assert first.device.law is not second.device.law and first.device.law == second.device.law
    native._LAWS.clear()
    native._LAWS_BY_VALUE.clear()
    fresh = native.CPlant()
    native._pack_force_law(fresh, second.device.law, [])
    native._force_law(native.CPlant(), first.device.law, [])
    by_value = native.CPlant()
    native._force_law(by_value, second.device.law, [])  # found by value: first's entry
    for name in native._LAW_FIELDS:
        got, want = getattr(by_value, name), getattr(fresh, name)
        if name in ("viscous_speed", "viscous_force"):  # pointers to equal tables
            n = fresh.viscous_n
            assert np.array_equal(np.ctypeslib.as_array(got, (n,)), np.ctypeslib.as_array(want, (n,))), name
        elif isinstance(want, ctypes.Array):
            assert list(got) == list(want), name
        else:
            assert got == want, name
    # another device's law is not taken for it
    law: Any = second.device.law  # a TabulatedViscous
    other = replace(law, speed_step_m_s=law.speed_step_m_s * 2)
    packed = native.CPlant()
    native._force_law(packed, other, [])
    assert packed.viscous_step == other.speed_step_m_s != fresh.viscous_step


@pytest.mark.parametrize("body_mass_kg", [None, 61.3, (58.0, 97.0)])
def test_pack_masses_and_link_rows_are_the_systems(body_mass_kg):
    system = build(*SINK[:2]).system
    if body_mass_kg is not None:
        occupant = scaled(system.occupant, np.asarray(body_mass_kg, dtype=float))
        system = replace(system, occupant=occupant)
    masses = np.asarray(system.masses_kg, dtype=float)
    drops = range(masses.shape[1])
    for drop in drops:
        c = native._pack_without_pulse(system, drop if masses.shape[1] > 1 else None)
        assert list(c.mass_kg[:system.n_bodies]) == masses[:, drop].tolist()
        link = 0
        for group in system.occupant.groups:
            for row in range(len(group.upper)):
                for j, name in enumerate(LAWS[group.law].params):
                    value = np.asarray(group.params[name], dtype=float)
                    want = value[row] if value.ndim == 1 else value[drop, row]
                    assert c.link_param[link][j] == want, (group.law, name)
                link += 1
        assert c.n_links == link


def test_warm_caches_drop_equals_cold_caches_drop(settings):
    warm = _run(settings)
    again = _run(settings)
    for cache in (native_loop._SENSOR_MODELS, native_loop._SENSOR_PATHS, native_loop._SETUPS, native_loop._SIGNALS,
                  native_loop._NOISE, cimpl._CONFIGURED, native._LAWS, native._LAWS_BY_VALUE, native._PACKS):
        cache.clear()
    cold = _run(settings)
    assert _equal(warm, again) and _equal(warm, cold)


def test_a_law_with_a_field_hidden_from_its_comparison_is_not_cached_by_value():
    """Equal laws share a packed entry only when == sees all of them, nested dataclasses included: a field with
    compare=False at any depth (the pack might read it) leaves the law to its identity."""
    from dataclasses import dataclass, field

    @dataclass(frozen=True)
    class Inner:
        a: float
        hidden: float = field(default=0.0, compare=False)

    @dataclass(frozen=True)
    class Open:
        a: float

    @dataclass(frozen=True)
    class Law:
        inner: Any
        parts: tuple = ()

    assert native._law_value_key(Law(Open(1.0), (Open(2.0),))) is not None
    assert native._law_value_key(Law(Inner(1.0))) is None  # nested
    assert native._law_value_key(Law(Open(1.0), (Inner(2.0),))) is None  # inside a tuple
    assert native._law_value_key(Inner(1.0)) is None  # at the top
    assert native._law_value_key(Law(np.zeros(2))) is None  # unhashable
    assert native._law_value_key(object()) is None  # not a dataclass
