"""Parsing of user CSV files with named numeric columns (trajectories, voltage profiles).

Each failure is an :class:`~viscoarm.errors.InputFileError` naming the file, the row (counted
from 1 after the header) and the column, what was expected and what was found.
"""
from __future__ import annotations

import math

import numpy as np

from .errors import InputFileError, expect


def numeric_columns(rows, columns, *, what: str, cell_prefix: str, header_hint: str,
                    columns_hint: str, units: dict | None = None) -> np.ndarray:
    """Values of ``columns`` (in that order) from CSV ``rows`` whose first row is the header.

    Parameters
    ----------
    rows : list of list of str
        The CSV rows, blank rows already removed; the header first (case and spaces ignored).
    columns : sequence of str
        Required column names; other columns are ignored.
    what : str
        The file as named in empty-file and header errors (e.g. ``"trajectory file x.csv"``).
    cell_prefix : str
        The file as named in cell errors (``"<cell_prefix> row 3 column t: ..."``).
    header_hint, columns_hint : str
        What an empty file and a bad header should have had.
    units : dict, optional
        Unit per column, shown in "expected a number [unit]" messages.

    Returns
    -------
    ndarray, shape (m, len(columns))
        Finite floats, one row per data row.
    """
    expect(len(rows) >= 1, what, header_hint, "an empty file", InputFileError)
    header = [c.strip().lower() for c in rows[0]]
    expect(all(c in header for c in columns), f"{what} header", columns_hint,
           ",".join(rows[0]), InputFileError)
    idx = [header.index(c) for c in columns]
    data = np.empty((len(rows) - 1, len(columns)))
    for i, row in enumerate(rows[1:], start=1):
        for j, (col, ci) in enumerate(zip(columns, idx)):
            where = f"{cell_prefix} row {i} column {col}"
            cell = row[ci].strip() if ci < len(row) else ""
            try:
                x = float(cell)
            except ValueError:
                unit = f" [{units[col]}]" if units else ""
                raise InputFileError(f"{where}: expected a number{unit}, got {cell!r}") from None
            expect(math.isfinite(x), where, "a finite number (no NaN or inf)", cell,
                   InputFileError)
            data[i - 1, j] = x
    return data
