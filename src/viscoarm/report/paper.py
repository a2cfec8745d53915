"""The paper's published numbers (section 5, Tables 3 and 4), as printed, with their known typos.

RMSE in rad (paper eq. 60). Two printed values cannot be right:

- Table 3, link 1 at C = 7: ``0.206``, ten times its neighbours (0.0214 at C = 10, 0.0200 at
  C = 1); almost certainly 0.0206 with a digit dropped.
- Table 4, SVR row: link 1 ``0.206`` (again ten times the other rows), and link 2 ``0.0174``,
  worse than no feedforward (0.0142), while the text says the SVR feedforward tracks best on
  both links and Table 3 gives 0.0188 / 0.0065 for the same controller at the chosen C = 0.1.

:data:`TABLE3` and :data:`TABLE4` hold the printed values; :data:`TABLE3_READ` and
:data:`TABLE4_READ` the readings we compare with (typos replaced, marked in :data:`TYPOS`).
"""
from __future__ import annotations

#: Paper Table 3 as printed: C -> (link 1, link 2) RMSE [rad].
TABLE3 = {100.0: (0.0263, 0.0263), 10.0: (0.0214, 0.0166), 7.0: (0.206, 0.0131),
          1.0: (0.0200, 0.0108), 0.1: (0.0188, 0.0065), 0.05: (0.0226, 0.0069),
          0.01: (0.0250, 0.0085)}
#: Paper Table 4 as printed: feedforward -> (link 1, link 2) RMSE [rad].
TABLE4 = {"none": (0.0271, 0.0142), "mechanical": (0.0273, 0.0136), "svr": (0.206, 0.0174)}
#: The C the paper chose for both links (section 5.2).
PAPER_C = (0.1, 0.1)

#: Printed values we do not take at face value: (table, row, link index) -> (reading, why).
TYPOS = {
    ("table3", 7.0, 0): (0.0206, "printed 0.206, ten times its neighbours 0.0214 (C = 10) and "
                                 "0.0200 (C = 1); read as 0.0206"),
    ("table4", "svr", 0): (0.0188, "printed 0.206, ten times the other rows; the text says SVR "
                                   "is best and Table 3 gives 0.0188 for the same controller at "
                                   "C = 0.1; read as Table 3's 0.0188"),
    ("table4", "svr", 1): (0.0065, "printed 0.0174, worse than no feedforward (0.0142), against "
                                   "the text (SVR best on both links) and Table 3 (0.0065 at "
                                   "C = 0.1); read as Table 3's 0.0065"),
}
#: The paper's claim in words (section 5.3): SVR < mechanical < none on both links.
TEXT_ORDER = ("svr", "mechanical", "none")


def printed(v: float) -> str:
    """A published RMSE as the paper prints it (4 decimals; 3 for the 0.206 typos)."""
    return f"{v:.3f}" if v >= 0.1 else f"{v:.4f}"


def _read(table: str, row, values) -> tuple:
    return tuple(TYPOS.get((table, row, j), (v,))[0] for j, v in enumerate(values))


TABLE3_READ = {c: _read("table3", c, v) for c, v in TABLE3.items()}
TABLE4_READ = {k: _read("table4", k, v) for k, v in TABLE4.items()}


def paper_table3(C: float):
    """Printed (link 1, link 2) of Table 3 at ``C``, or None if the paper has no such row."""
    for c, v in TABLE3.items():
        if abs(c - C) <= 1e-12 * max(1.0, abs(c)):
            return v
    return None


def paper_table3_read(C: float):
    """Our reading (typos replaced) of Table 3 at ``C``, or None."""
    for c, v in TABLE3_READ.items():
        if abs(c - C) <= 1e-12 * max(1.0, abs(c)):
            return v
    return None


def typo(table: str, row, link: int):
    """``(reading, why)`` if the printed value of (table, row, link) is a known typo, else None."""
    if table == "table3":
        for (t, r, j), v in TYPOS.items():
            if t == table and j == link and abs(float(r) - float(row)) < 1e-12:
                return v
        return None
    return TYPOS.get((table, row, link))


def as_json() -> dict:
    """The published tables, readings and typo notes for results.json."""
    return {
        "table3": [{"C": c, "rmse": list(v)} for c, v in TABLE3.items()],
        "table4": [{"feedforward": k, "rmse": list(v)} for k, v in TABLE4.items()],
        "table3_read": [{"C": c, "rmse": list(v)} for c, v in TABLE3_READ.items()],
        "table4_read": [{"feedforward": k, "rmse": list(v)} for k, v in TABLE4_READ.items()],
        "chosen_C": list(PAPER_C),
        "typos": [{"table": t, "row": r, "link": j + 1, "printed": (TABLE3[r] if t == "table3"
                                                                    else TABLE4[r])[j],
                   "read_as": v[0], "why": v[1]} for (t, r, j), v in TYPOS.items()],
        "text_order": list(TEXT_ORDER),
    }
