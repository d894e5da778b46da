"""Camera faults (scenario `faults`): dropped frames, motion blur, image noise and, for the
down camera, tag occlusions.

`FaultyFrameSampler` replaces a camera's ZeroOrderHold when any of them is set: at each
frame time it renders, decides from the seed and the frame index whether the frame is dropped
(then the port keeps the previous frame and its capture time, which is what a consumer sees of
a lost frame), and otherwise blurs and adds noise. Each frame's randomness depends only on
(seed, camera, frame index), so a run is reproducible and independent of evaluation order.
A frame captured inside an occlusion interval arrives on time but shows nothing: a uniform grey
image, as if something covered the lens (no tag can be detected in it).
"""

import dataclasses

import cv2
import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from vioquad_drake.core.sample_times import capture_stamp


def motion_blur_kernel(length_px: float, angle: float) -> np.ndarray:
    """A normalised line kernel of the given length (pixels) and direction."""
    size = int(np.ceil(length_px)) | 1
    kernel = np.zeros((size, size), dtype=np.float32)
    c = (size - 1) / 2.0
    for s in np.linspace(-length_px / 2, length_px / 2, max(2 * size, 3)):
        x, y = int(round(c + s * np.cos(angle))), int(round(c + s * np.sin(angle)))
        kernel[y, x] = 1.0
    return kernel / kernel.sum()


def apply_image_faults(rgba: np.ndarray, rng: np.random.Generator, blur_px: float,
                       noise_std: float) -> np.ndarray:
    """Blur along a random direction, then add Gaussian noise (grey levels); alpha untouched."""
    out = rgba.copy()
    rgb = out[..., :3]
    if blur_px >= 1.0:
        rgb = cv2.filter2D(rgb, -1, motion_blur_kernel(blur_px, rng.uniform(0, np.pi)))
    if noise_std > 0:
        noisy = rgb.astype(np.float32) + rng.normal(0.0, noise_std, rgb.shape).astype(np.float32)
        rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
    out[..., :3] = rgb
    return out


def frame_rng(seed: int, camera_index: int, frame_index: int) -> np.random.Generator:
    """The frame's blur direction and noise."""
    return np.random.default_rng([seed, camera_index, frame_index])


def frame_dropped(seed: int, camera_index: int, frame_index: int, fraction: float) -> bool:
    # A stream of its own: drawn from frame_rng, a kept frame's first uniform (its blur
    # direction) would always be >= fraction.
    return fraction > 0 and np.random.default_rng(
        [seed, camera_index, frame_index, 1]).uniform() < fraction


@dataclasses.dataclass
class HeldFrame:
    image: ImageRgba8U
    time: float = -1.0

    def __deepcopy__(self, memo):   # Drake deep-copies abstract state; images do not pickle
        image = ImageRgba8U(self.image.width(), self.image.height())
        if self.image.size():
            image.mutable_data[:] = self.image.data
        return HeldFrame(image, self.time)


class FaultyFrameSampler(LeafSystem):
    """Input `rendered` (the camera's image, rendered on demand); outputs `image` and
    `image_time` (1; -1 before the first kept frame)."""

    OCCLUDED_GREY = 128

    def __init__(self, period: float, offset: float, faults, seed: int, camera_index: int,
                 occlusions=()):
        super().__init__()
        self._occlusions = [(float(a), float(b)) for a, b in occlusions]
        self._period, self._offset = period, offset
        self._drop = float(faults.dropped_frame_fraction)
        self._blur, self._noise = float(faults.motion_blur_px), float(faults.image_noise_std)
        self._seed, self._camera = int(seed), int(camera_index)
        self._rendered = self.DeclareAbstractInputPort("rendered", AbstractValue.Make(ImageRgba8U()))
        self._held = self.DeclareAbstractState(AbstractValue.Make(HeldFrame(ImageRgba8U())))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period_sec=period, offset_sec=offset,
                                                    update=self._update)
        ticket = {self.abstract_state_ticket(self._held)}
        self.DeclareAbstractOutputPort(
            "image", lambda: AbstractValue.Make(ImageRgba8U()),
            lambda c, out: out.set_value(c.get_abstract_state(self._held).get_value().image),
            prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "image_time", 1,
            lambda c, out: out.SetFromVector([c.get_abstract_state(self._held).get_value().time]),
            prerequisites_of_calc=ticket)
        self.dropped = 0

    def _update(self, context, state):
        t = capture_stamp(context.get_time())
        k = int(round((t - self._offset) / self._period))
        if frame_dropped(self._seed, self._camera, k, self._drop):
            self.dropped += 1
            return
        rendered = self._rendered.Eval(context)
        image = ImageRgba8U(rendered.width(), rendered.height())
        if any(a <= t <= b for a, b in self._occlusions):
            image.mutable_data[..., :3] = self.OCCLUDED_GREY
            image.mutable_data[..., 3] = 255
        else:
            image.mutable_data[:] = apply_image_faults(rendered.data, frame_rng(
                self._seed, self._camera, k), self._blur, self._noise)
        state.get_mutable_abstract_state(self._held).set_value(HeldFrame(image, t))


def faults_active(faults) -> bool:
    return (faults.dropped_frame_fraction > 0 or faults.motion_blur_px >= 1.0
            or faults.image_noise_std > 0)
