"""tpgp: Task-Parameterised Gaussian Processes.

Learn a skill that involves several task frames (approach the object, then the shelf) from a
handful of demonstrations, and run it for frame configurations never seen in training. The
algorithms live in the Rust crate ``tpgp-core``; this package is a thin numpy adapter over it,
and reads and writes the same model files as the ``tpgp`` command-line tool.

Arrays go in as anything numpy can read (float64 of any memory layout is used as is, integer
and float32 data are converted) and come out as fresh float64 arrays. Poses are ``[x, y, yaw]``
in 2D and ``[x, y, z, qx, qy, qz, qw]`` in 3D.
"""

from __future__ import annotations

from ._errors import TpgpError, TpgpFileNotFoundError, TpgpIOError
from ._tpgp import Demonstration, __version__

__all__ = [
    "Demonstration",
    "TpgpError",
    "TpgpFileNotFoundError",
    "TpgpIOError",
    "__version__",
]
