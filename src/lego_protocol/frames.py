"""The observation's camera frame as pixels."""
from __future__ import annotations

import numpy as np

from lego_protocol.messages import Observation


def decode_frame(obs: Observation) -> np.ndarray:
    """The frame as H x W x 3 BGR uint8 (OpenCV's order). JPEG needs OpenCV (imported only then);
    an observation sent without a frame (the agent said `wants_frames = False`) is a ValueError."""
    if obs.image_encoding == "jpeg":
        import cv2

        img = cv2.imdecode(np.frombuffer(obs.image, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise ValueError("the observation's JPEG frame does not decode")
        return img
    if obs.image_encoding == "raw":
        return np.frombuffer(obs.image, np.uint8).reshape(obs.camera.height_px, obs.camera.width_px, 3)
    raise ValueError("the observation carries no frame (image_encoding 'none')")
