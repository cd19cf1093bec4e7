"""Structured storage of the matrices the compiled kernel multiplies.

The engine's kernel (:mod:`pilc.kernels`) multiplies a few small matrices
once per sample, so its time follows what it stores and how often it starts
a loop. :func:`structure` stores a matrix as

* a **band**: the diagonal and the first super- and sub-diagonal (a modal
  realisation, :func:`pilc.models.modal_form`, lives there);
* **dense blocks**: rectangles covering runs of nonzeros, found by splitting
  every row into runs of nonzero columns (bridging a few zeros) and merging
  consecutive rows with the same run;
* **single entries**: nonzeros too isolated for a block (a delay line's
  copies, a filter's taps), stored as ``(row, column, value)``.

It picks between candidate layouts (one block over all nonzeros; row-run
blocks and single entries; either with a band) by a cost estimate in
stored-entry equivalents: in the kernel a block costs as much as a few dozen
stored entries to start, a single entry about two.

Layout of :func:`pack`, per matrix ``i``: ``ints[8 i : 8 i + 8] = (rows, cols,
band_start, has_band, n_blocks, block_start, n_entries, entry_start)``. Block
``b`` is ``ints[block_start + 6 b : ... + 6] = (row, col, n_rows, n_cols,
data_start, by_column)``, its values ``floats[data_start : ...]`` row by row,
or column by column when ``by_column`` (taller than wide: the kernel then
adds scaled columns, which vectorise, instead of short dot products). Entry
``e`` is ``ints[entry_start + 2 e : ... + 2] = (row, col)`` with value
``floats[values_start + e]`` where ``values_start = ints[entry_start + 2 n_entries]``.
A band holds ``floats[band_start : band_start + 3 rows]`` = diagonal
(``M[i, i]``), then ``upper[i] = M[i, i + 1]``, then ``lower[i] = M[i, i - 1]``,
zero where the column does not exist.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["StructuredMatrix", "structure", "pack", "HEADER"]

HEADER = 8
"""Integers per matrix in the header of :func:`pack`."""

_BLOCK_COST = 40
"""Cost of starting one block, in stored-entry equivalents."""

_LINE_COST = 3
"""Cost of one inner loop of a block (a row of a row-major block, a column of a column-major one)."""

_ENTRY_COST = 2
"""Cost of one single entry (an indexed multiply-add)."""

_MIN_BLOCK = 6
"""Blocks with fewer entries are stored as single entries."""

_GAP = 8
"""Zeros inside a row run that are stored rather than splitting the run."""


@dataclass(frozen=True)
class StructuredMatrix:
    """A matrix as a band, dense blocks and single entries (see the module docstring).

    Attributes
    ----------
    shape : tuple of int
    band : ndarray or None
        ``(3, rows)``: diagonal, upper and lower band, or ``None``.
    blocks : tuple of (int, int, ndarray)
        ``(row, col, values)`` rectangles.
    entries : tuple of (int, int, float)
        ``(row, col, value)`` single nonzeros.
    """

    shape: tuple
    band: object
    blocks: tuple
    entries: tuple = ()

    @property
    def stored(self):
        """Entries the kernel multiplies (band entries that are nonzero count once)."""
        band = 0 if self.band is None else int(np.count_nonzero(self.band))
        return band + sum(values.size for _, _, values in self.blocks) + len(self.entries)

    def to_dense(self):
        """The matrix as a dense array (for tests)."""
        rows, cols = self.shape
        out = np.zeros((rows, cols))
        if self.band is not None:
            for i in range(rows):
                if i < cols:
                    out[i, i] += self.band[0, i]
                if i + 1 < cols:
                    out[i, i + 1] += self.band[1, i]
                if 1 <= i <= cols:
                    out[i, i - 1] += self.band[2, i]
        for row, col, values in self.blocks:
            out[row : row + values.shape[0], col : col + values.shape[1]] += values
        for row, col, value in self.entries:
            out[row, col] += value
        return out


def _row_runs(row):
    """``[(start, stop), ...]`` covering the nonzeros of a 1-D array, bridging gaps of up to ``_GAP`` zeros."""
    columns = np.flatnonzero(row)
    if columns.size == 0:
        return []
    runs = []
    start = previous = columns[0]
    for column in columns[1:]:
        if column - previous > _GAP + 1:
            runs.append((int(start), int(previous) + 1))
            start = column
        previous = column
    runs.append((int(start), int(previous) + 1))
    return runs


def _runs_layout(matrix):
    """Row-run blocks of ``matrix``, small ones as single entries: ``(blocks, entries)``."""
    rectangles = []
    open_blocks = {}
    for i, row in enumerate(matrix):
        runs = set(_row_runs(row))
        for run in list(open_blocks):
            if run not in runs:
                rectangles.append((open_blocks.pop(run), i, run))
        for run in runs:
            open_blocks.setdefault(run, i)
    rectangles += [(start_row, matrix.shape[0], run) for run, start_row in open_blocks.items()]
    blocks, entries = [], []
    for r0, r1, (c0, c1) in sorted(rectangles):
        values = matrix[r0:r1, c0:c1]
        if values.size < _MIN_BLOCK:
            entries += [(r0 + i, c0 + j, float(values[i, j])) for i, j in zip(*np.nonzero(values))]
        else:
            blocks.append((r0, c0, np.ascontiguousarray(values)))
    return tuple(blocks), tuple(entries)


def _bounding_layout(matrix):
    """One block over the bounding box of the nonzeros."""
    rows, cols = np.nonzero(matrix)
    if rows.size == 0:
        return (), ()
    r0, r1, c0, c1 = rows.min(), rows.max() + 1, cols.min(), cols.max() + 1
    return ((int(r0), int(c0), np.ascontiguousarray(matrix[r0:r1, c0:c1])),), ()


def _cost(band, blocks, entries):
    cost = 0 if band is None else 3 * band.shape[1] + _BLOCK_COST
    for _, _, values in blocks:
        cost += values.size + _BLOCK_COST + _LINE_COST * min(values.shape)
    return cost + _ENTRY_COST * len(entries)


def _split_band(matrix):
    """``(band, rest)``: the three central diagonals and the matrix without them."""
    rows, cols = matrix.shape
    band = np.zeros((3, rows))
    rest = matrix.copy()
    diagonal = np.arange(min(rows, cols))
    upper = np.arange(min(rows, cols - 1))
    lower = np.arange(1, min(rows, cols + 1))
    band[0, diagonal] = matrix[diagonal, diagonal]
    band[1, upper] = matrix[upper, upper + 1]
    band[2, lower] = matrix[lower, lower - 1]
    rest[diagonal, diagonal] = 0.0
    rest[upper, upper + 1] = 0.0
    rest[lower, lower - 1] = 0.0
    return band, rest


def structure(matrix):
    """Store ``matrix`` in the cheapest of the candidate layouts of the module docstring.

    Parameters
    ----------
    matrix : array_like, 2-D

    Returns
    -------
    StructuredMatrix
    """
    matrix = np.array(matrix, dtype=float, ndmin=2)
    rows, cols = matrix.shape
    candidates = [(None,) + _runs_layout(matrix), (None,) + _bounding_layout(matrix)]
    if rows > 0 and cols > 0:
        band, rest = _split_band(matrix)
        if np.any(band):
            candidates += [(band,) + _runs_layout(rest), (band,) + _bounding_layout(rest)]
    band, blocks, entries = min(candidates, key=lambda candidate: _cost(*candidate))
    return StructuredMatrix((rows, cols), band, blocks, entries)


def pack(matrices):
    """Concatenate structured matrices into ``(ints, floats)`` for the kernel (module docstring)."""
    header, tail, floats = [], [], []
    n_floats = 0
    tail_start = HEADER * len(matrices)
    for matrix in matrices:
        rows, cols = matrix.shape
        band_start, has_band = n_floats, 0
        if matrix.band is not None:
            floats.append(matrix.band.ravel())
            n_floats += matrix.band.size
            has_band = 1
        block_start = tail_start + len(tail)
        for row, col, values in matrix.blocks:
            by_column = int(values.shape[0] > values.shape[1])
            tail.extend((row, col, values.shape[0], values.shape[1], n_floats, by_column))
            floats.append((values.T if by_column else values).ravel())
            n_floats += values.size
        entry_start = tail_start + len(tail)
        for row, col, _ in matrix.entries:
            tail.extend((row, col))
        tail.append(n_floats)
        floats.append(np.array([value for _, _, value in matrix.entries], dtype=float))
        n_floats += len(matrix.entries)
        header.extend((rows, cols, band_start, has_band, len(matrix.blocks), block_start, len(matrix.entries),
                       entry_start))
    ints = np.array(header + tail, dtype=np.int64)
    values = np.concatenate(floats) if floats else np.zeros(0)
    return ints, np.ascontiguousarray(values, dtype=float)
