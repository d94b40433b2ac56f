"""The core's resampling by area (_core.resample_by_area, which levels._resample_rows calls) against the
numpy formula it replaced, bit for bit, on random overviews with nodata and on the taps levels._taps
gives; and its contract: arrays of the right kind, indices within the values."""
import numpy as np
import pytest

from perspective_relief import _core, levels


def numpy_resample_rows(values: np.ndarray, first: int, c0: int, rows: tuple, columns: tuple) -> np.ndarray:
    """Nodes of level rows by columns, each axis its taps (first cell, lengths, the taps that cover
    anything in the level), from overview `values` (rows from `first`, columns from `c0`):
    sum(length x value) / sum(length) over the cells that hold a height, columns first, in float32 (the
    level's type; a node sums two to nine terms); NaN where none does. A node's value depends on its
    taps alone, its sums taken in the same order whichever nodes are computed with it (the weights' sums
    too, with or without nodata among the values), so it is the same in any read."""
    row_cell, row_len, row_taps = rows
    col_cell, col_len, col_taps = columns
    r0 = int(row_cell.min()) - first
    r1 = min(values.shape[0], int(row_cell.max()) - first + row_len.shape[1])
    block = values[r0:r1]
    known = np.isfinite(block)
    gaps = not known.all()
    if gaps:
        block = np.where(known, block, np.float32(0.0))
    col_len, row_len = col_len.astype(np.float32), row_len.astype(np.float32)
    last_col, last_row = values.shape[1] - 1, r1 - r0 - 1
    num = den = None
    part = np.empty((r1 - r0, len(col_cell)), dtype=np.float32)
    for t in col_taps:
        index = np.minimum(col_cell - c0 + t, last_col)
        np.take(block, index, axis=1, out=part)
        part *= col_len[:, t]
        num = part.copy() if num is None else np.add(num, part, out=num)
        weights = known[:, index] * col_len[:, t] if gaps else col_len[:, t]  # a row of them, without nodata
        den = weights if den is None else den + weights
    total = weight = None
    part = np.empty((len(row_cell), len(col_cell)), dtype=np.float32)
    for t in row_taps:
        index = np.minimum(row_cell - first - r0 + t, last_row)
        np.take(num, index, axis=0, out=part)
        part *= row_len[:, t, None]
        total = part.copy() if total is None else np.add(total, part, out=total)
        weights = (den[index] if gaps else den[None, :]) * row_len[:, t, None]
        weight = weights if weight is None else np.add(weight, weights, out=weight)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(weight > 0.0, total / weight, np.float32(np.nan))


@pytest.mark.parametrize("seed", range(6))
def test_the_core_resamples_as_the_numpy_formula_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    dem_cells, k = 1000 + 37 * seed, 1 + seed % 3
    size = 1 << k
    overview_cells = -(-dem_cells // size) + seed % 2  # rounded up, as GDAL sizes them, or one more
    values = (rng.normal(500.0, 200.0, (60, 90)) * (1.0 - 2.0 * (seed % 2))).astype(np.float32)
    if seed % 3:
        values[rng.random(values.shape) < 0.1] = np.nan
        values[5, :] = np.nan  # a row of nodata
    first_row, first_col = 40 + 8 * seed, 100 + 12 * seed  # DEM cells of the first node
    rows, cols = 20, 30
    row_cell, row_len = levels._taps(first_row, rows, size, dem_cells, overview_cells)
    col_cell, col_len = levels._taps(first_col, cols, size, dem_cells, overview_cells)
    first, c0 = int(row_cell.min()), int(col_cell.min())
    row_taps = [t for t in range(row_len.shape[1]) if row_len[:, t].any()]
    col_taps = [t for t in range(col_len.shape[1]) if col_len[:, t].any()]
    block = values[:int(row_cell.max()) - first + row_len.shape[1], :int(col_cell.max()) - c0 + col_len.shape[1]]
    block = np.ascontiguousarray(block)
    args = (block, first, c0, (row_cell, row_len, row_taps), (col_cell, col_len, col_taps))
    expected = numpy_resample_rows(*args)
    got = levels._resample_rows(*args)
    assert got.dtype == np.float32 and got.shape == (rows, cols)
    assert got.tobytes() == expected.tobytes()
    part = levels._resample_rows(block, first, c0, (row_cell[3:9], row_len[3:9], row_taps),
                                 (col_cell[4:17], col_len[4:17], col_taps))
    assert part.tobytes() == np.ascontiguousarray(expected[3:9, 4:17]).tobytes()  # nodes alike alone


def _arrays():
    values = np.arange(12, dtype=np.float32).reshape(3, 4)
    index = np.array([[0, 1]], dtype=np.int64)
    length = np.array([[0.5, 0.5]], dtype=np.float32)
    return values, index, length


def test_the_resampling_checks_its_arrays():
    values, index, length = _arrays()
    assert _core.resample_by_area(values, index, length, index, length).tolist() == [[2.5]]
    with pytest.raises(ValueError, match="values must have dtype float32"):
        _core.resample_by_area(values.astype(np.float64), index, length, index, length)
    with pytest.raises(ValueError, match="row_index must have dtype int64"):
        _core.resample_by_area(values, index.astype(np.int32), length, index, length)
    with pytest.raises(ValueError, match="col_index and col_length must have one shape"):
        _core.resample_by_area(values, index, length, index, length[:, :1].copy())
    with pytest.raises(ValueError, match=r"row_index must lie within the values' rows \(0 to 2\); got 3"):
        _core.resample_by_area(values, index + 2, length, index, length)
    with pytest.raises(ValueError, match="values must be C-contiguous"):
        _core.resample_by_area(np.asfortranarray(np.ones((3, 4), np.float32)), index, length, index, length)
