"""Kinds of linear safety constraint rows ``A a <= b`` and their ``uint8`` codes.

The C++ constraint builder tags every row with one of these kinds; ``"box"`` stands for
the action bounds ``lo <= a <= hi`` themselves (the projection reports it in
``active_kinds`` when a bound binds).
"""

from __future__ import annotations

from typing import Any

import numpy as np

KINDS: tuple[str, ...] = (
    "obstacle",
    "vessel",
    "shore",
    "grounding",
    "stability",
    "give_way",
    "boundary",
    "box",
)
"""Row kinds; the code of a kind is its index (0..7)."""

KIND_CODES: dict[str, int] = {name: code for code, name in enumerate(KINDS)}
BOX: int = KIND_CODES["box"]


def kind_codes(kinds: Any, n_rows: int, *, name: str = "kinds") -> np.ndarray:
    """``kinds`` (names or codes, one per row) as a ``uint8`` array of length ``n_rows``.

    Raises ``ValueError`` naming ``name`` for a wrong length, an unknown name or an
    out-of-range code.
    """
    seq = list(kinds) if not isinstance(kinds, np.ndarray) else kinds
    if len(seq) != n_rows:
        raise ValueError(f"{name}: expected {n_rows} entries, got {len(seq)}")
    if isinstance(seq, np.ndarray) and seq.dtype.kind in "iu":
        arr = seq
    else:
        out = np.empty(n_rows, dtype=np.int64)
        for i, k in enumerate(seq):
            if isinstance(k, str):
                if k not in KIND_CODES:
                    raise ValueError(f"{name}[{i}]: unknown kind {k!r}; expected one of {KINDS}")
                out[i] = KIND_CODES[k]
            else:
                out[i] = int(k)
        arr = out
    if arr.size and (arr.min() < 0 or arr.max() >= len(KINDS)):
        raise ValueError(f"{name}: codes must lie in 0..{len(KINDS) - 1}")
    return arr.astype(np.uint8)
