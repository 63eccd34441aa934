"""ROM images of integer gain tables: Verilog ``$readmemh`` ``.mem`` files.

One word per line, as two's-complement hexadecimal of ``word_bits`` bits (ceil(word_bits / 4)
digits), in address order; the address of entry ``[phase, row, col]`` of a table of shape
(N, rows, cols) is ``(phase * rows + row) * cols + col`` (row major, phase first).
"""

from __future__ import annotations

import numpy as np

from saddlectl.errors import ConfigError

__all__ = ["mem_image", "read_mem_image"]


def mem_image(table: np.ndarray, word_bits: int) -> str:
    """The ``.mem`` text of an integer table (any shape, flattened row major).

    Parameters
    ----------
    table : ndarray of int
        Signed words.
    word_bits : int
        Word length [bits]; every entry must fit in it (two's complement).

    Raises
    ------
    ConfigError
        An entry that does not fit ``word_bits``.
    """
    flat = np.asarray(table, np.int64).ravel()
    lo, hi = -(1 << (word_bits - 1)), (1 << (word_bits - 1)) - 1
    if flat.size and (flat.min() < lo or flat.max() > hi):
        raise ConfigError(f"word_bits: got {word_bits}, the table holds words in "
                          f"[{int(flat.min())}, {int(flat.max())}] (expected [{lo}, {hi}])")
    digits = (word_bits + 3) // 4
    mask = (1 << word_bits) - 1
    return "".join(f"{int(v) & mask:0{digits}x}\n" for v in flat)


def read_mem_image(text: str, word_bits: int) -> np.ndarray:
    """Signed words (int64, flat) of a ``.mem`` text written by :func:`mem_image`."""
    values = np.array([int(line, 16) for line in text.split()], dtype=object)
    sign = 1 << (word_bits - 1)
    return np.array([v - (1 << word_bits) if v >= sign else v for v in values], np.int64)
