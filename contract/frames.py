"""The JPEG frames of a shard (`image_format: jpeg`) as RGB arrays.

The one place a stored frame is decoded, so that training and the analyses of evaluation see
the same pixels. It needs OpenCV, unlike the rest of the package: import it only where frames
are decoded.
"""

from __future__ import annotations

import cv2
import numpy as np

from contract.errors import ContractError


def decode_jpeg(data: bytes, size: int | None = None) -> np.ndarray:
    """JPEG bytes -> uint8 (S, S, 3) RGB, top row first; resized (area) to `size` when given
    and different."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ContractError("a stored frame is not a decodable JPEG")
    if size is not None and image.shape[:2] != (size, size):
        image = cv2.resize(image, (size, size), interpolation=cv2.INTER_AREA)
    return image[:, :, ::-1]
