"""mrseat.tomledit.set_keys: the values set, everything else of the file kept (comments carry sources in config/)."""
from __future__ import annotations

import tomllib

from hypothesis import given, settings, strategies as st

from mrseat.tomledit import set_keys

TEXT = """# a device
name = "built"   # kept
description = "x"

[coil]
# SPEC §1.3
resistance = "12 ohm"
inductance = "0.1 H"

[sled.high_pulse]
from_peak_g = 35.0

[[runs]]
name = "a"
"""


def test_replaces_adds_and_keeps_comments():
    out = set_keys(TEXT, "coil", {"resistance": "13.5", "field_lag": '"3 ms"'})
    data = tomllib.loads(out)
    assert data["coil"] == {"resistance": 13.5, "inductance": "0.1 H", "field_lag": "3 ms"}
    assert "# SPEC §1.3" in out and "# a device" in out and data["runs"] == [{"name": "a"}]
    top = tomllib.loads(set_keys(TEXT, None, {"name": '"other"', "new": "1"}))
    assert top["name"] == "other" and top["new"] == 1 and "new" not in top["coil"]
    dotted = tomllib.loads(set_keys(TEXT, "sled.high_pulse", {"from_peak_g": "40.0"}))
    assert dotted["sled"]["high_pulse"]["from_peak_g"] == 40.0


def test_add_false_changes_only_what_is_there():
    assert set_keys(TEXT, "missing", {"a": "1"}, add=False) == TEXT
    out = set_keys(TEXT, "coil", {"inductance": "0.2", "absent": "1"}, add=False)
    assert tomllib.loads(out)["coil"] == {"resistance": "12 ohm", "inductance": 0.2}


def test_a_missing_table_is_appended():
    out = tomllib.loads(set_keys(TEXT, "sensors", {"seed": "3"}))
    assert out["sensors"] == {"seed": 3} and out["coil"]["inductance"] == "0.1 H"


keys = st.from_regex(r"[a-z][a-z0-9_]{0,8}", fullmatch=True)


@settings(max_examples=200, deadline=None)
@given(st.dictionaries(keys, st.integers(-10**6, 10**6), max_size=5),
       st.dictionaries(keys, st.integers(-10**6, 10**6), max_size=5),
       st.sampled_from([None, "coil", "new_table"]))
def test_set_keys_is_a_dict_update(existing, update, section):
    """Whatever was there, the table reads back as the old table updated with the new values, the rest unchanged."""
    body = "".join(f"{k} = {v}\n" for k, v in existing.items())
    text = (body + "\n[coil]\n" + body + "\n[other]\nx = 1\n")
    before = tomllib.loads(text)
    after = tomllib.loads(set_keys(text, section, {k: str(v) for k, v in update.items()}))
    expected = dict(before)
    if section is None:
        expected.update(update)
    else:
        expected[section] = {**before.get(section, {}), **update}
    assert after == expected
