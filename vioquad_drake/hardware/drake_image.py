"""A captured OpenCV frame (BGR or grey) as Drake's ImageRgba8U, for every camera driver."""

import cv2
from pydrake.systems.sensors import ImageRgba8U


def to_drake_image(bgr) -> ImageRgba8U:
    rgba = cv2.cvtColor(bgr, cv2.COLOR_GRAY2RGBA if bgr.ndim == 2 else cv2.COLOR_BGR2RGBA)
    image = ImageRgba8U(rgba.shape[1], rgba.shape[0])
    image.mutable_data[:] = rgba
    return image
