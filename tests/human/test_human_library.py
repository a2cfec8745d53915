"""Viscoelasticity library: shipped entries, validation of user files and matrices."""
import numpy as np
import pytest

from viscoarm.errors import ParameterError
from viscoarm.human import (DEFAULT_ENTRY, check_matrix, list_entries, load_viscoelasticity,
                            viscoelasticity_from_matrices)

USER = """
name = "mine"
citation = "lab measurement"
[posture]
unit = "{unit}"
q = {q}
[R]
unit = "N m/rad"
matrix = {R}
[D]
unit = "N m s/rad"
matrix = [[2.0, 0.5], [0.5, 1.5]]
"""


def write(tmp_path, R="[[10.0, 2.0], [2.0, 8.0]]", unit="deg", q="[45.0, 90.0]"):
    p = tmp_path / "mine.toml"
    p.write_text(USER.format(R=R, unit=unit, q=q))
    return p


def test_shipped_entries_listed_and_default_first_class():
    names = list_entries()
    assert DEFAULT_ENTRY in names and "typical_posture" in names
    for n in names:
        ve = load_viscoelasticity(n)
        assert ve.name == n and ve.citation
        assert ve.units == {"R": "N m/rad", "D": "N m s/rad", "posture": "rad"}
        assert np.all(np.linalg.eigvalsh(ve.R) > 0) and np.all(np.linalg.eigvalsh(ve.D) > 0)


def test_shadmehr_values_match_reference_md():
    ve = load_viscoelasticity("shadmehr1994")
    np.testing.assert_array_equal(ve.R, [[15, 6], [6, 16]])
    np.testing.assert_array_equal(ve.D, [[2.3, 0.9], [0.9, 2.4]])
    np.testing.assert_allclose(ve.posture, np.radians([45, 90]))       # stored in deg, given in rad
    assert ve.segments == dict(l1=0.33, l2=0.34, m1=1.93, m2=1.52, I1=0.0141, I2=0.0188,
                               lc1=0.165, lc2=0.19)
    assert ve.kind == "published" and "Shadmehr" in ve.citation


def test_representative_entry_is_marked_assumed():
    ve = load_viscoelasticity("typical_posture")
    assert ve.kind == "representative"
    assert ve.source.startswith("assumed from ranges")
    # midpoints of REFERENCE.md ranges, D = 0.075 s * R
    np.testing.assert_allclose(ve.R, [[15, 5], [5, 10]])
    np.testing.assert_allclose(ve.D, 0.075 * ve.R)


def test_arrays_are_read_only():
    ve = load_viscoelasticity()
    with pytest.raises(ValueError):
        ve.R[0, 0] = 1.0


def test_user_file_loads_with_rad_posture(tmp_path):
    ve = load_viscoelasticity(write(tmp_path, unit="rad", q="[0.5, 1.2]"))
    np.testing.assert_allclose(ve.posture, [0.5, 1.2])
    assert ve.name == "mine" and ve.segments is None


def test_user_file_not_positive_definite_names_eigenvalues(tmp_path):
    p = write(tmp_path, R="[[1.0, 3.0], [3.0, 1.0]]")         # eigenvalues -2, 4
    with pytest.raises(ParameterError) as exc:
        load_viscoelasticity(p)
    msg = str(exc.value)
    assert "positive definite" in msg and "eigenvalues (-2, 4)" in msg and "mine.toml" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("R, words", [
    ("[[1.0, 2.0, 3.0], [2.0, 1.0, 3.0]]", "2x2"),
    ("[[10.0, 2.0], [3.0, 8.0]]", "symmetric"),
    ("[[10.0, 2.0], [2.0, nan]]", "finite"),
    ("[[10.0, 2.0]]", "2x2"),
])
def test_user_file_bad_matrix(tmp_path, R, words):
    with pytest.raises(ParameterError, match=words):
        load_viscoelasticity(write(tmp_path, R=R))


def test_user_file_wrong_unit_and_missing_table(tmp_path):
    p = tmp_path / "u.toml"
    p.write_text('citation = "x"\n[R]\nunit = "N/m"\nmatrix = [[1.0, 0.0], [0.0, 1.0]]\n'
                 '[D]\nunit = "N m s/rad"\nmatrix = [[1.0, 0.0], [0.0, 1.0]]\n')
    with pytest.raises(ParameterError, match=r"R.unit: expected \"N m/rad\", got 'N/m'"):
        load_viscoelasticity(p)
    p.write_text('citation = "x"\n[R]\nunit = "N m/rad"\nmatrix = [[1.0, 0.0], [0.0, 1.0]]\n')
    with pytest.raises(ParameterError, match=r"missing table \[D\]"):
        load_viscoelasticity(p)


@pytest.mark.parametrize("table,line", [("R", "matix = [[1.0, 0.0], [0.0, 1.0]]"),
                                        ("D", "damping = 2.0"), ("posture", "units = \"deg\"")])
def test_unknown_key_inside_a_table_is_an_error(tmp_path, table, line):
    """A misspelt key inside [R], [D] or [posture] is named, not silently ignored."""
    text = write(tmp_path).read_text().replace(f"[{table}]\n", f"[{table}]\n{line}\n")
    p = tmp_path / "typo.toml"
    p.write_text(text)
    with pytest.raises(ParameterError, match=rf"\[{table}\] unknown key '{line.split()[0]}'"):
        load_viscoelasticity(p)


def test_unknown_entry_and_syntax_error(tmp_path):
    with pytest.raises(ParameterError, match="shadmehr1994"):
        load_viscoelasticity("no_such_entry")
    p = tmp_path / "bad.toml"
    p.write_text("R = [[1, 2]\n")
    with pytest.raises(ParameterError, match="syntax error"):
        load_viscoelasticity(p)


def test_from_matrices_validates():
    ve = viscoelasticity_from_matrices([[0.5, 0.1], [0.1, 0.2]], [[0.05, 0.0], [0.0, 0.02]],
                                       name="gains")
    assert ve.kind == "user" and ve.posture is None
    with pytest.raises(ParameterError, match=r"R of gains: expected a positive definite.*eigenvalues"):
        viscoelasticity_from_matrices([[0.1, 0.5], [0.5, 0.1]], np.eye(2), name="gains")
    with pytest.raises(ParameterError, match="D of gains: expected a symmetric"):
        viscoelasticity_from_matrices(np.eye(2), [[1.0, 0.2], [0.0, 1.0]], name="gains")
    with pytest.raises(ParameterError, match="2x2"):
        viscoelasticity_from_matrices(np.eye(3), np.eye(2), name="gains")


def test_check_matrix_symmetrises_within_tolerance():
    A = check_matrix([[2.0, 1.0 + 1e-9], [1.0, 3.0]], "A", "-")
    assert A[0, 1] == A[1, 0]
