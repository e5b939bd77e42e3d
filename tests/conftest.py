"""Test-session setup that must come before anything imports numba."""

from __future__ import annotations

import os
from pathlib import Path

# Without a GPU the CUDA tests (-k cuda) run on numba's CUDA simulator, which numba selects when it is imported,
# hence here; a machine with an NVIDIA device runs them on the GPU. An explicit NUMBA_ENABLE_CUDASIM wins.
if "NUMBA_ENABLE_CUDASIM" not in os.environ and not Path("/dev/nvidiactl").exists():
    os.environ["NUMBA_ENABLE_CUDASIM"] = "1"
