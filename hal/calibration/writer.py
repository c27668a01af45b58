"""Writing a calibration file in the product's TOML format."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from hal.calibration.types import Calibration

#: the first line of a written calibration file
HEADER = "# omnihelm camera calibration (see README: calibration file format)\n"


def save_calibration(calib: Calibration, path: str | os.PathLike[str]) -> None:
    """Write ``calib`` in the product's TOML format (:meth:`Calibration.dumps`) atomically: a
    temporary file beside ``path``, then a rename.

    Raises
    ------
    OSError
        The file cannot be written.
    """
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent or ".")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(HEADER + calib.dumps())
        os.chmod(tmp, 0o644)  # mkstemp makes it 0600; a calibration is not a secret
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
