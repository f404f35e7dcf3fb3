"""The numpy array types every layer names, defined once (imports numpy only).

Below every layer (readers, frame, physics, estimation, simulate, ... may all import it), so a
module says ``FloatArray`` for a float64 array without defining the alias again.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
IndexArray = npt.NDArray[np.intp]
UIntArray = npt.NDArray[np.uint32]
U64Array = npt.NDArray[np.uint64]
BoolArray = npt.NDArray[np.bool_]
ByteArray = npt.NDArray[np.uint8]
ObjectArray = npt.NDArray[np.object_]
