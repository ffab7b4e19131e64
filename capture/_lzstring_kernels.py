"""Compiled LZW parse of :mod:`._lzstring` compression (numba, cached on disk).

The trie of the pure-Python parse (a ``dict`` per node) becomes one open-addressing hash
table from ``(parent node, code unit)`` to the child node, in flat arrays; nodes are
numbered in the order lz-string gives them codes (node ``k`` has code ``k + 2``). One
probe per character instead of a ``dict`` lookup through ``itertools.accumulate``: 12x
faster on 2 MB of JSON (0.73 -> 0.06 s), and no Python objects per dictionary entry (the
pure-Python trie held ~70 MB for 4 MB of JSON; this holds 16 bytes per table slot, at most
half of them full).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

__all__ = ["lzw_parse"]

IntArray = npt.NDArray[np.int64]

_jit = njit(cache=True, nogil=True, error_model="numpy")

#: Bits of the code unit in a table key (UTF-16 code units are below 2**16).
_UNIT_BITS = 17


@_jit
def _slot(key: np.int64, mask: np.int64) -> np.int64:
    h = np.uint64(key) * np.uint64(0x9E3779B97F4A7C15)
    return np.int64(h >> np.uint64(33)) & mask


@_jit
def _find(table: IntArray, key: np.int64, mask: np.int64) -> np.int64:
    """The slot of ``key``, or the empty slot where it would go (linear probing)."""
    i = _slot(key, mask)
    while table[i, 0] != -1 and table[i, 0] != key:
        i = (i + 1) & mask
    return i


@_jit
def _grown(table: IntArray) -> IntArray:
    """The table at twice the size, every entry re-inserted."""
    cap = 2 * table.shape[0]
    mask = np.int64(cap - 1)
    new = np.full((cap, 2), -1, dtype=np.int64)
    for i in range(table.shape[0]):
        if table[i, 0] != -1:
            j = _find(new, table[i, 0], mask)
            new[j, 0] = table[i, 0]
            new[j, 1] = table[i, 1]
    return new


@_jit
def lzw_parse(units: npt.NDArray[np.uint32]) -> tuple[IntArray, IntArray, IntArray]:
    """The LZW parse of ``units`` (uint32 code units below 2**16, at least one) in
    lz-string's order.

    Returns ``(codes, literal_index, literal_units)`` as :func:`._lzstring._compress_codes`
    does (int64), with the characters as code units. The table doubles when half full.
    """
    n = units.size
    # (key, child) side by side: one cache line per probe of a table far larger than cache
    table = np.full((1024, 2), -1, dtype=np.int64)
    codes = np.empty(n, dtype=np.int32)
    n_distinct = min(n, 1 << 16)
    literal_index = np.empty(n_distinct, dtype=np.int64)
    literal_units = np.empty(n_distinct, dtype=np.int64)
    mask = np.int64(table.shape[0] - 1)
    first = np.int64(units[0])
    i = _find(table, first, mask)
    table[i, 0] = first
    table[i, 1] = 1  # node 1: the first character, under the virtual root 0
    n_nodes = 1
    n_out = 0
    n_lit = 1
    literal_index[0] = 0
    literal_units[0] = first
    node = np.int64(1)
    for k in range(1, n):
        ch = np.int64(units[k])
        key = (node << _UNIT_BITS) | ch
        i = _find(table, key, mask)
        if table[i, 0] == key:
            node = table[i, 1]
            continue
        # the end of a match: emit it, add match + ch, go on from ch's root node
        codes[n_out] = node
        n_out += 1
        if 2 * (n_nodes + 2) > table.shape[0]:
            table = _grown(table)
            mask = np.int64(table.shape[0] - 1)
            i = _find(table, key, mask)
        j = _find(table, ch, mask)
        if table[j, 0] == ch:
            root_child = table[j, 1]
        else:  # first sight of ch: its code comes before the new entry's
            n_nodes += 1
            table[j, 0] = ch
            table[j, 1] = n_nodes
            root_child = np.int64(n_nodes)
            literal_index[n_lit] = n_out  # ch's next output is its only literal
            literal_units[n_lit] = ch
            n_lit += 1
            i = _find(table, key, mask)  # ch may have taken the new entry's slot
        n_nodes += 1
        table[i, 0] = key
        table[i, 1] = n_nodes
        node = root_child
    codes[n_out] = node
    n_out += 1
    return (
        codes[:n_out].astype(np.int64) + 2,
        literal_index[:n_lit].copy(),
        literal_units[:n_lit].copy(),
    )
