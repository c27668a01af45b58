"""An image file's bytes decoded by OpenCV without its log lines (the caller says what failed)."""

from __future__ import annotations

import numpy as np


def decode_quietly(data: np.ndarray, flags: int) -> np.ndarray | None:
    """``cv2.imdecode(data, flags)`` with OpenCV's decoder chatter silenced; None when ``data``
    (uint8 bytes of the file) is empty or not an image OpenCV can decode."""
    import cv2

    if not data.size:
        return None
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        return cv2.imdecode(data, flags)
    finally:
        cv2.utils.logging.setLogLevel(level)
