"""Type aliases shared by the modules of ismo (internal)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["FloatArray"]

#: A float64 NumPy array of any shape (the dtype of every numeric array in ismo).
FloatArray = NDArray[np.float64]
