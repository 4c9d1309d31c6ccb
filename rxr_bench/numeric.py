"""Array helpers for the per-step hot paths, where NumPy's general versions cost more than
the arithmetic on an environment's small batches."""

from __future__ import annotations

import numpy as np


def finite(values: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(values)`` (NaN to 0, infinities to the largest finite floats), but
    ``values`` itself, not a copy, when it is already finite (nearly always): callers must
    not write into the result."""
    values = np.asarray(values)
    return values if np.isfinite(values).all() else np.nan_to_num(values)
