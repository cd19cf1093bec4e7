"""Structured storage of the matrices the compiled kernel multiplies.

The engine's kernel (:mod:`pilc.engine.kernels`) multiplies a few small matrices
once per sample, so its time follows what it stores and how often it starts
a loop. :func:`structure` stores a matrix as

* **diagonals**: whole diagonals at chosen offsets, each multiplied in one
  vectorised loop (a modal realisation, :func:`pilc.lti.models.modal_form`, lives
  on the central three; a delay line of ``m`` channels on the one at
  offset ``-m``);
* **dense blocks**: rectangles covering runs of the remaining nonzeros, found
  by splitting every row into runs of nonzero columns (bridging a few zeros)
  and merging consecutive rows with the same run;
* **single entries**: nonzeros too isolated for either, stored as
  ``(row, column, value)``.

Candidates, with and without the central three diagonals: row-run blocks
and single entries; one block over everything else; and row-run blocks with
the well-filled diagonals through the isolated entries stored whole. They are
compared by a cost estimate in stored-entry equivalents (in the kernel a
block or a diagonal costs as much as a few dozen stored entries to start, a
single entry about ten).

Layout of :func:`pack`, per matrix ``i``: ``ints[8 i : 8 i + 8] = (rows, cols,
n_diagonals, diagonal_start, n_blocks, block_start, n_entries,
entry_start)``. Diagonal ``d`` is ``ints[diagonal_start + 2 d : ... + 2] =
(offset, data_start)`` with ``floats[data_start + i] = M[i, i + offset]`` for
every row ``i`` (zero where the column does not exist). Block ``b`` is
``ints[block_start + 6 b : ... + 6] = (row, col, n_rows, n_cols, data_start,
by_column)``, its values ``floats[data_start : ...]`` row by row, or column by
column when ``by_column`` (taller than wide: the kernel then adds scaled
columns instead of short dot products). Entry ``e`` is
``ints[entry_start + 2 e : ... + 2] = (row, col)`` with value
``floats[values_start + e]``, ``values_start = ints[entry_start + 2 n_entries]``.
"""

from dataclasses import dataclass

import numpy as np

__all__ = ["StructuredMatrix", "structure", "pack", "pack_update", "HEADER"]

HEADER = 8
"""Integers per matrix in the header of :func:`pack`."""

OP_PRODUCT, OP_FILTER, OP_TRIANGULAR, OP_RICCATI = 0, 1, 2, 3
"""Operation codes of a packed learning update (:func:`pack_update`)."""

OP_WIDTH = 8
"""Integers per operation of a packed learning update."""

# The costs are in units of one stored entry of a block (a vectorised multiply-add), fitted by least
# squares to the single-seed product's time over every candidate layout of the robot study's and the
# benchmark's random MIMO cases' eight matrices (an AMD EPYC core, 2026-12: a block entry 0.11 ns, a
# block 3.8 ns, a block line 1.6 ns, a single entry 1.1 ns, a diagonal 3.9 ns and 0.27 ns per row).
# Ratios of operations, not times, so the choice does not depend on the machine's speed.
_BLOCK_COST = 35
"""Cost of starting one block, in stored-entry equivalents."""

_LINE_COST = 15
"""Cost of one inner loop of a block (a row of a row-major block, a column of a column-major one)."""

_ENTRY_COST = 10
"""Cost of one single entry (an indexed multiply-add)."""

_DIAGONAL_COST = 36
"""Cost of starting one stored diagonal."""

_DIAGONAL_ROW_COST = 2.5
"""Cost of one row of a stored diagonal (a multiply-add whose loop vectorises less well than a block's)."""

_MIN_BLOCK = 6
"""Blocks with fewer entries are stored as single entries."""

_GAP = 4
"""Zeros inside a row run that are stored rather than splitting the run."""


@dataclass(frozen=True)
class StructuredMatrix:
    """A matrix as diagonals, dense blocks and single entries (see the module docstring).

    Attributes
    ----------
    shape : tuple of int
    diagonals : tuple of (int, ndarray)
        ``(offset, values)`` with ``values[i] = M[i, i + offset]`` (length ``rows``).
    blocks : tuple of (int, int, ndarray)
        ``(row, col, values)`` rectangles.
    entries : tuple of (int, int, float)
        ``(row, col, value)`` single nonzeros.
    """

    shape: tuple
    diagonals: tuple
    blocks: tuple
    entries: tuple = ()

    @property
    def stored(self):
        """Products the kernel computes (diagonal entries that are nonzero count once)."""
        diagonal = sum(int(np.count_nonzero(values)) for _, values in self.diagonals)
        return diagonal + sum(values.size for _, _, values in self.blocks) + len(self.entries)

    def to_dense(self):
        """The matrix as a dense array (for tests)."""
        rows, cols = self.shape
        out = np.zeros((rows, cols))
        for offset, values in self.diagonals:
            for i in range(max(0, -offset), min(rows, cols - offset)):
                out[i, i + offset] += values[i]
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


def _cost(blocks, entries):
    cost = _ENTRY_COST * len(entries)
    for _, _, values in blocks:
        cost += values.size + _BLOCK_COST + _LINE_COST * min(values.shape)
    return cost


def _diagonal(matrix, offset):
    """``values`` with ``values[i] = M[i, i + offset]`` (zero outside) and the valid rows."""
    rows, cols = matrix.shape
    index = np.arange(rows)
    valid = index[(index + offset >= 0) & (index + offset < cols)]
    values = np.zeros(rows)
    values[valid] = matrix[valid, valid + offset]
    return values, valid


def _split_diagonals(matrix, offsets):
    """``(diagonals, rest)``: the given diagonals of ``matrix`` stored whole, and the matrix without them."""
    rest = matrix.copy()
    diagonals = []
    for offset in offsets:
        values, valid = _diagonal(matrix, offset)
        if np.any(values):
            diagonals.append((offset, values))
            rest[valid, valid + offset] = 0.0
    return tuple(diagonals), rest


def _filled_offsets(matrix):
    """Offsets of the diagonals of ``matrix`` with at least ``_MIN_BLOCK`` nonzeros filling a quarter of them."""
    rows, cols = matrix.shape
    offsets = []
    for offset in range(-rows + 1, cols):
        values, valid = _diagonal(matrix, offset)
        nonzero = int(np.count_nonzero(values))
        if nonzero >= _MIN_BLOCK and 4 * nonzero >= valid.size:
            offsets.append(offset)
    return offsets


def _layouts(matrix, base_offsets):
    """Candidates with the ``base_offsets`` diagonals, then blocks, then diagonals through the isolated entries."""
    diagonals, rest = _split_diagonals(matrix, base_offsets)
    blocks, entries = _runs_layout(rest)
    candidates = [(diagonals, blocks, entries), (diagonals,) + _bounding_layout(rest)]
    isolated = np.zeros_like(matrix)
    for row, col, value in entries:
        isolated[row, col] = value
    extra = _filled_offsets(isolated)
    if extra:
        more, isolated_rest = _split_diagonals(isolated, extra)
        candidates.append((diagonals + more,) + _runs_layout(rest - isolated + isolated_rest))
    return candidates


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
    candidates = _layouts(matrix, ())
    if rows > 0 and cols > 0:
        candidates += _layouts(matrix, (-1, 0, 1))

    def cost(candidate):
        diagonals, blocks, entries = candidate
        return sum(_DIAGONAL_COST + _DIAGONAL_ROW_COST * rows for _ in diagonals) + _cost(blocks, entries)

    diagonals, blocks, entries = min(candidates, key=cost)
    return StructuredMatrix((rows, cols), diagonals, blocks, entries)


def _interleaved(entries):
    """``entries`` in the order first of every row, then second of every row, ...

    Consecutive single entries then add into different rows: in row order each would wait for the
    previous one's store (measured 4% of the robot trial).
    """
    rank, seen = [], {}
    for row, _, _ in entries:
        rank.append(seen.get(row, 0))
        seen[row] = rank[-1] + 1
    order = sorted(range(len(entries)), key=lambda e: (rank[e], entries[e][0], entries[e][1]))
    return [entries[e] for e in order]


def pack(matrices):
    """Concatenate structured matrices into ``(ints, floats)`` for the kernel (module docstring)."""
    header, tail, floats = [], [], []
    n_floats = 0
    tail_start = HEADER * len(matrices)
    for matrix in matrices:
        rows, cols = matrix.shape
        diagonal_start = tail_start + len(tail)
        for offset, values in matrix.diagonals:
            tail.extend((offset, n_floats))
            floats.append(values)
            n_floats += values.size
        block_start = tail_start + len(tail)
        for row, col, values in matrix.blocks:
            by_column = int(values.shape[0] > values.shape[1])
            tail.extend((row, col, values.shape[0], values.shape[1], n_floats, by_column))
            floats.append((values.T if by_column else values).ravel())
            n_floats += values.size
        entry_start = tail_start + len(tail)
        entries = _interleaved(matrix.entries)
        for row, col, _ in entries:
            tail.extend((row, col))
        tail.append(n_floats)
        floats.append(np.array([value for _, _, value in entries], dtype=float))
        n_floats += len(entries)
        header.extend((rows, cols, len(matrix.diagonals), diagonal_start, len(matrix.blocks), block_start,
                       len(matrix.entries), entry_start))
    ints = np.array(header + tail, dtype=np.int64)
    values = np.concatenate(floats) if floats else np.zeros(0)
    return ints, np.ascontiguousarray(values, dtype=float)


def pack_update(update, n_seeds, reference, n_inputs, n_signals):
    """A :class:`~pilc.laws.description.LearningUpdate` as the arrays of :func:`pilc.engine.kernels.campaign`.

    Parameters
    ----------
    update : LearningUpdate
    n_seeds : int
    reference : ndarray, shape (T, m_y)
    n_inputs, n_signals : int
        ``m_u`` and the controller's ``n_s``.

    Returns
    -------
    program : ndarray of int64
        ``OP_WIDTH`` integers per operation.
    floats : ndarray
        The operations' matrices.
    store : ndarray, shape (S, T, W)
        Every buffer's columns, the state buffers holding their values.
    columns : ndarray of int64
        As :func:`pilc.engine.kernels.campaign` reads it.
    layout : dict
        ``name -> (first column, channels)``.
    """
    T, m_y = reference.shape
    layout, width = {}, 0
    buffers = [("outputs", m_y), ("reference", m_y), ("inputs", n_inputs), ("signals", n_signals),
               ("errors", m_y)]
    buffers += [(name, channels) for name, channels, _ in update.state] + list(update.scratch)
    for name, channels in buffers:
        layout[name] = (width, int(channels))
        width += int(channels)
    store = np.zeros((n_seeds, T, width))
    for name, channels, value in update.state:
        if value is None:
            continue
        first = layout[name][0]
        value = reference if isinstance(value, str) else np.asarray(value, dtype=float)
        store[:, :, first : first + channels] = value

    def column(name, channels, start=0):
        if name not in layout:
            raise ValueError(f"the learning update uses an unknown buffer {name!r}")
        first, size = layout[name]
        if start + channels > size:
            raise ValueError(f"the learning update reads {channels} channels of {name!r} from {start}, "
                             f"which has {size}")
        return first + start

    program, floats, n_floats = [], [], 0
    for op in update.operations:
        if op.kind == "product":
            rows, cols = op.matrix.shape
            # I: as many nonzeros as rows, every diagonal entry 1 (cheaper than comparing with np.eye).
            identity = rows == cols and np.count_nonzero(op.matrix) == rows and bool((op.matrix.diagonal() == 1.0).all())
            program += [OP_PRODUCT, column(op.out, rows), rows, column(op.source, cols, op.start), cols,
                        op.shift, n_floats, int(op.accumulate) + 2 * int(identity)]
            values = op.matrix.ravel()
        elif op.kind == "filter":
            channels = layout[op.source][1]
            order = op.b.size - 1
            program += [OP_FILTER, column(op.out, channels), channels, column(op.source, channels), order,
                        int(op.reverse), n_floats, 0]
            values = np.concatenate([op.b, op.a])
        elif op.kind == "triangular":
            n = op.matrix.shape[0]
            program += [OP_TRIANGULAR, column(op.out, n), n, column(op.source, n), 0, 0, n_floats, 0]
            values = op.matrix.ravel()
        else:
            A, B, K = op.gains[:3]
            n, m_u = B.shape
            program += [OP_RICCATI, column(op.out, m_u), column(op.drive, n), column(op.step, m_u), n, m_u,
                        n_floats, K.shape[0]]
            values = np.concatenate([g.ravel() for g in op.gains])
        floats.append(values)
        n_floats += values.size
    read = set()
    for op in update.operations:
        read |= {getattr(op, name) for name in ("source", "drive", "step") if hasattr(op, name)}
    check = [layout[name] for name in update.finite]
    if len(check) > 1:
        raise ValueError("a learning update checks at most one buffer")
    check_first, check_size = check[0] if check else (0, 0)
    columns = np.array([layout[name][0] for name in ("outputs", "reference", "inputs", "signals", "errors")]
                       + [layout[update.feedforward][0], check_first, check_size,
                          int(bool(read & {"outputs", "reference", "errors"})), int("inputs" in read)],
                       dtype=np.int64)
    values = np.concatenate(floats) if floats else np.zeros(0)
    return np.array(program, dtype=np.int64), np.ascontiguousarray(values), store, columns, layout
