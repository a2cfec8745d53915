"""The ``[identified]`` table of a parameter file: accepted when it says what the file says,
refused (one line naming the entry) otherwise."""
from __future__ import annotations

import pytest

from viscoarm.errors import ParameterError
from viscoarm.params import load_identified, load_params, load_params_text

GOOD = """base = "paper"
name = "mine"
[arm]
m_e = 0.16
[equipment]
deadzone_right = [0.21, 0.18]
[identified]
method = "test"
notes = ["a note"]
[identified."arm.m_e"]
value = 0.16
std_error = 0.004
[identified."equipment.deadzone_right"]
value = [0.21, 0.18]
std_error = [0.003, 0.01]
[identified.voltage_level.A1]
value = 0.28
std_error = 0.001
"""


def test_a_consistent_table_loads_and_does_not_change_the_parameters(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text(GOOD)
    p = load_params(f)
    plain = load_params_text(GOOD.split("[identified]")[0], origin="plain")
    assert p.arm == plain.arm and p.equipment == plain.equipment
    t = load_identified(f)
    assert t["arm.m_e"] == {"value": 0.16, "std_error": 0.004}
    assert t["voltage_level"]["A1"]["std_error"] == 0.001
    assert load_identified("paper") == {}


@pytest.mark.parametrize("change,words", [
    (('[identified."arm.m_e"]\nvalue = 0.16', '[identified."arm.mass"]\nvalue = 0.16'),
     ["identified.arm.mass", "unknown key"]),
    (("value = 0.16\nstd_error = 0.004", "value = 0.17\nstd_error = 0.004"),
     ["identified.arm.m_e.value", "0.16", "0.17"]),
    (("std_error = 0.004", "std_error = -0.004"), ["identified.arm.m_e.std_error", ">= 0"]),
    (("std_error = [0.003, 0.01]", "std_error = [0.003]"), ["deadzone_right.std_error", "2"]),
    (("std_error = 0.004", "std_error = nan"), ["std_error", "finite"]),
    (("std_error = 0.004", 'stderr = 0.004'), ["arm.m_e", "value and std_error"]),
    (('method = "test"', "method = 3"), ["identified.method", "string"]),
    (('notes = ["a note"]', "notes = [1]"), ["identified.notes", "strings"]),
    (("[identified.voltage_level.A1]\nvalue = 0.28", "[identified.voltage_level.A1]\nvalue = 'x'"),
     ["voltage_level.A1.value", "number"]),
])
def test_an_inconsistent_table_is_a_one_line_error(tmp_path, change, words):
    old, new = change
    assert old in GOOD
    f = tmp_path / "bad.toml"
    f.write_text(GOOD.replace(old, new, 1))
    with pytest.raises(ParameterError) as exc:
        load_params(f)
    msg = str(exc.value)
    assert "\n" not in msg and "bad.toml" in msg
    for w in words:
        assert w in msg, (w, msg)
