"""Results stay bitwise equal across refactorings (golden file from tests/golden/record.py).

The closed loop's commands (``q``, ``alpha_c``, ``alpha_f``) and its decisions
(``feasible``, ``status``) come from the compiled kernels and must match bit for bit.
What numpy computes is compared to :data:`NUMPY_ROUNDING` instead: the run records'
``margin`` (evaluated afterwards by the numpy reference) and every field of
``run_batch`` (the vectorized numpy path). numpy dispatches its ufuncs and reductions to
SIMD kernels chosen by the CPU and its own version, and those round differently in the
last bits (measured: up to 4.4e-16 in ``paper_batch/q`` and 1.9e-15 m in a margin on an
AVX-512 machine with numpy 2.4.6 against the recording machine, where every compiled
field was bitwise equal).
"""

import numpy as np
import pytest
from tests.golden.record import FIELDS, GOLDEN, cases

_GOLD = np.load(GOLDEN)
_CASES = sorted({k.split("/")[0] for k in _GOLD.files})

#: Agreement of numpy-computed fields across CPUs and numpy versions (m, rad): a few
#: ulp of values of a few units, summed over a handful of operations.
NUMPY_ROUNDING = 1e-14
#: Fields computed by numpy in every case; in the numpy batch case, all of them.
NUMPY_FIELDS = ("margin",)
NUMPY_CASES = ("paper_batch",)


@pytest.fixture(scope="module")
def records():
    return dict(cases())


def test_golden_file_holds_every_case(records):
    assert sorted(records) == _CASES


@pytest.mark.parametrize("key", _CASES)
def test_bitwise_equal(records, key):
    rec = records[key]
    for f in FIELDS:
        got = np.asarray(getattr(rec, f))
        want = _GOLD[f"{key}/{f}"]
        assert got.shape == want.shape, f"{key}/{f}: shape {got.shape} != {want.shape}"
        by_numpy = f in NUMPY_FIELDS or key in NUMPY_CASES
        if by_numpy and want.dtype.kind == "f":
            assert np.array_equal(np.isnan(got), np.isnan(want)), f"{key}/{f}: NaN changed"
            err = np.max(np.abs(np.nan_to_num(got - want)), initial=0.0)
            assert err <= NUMPY_ROUNDING, f"{key}/{f} changed by {err:.3g}"
        else:
            assert np.array_equal(got, want, equal_nan=True), f"{key}/{f} changed"
