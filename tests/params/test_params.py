"""Parameters: presets, documentation of every field, validation of user TOML files."""
from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from viscoarm.errors import ParameterError
from viscoarm.params import (ArmParams, EquipmentParams, Params, assumptions, list_presets,
                             load_params, params_from_dict)


def test_presets_load_with_paper_values():
    assert set(list_presets()) >= {"paper", "flexible"}
    p = load_params("paper")
    a, eq = p.arm, p.equipment
    # Table 2 of the paper
    assert (a.rho1, a.rho2, a.L1, a.L2) == (8030.0, 8030.0, 0.2, 0.2)
    assert a.A1 == pytest.approx(127.5e-6) and a.A2 == pytest.approx(25e-6)
    assert (a.I_s, a.J_L, a.J_m) == (7.33e-6, 8.71e-9, 1.08e-6)
    assert (a.EI2, a.C1, a.B1, a.B2) == (359.0, 1.88e-5, 2.1e-3, 2.1e-3)
    assert eq.Kt == (0.38, 0.0234)
    assert p.sample_time == 0.01
    # section 3.2.3: 4096 and 1024 pulses/rev, x4 quadrature
    assert eq.encoder_counts == (16384, 4096)
    # derived quantities of REFERENCE.md section 1
    assert a.mu1 == pytest.approx(1.0238, rel=1e-4)
    assert a.m1 == pytest.approx(0.20477, rel=1e-4)
    assert a.m2 == pytest.approx(0.04015, rel=1e-4)
    assert a.J1 == pytest.approx(2.730e-3, rel=1e-3)
    assert a.J2 == pytest.approx(5.353e-4, rel=1e-3)
    assert a.S2 == pytest.approx(4.015e-3, rel=1e-3)
    f = load_params("flexible")
    assert f.arm.EI2 == 0.359 and f.name == "flexible"
    # the flexible preset differs from paper only where it says so
    diff = {k for k, v in dataclasses.asdict(f.arm).items() if getattr(a, k) != v}
    assert diff == {"EI2", "n_modes"}
    assert f.equipment == p.equipment


def _fields():
    for cls in (ArmParams, EquipmentParams):
        for f in dataclasses.fields(cls):
            yield cls, f


@pytest.mark.parametrize("cls,f", list(_fields()), ids=lambda x: getattr(x, "name", ""))
def test_every_field_documented_with_unit_and_source(cls, f):
    md = f.metadata
    assert md.get("unit"), f"{f.name}: no unit"
    assert md.get("doc") and len(md["doc"]) > 10, f"{f.name}: no description"
    src = md.get("source", "")
    assert src == "assumed" or src.startswith(("paper", "literature")), src
    # the generated numpydoc docstring shows the field, its unit and its source
    doc = cls.__doc__
    m = re.search(rf"^{f.name} : .*\[(.*)\]$\n\s+(.*)$", doc, re.M)
    assert m, f"{f.name} not in the docstring"
    assert m.group(1) == md["unit"]
    assert f"Source: {src}." in m.group(2)


def test_assumptions_lists_exactly_the_assumed_fields():
    p = load_params("paper")
    names = {a["name"] for a in assumptions(p)}
    expected = {f"{'arm' if cls is ArmParams else 'equipment'}.{f.name}"
                for cls, f in _fields() if f.metadata["source"] == "assumed"}
    assert names == expected
    # the values REFERENCE.md marks [A] are among them
    assert {"arm.m_e", "arm.I_e", "equipment.servo_gain", "equipment.current_limit",
            "equipment.da_bits", "equipment.deadzone_right", "equipment.coulomb",
            "equipment.encoder_noise"} <= names


def test_replace_checks_choice_fields():
    p = load_params("paper")
    with pytest.raises(ParameterError, match=r"equipment\.integrator: expected one of rk4, ros2, "
                                             r"exp4, got 'euler'"):
        p.replace(**{"equipment.integrator": "euler"})
    with pytest.raises(ParameterError, match=r"arm\.mode_shape: expected one of"):
        p.replace(**{"arm.mode_shape": "pinned"})
    assert p.replace(**{"equipment.integrator": "ros2"}).equipment.integrator == "ros2"


def test_dict_round_trip_and_replace():
    p = load_params("paper")
    assert params_from_dict(p.to_dict(), origin="x") == dataclasses.replace(p, name="paper")
    q = p.replace(**{"arm.EI2": 0.359, "equipment.Kt": (1.0, 2.0), "sample_time": 0.005})
    assert (q.arm.EI2, q.equipment.Kt, q.sample_time) == (0.359, (1.0, 2.0), 0.005)
    assert q.arm.L1 == p.arm.L1 and p.arm.EI2 == 359.0      # frozen original untouched
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.arm.L1 = 1.0  # type: ignore[misc]


def test_base_inheritance(tmp_path):
    f = tmp_path / "mine.toml"
    f.write_text('base = "flexible"\n[arm]\nEI2 = 1.5\n[equipment]\nservo_gain = [0.2, 0.3]\n')
    p = load_params(f)
    assert p.arm.EI2 == 1.5 and p.arm.n_modes == 2          # n_modes from flexible
    assert p.equipment.servo_gain == (0.2, 0.3)
    assert p.equipment.Kt == (0.38, 0.0234) and p.sample_time == 0.01
    # integers are accepted for float fields and become floats
    f.write_text('base = "paper"\n[arm]\nL1 = 1\n')
    assert isinstance(load_params(f).arm.L1, float)


def test_full_file_without_base(tmp_path):
    """A complete file needs no base; dropping any one field of it is an error naming it."""
    d = load_params("paper").to_dict()
    lines = [f"sample_time = {d['sample_time']}"]
    for sec in ("arm", "equipment"):
        lines.append(f"[{sec}]")
        for k, v in d[sec].items():
            lines.append(f"{k} = {v!r}".replace("'", '"'))
    f = tmp_path / "full.toml"
    f.write_text("\n".join(lines) + "\n")
    p = load_params(f)
    assert p.arm == load_params("paper").arm and p.name == "full.toml"
    g = tmp_path / "gap.toml"
    g.write_text("\n".join(ln for ln in lines if not ln.startswith("coulomb =")) + "\n")
    with pytest.raises(ParameterError, match=r"equipment\.coulomb: expected a value \[N m\]"):
        load_params(g)
    # a simulation setting added after files were written may be left out: its default is used
    old = tmp_path / "old.toml"
    old.write_text("\n".join(ln for ln in lines if not ln.startswith("integrator =")) + "\n")
    assert load_params(old).equipment.integrator == "exp4"
    h = tmp_path / "ros2.toml"
    h.write_text("\n".join(ln.replace('"exp4"', '"ros2"') for ln in lines) + "\n")
    assert load_params(h).equipment.integrator == "ros2"


BAD = {
    # name: (file text, field named, expected phrase, received value shown)
    "negative mass": ('base = "paper"\n[arm]\nm_e = -0.13\n', "arm.m_e", "a positive number",
                      "-0.13"),
    "zero length": ('base = "paper"\n[arm]\nL2 = 0\n', "arm.L2", "a positive number", "0"),
    "negative friction": ('base = "paper"\n[equipment]\ncoulomb = [0.002, -1e-4]\n',
                          "equipment.coulomb", "a number >= 0", "-0.0001"),
    "wrong type": ('base = "paper"\n[arm]\nL1 = "long"\n', "arm.L1", "a number", "'long'"),
    "bool for number": ('base = "paper"\n[arm]\nL1 = true\n', "arm.L1", "a number", "True"),
    "float for int": ('base = "paper"\n[equipment]\nda_bits = 12.5\n', "equipment.da_bits",
                      "an integer", "12.5"),
    "bad choice": ('base = "paper"\n[arm]\nmode_shape = "pinned"\n', "arm.mode_shape",
                   "one of clamped-free, clamped-mass", "'pinned'"),
    "unknown field": ('base = "paper"\n[arm]\nEI = 3.0\n', "arm.EI",
                      "a field of ArmParams (did you mean 'EI2'?)", "'EI'"),
    "unknown key": ('base = "paper"\nsampletime = 0.01\n', "sampletime",
                    "a top-level key", "'sampletime'"),
    "missing field": ("sample_time = 0.01\n[arm]\nL1 = 0.2\n[equipment]\n", "arm.rho1",
                      "a value [kg/m^3]", "missing"),
    "missing table": ("sample_time = 0.01\n[equipment]\nKt = [0.38, 0.0234]\n", "[arm]",
                      "a table", "no [arm] table"),
    "short list": ('base = "paper"\n[equipment]\nKt = [0.38]\n', "equipment.Kt",
                   "a list of 2 numbers", "[0.38]"),
    "long list": ('base = "paper"\n[equipment]\nKt = [0.38, 0.02, 0.1]\n', "equipment.Kt",
                  "a list of 2 numbers", "[0.38, 0.02, 0.1]"),
    "scalar for list": ('base = "paper"\n[equipment]\nKt = 0.38\n', "equipment.Kt",
                        "a list of 2 numbers", "0.38"),
    "bad syntax": ('base = "paper"\n[arm\nL1 = 0.2\n', "bad.toml", "a valid TOML file",
                   "syntax error"),
    "nan": ('base = "paper"\n[arm]\nL1 = nan\n', "arm.L1", "a finite number", "nan"),
    "unknown base": ('base = "papers"\n', "base", "a preset name (flexible, paper)",
                     "'papers'"),
    "file as base": ('base = "other.toml"\n', "base", "a preset name", "'other.toml'"),
    "limits crossed": ('base = "paper"\n[arm]\nq_min = [1.0, -2.6]\nq_max = [0.5, 2.6]\n',
                       "arm.q_min[0]", "< q_max[0]", "1.0"),
    "tip mass needed": ('base = "paper"\n[arm]\nmode_shape = "clamped-mass"\n',
                        "arm.tip_mass", "> 0", "0.0"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_files_rejected_with_one_line_message(tmp_path, case):
    text, field, expected, received = BAD[case]
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as info:
        load_params(f)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith("bad.toml: ")
    assert field in msg and f"expected {expected}" in msg and received in msg, msg
    assert msg.index("expected") < msg.index("got"), msg


def test_bad_preset_name_and_missing_file(tmp_path):
    with pytest.raises(ParameterError, match=r"preset: expected one of flexible, paper"):
        load_params("papr")
    with pytest.raises(ParameterError, match=r"expected an existing \.toml file"):
        load_params(tmp_path / "nope.toml")


def test_preset_name_wins_over_a_folder_of_the_same_name(tmp_path, monkeypatch):
    (tmp_path / "paper").mkdir()
    monkeypatch.chdir(tmp_path)
    assert load_params("paper").arm.EI2 == 359.0


def test_loaded_values_are_plain_python_numbers():
    p = load_params("paper")
    for cls, f in _fields():
        v = getattr(p.arm if cls is ArmParams else p.equipment, f.name)
        for x in (v if isinstance(v, tuple) else (v,)):
            assert type(x) in (float, int, str), (f.name, type(x))
            if isinstance(x, float):
                assert math.isfinite(x)
    assert isinstance(p, Params)
    assert np.asarray(p.equipment.encoder_counts).dtype.kind == "i"
