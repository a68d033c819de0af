"""The fast reading of long CSV files gives what the cell-by-cell reading gives."""
import math

import numpy as np
from hypothesis import given, settings, strategies as st

from seatforce.readers.csv import read_table


cell = st.one_of(st.floats(allow_nan=False, allow_infinity=False, width=32).map(repr), st.just(""),
                 st.just("nan"), st.just(" NaN "), st.integers(-10**6, 10**6).map(str))


@settings(max_examples=60, deadline=None)
@given(rows=st.lists(st.lists(cell, min_size=2, max_size=2), min_size=1, max_size=30))
def test_numbers_and_missing_cells(tmp_path_factory, rows):
    p = tmp_path_factory.mktemp("csv") / "a.csv"
    p.write_text("time,a,b\n" + "".join(f"{i},{a},{b}\n" for i, (a, b) in enumerate(rows)))
    t = read_table(p, allowed=lambda h: True)
    want = np.array([[math.nan if v.strip() in ("", "nan", "NaN") else float(v) for v in r] for r in rows])
    np.testing.assert_array_equal(t.columns["a"], want[:, 0])
    np.testing.assert_array_equal(t.columns["b"], want[:, 1])
    np.testing.assert_array_equal(t.time, np.arange(len(rows)))


@settings(max_examples=60, deadline=None)
@given(values=st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=1, max_size=200))
def test_written_numbers_are_ten_digits_and_missing_is_empty(values):
    """format_rows against an independent rendering: numpy's %.10g per element, empty for NaN and inf,
    %.17g where 10 digits would round past the largest float; and every field reads back within 10 digits."""
    from seatforce.writers.csv import format_rows
    a = np.array(values, float)
    lines = format_rows({"x": a, "y": -a})
    for line, v in zip(lines, a):
        x, y = line.rstrip("\n").split(",")
        if not np.isfinite(v):
            assert x == y == ""
            continue
        ref = np.char.mod("%.10g" if abs(v) <= 1.7976931e308 else "%.17g", v).item()
        assert x == ref
        assert math.isclose(float(x), v, rel_tol=1e-9) and math.isclose(float(y), -v, rel_tol=1e-9)
