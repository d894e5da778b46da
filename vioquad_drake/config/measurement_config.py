"""The `sensors.measurement` section: the measurement-level cameras of `sensors.model:
measurement` (vehicle/measurement_sensors.py). Nothing is rendered: the VIO gets feature
tracks of a seeded landmark set on the world's textured surfaces and the pad estimator gets
tag corners, both projected through the camera models. The error model's numbers are
assumptions of the fast mode, not calibrated against the renderer's detectors."""

import dataclasses

from vioquad_drake.config.loader import field, list_default as _vec


@dataclasses.dataclass
class MeasurementConfig:
    landmark_density: float = field(8.0, min=0.01, max=100.0,
                                    doc="landmarks per m^2 of textured surface (ground, walls, "
                                        "boxes)")
    landmark_seed: int = field(0, min=0, doc="draws the world's landmark set (the texture: the "
                                             "same for every run)")
    pixel_std: float = field(0.3, min=0.0, max=10.0, doc="feature track noise per axis, px")
    outlier_rate: float = field(0.005, min=0.0, max=1.0,
                                doc="per track and frame: the track jumps to a wrong point "
                                    "and stays there (a KLT failure)")
    outlier_px: list[float] = field(default_factory=_vec(3.0, 20.0), length=2, min=0.0,
                                    doc="size of such a jump, uniform in [min, max], px")
    track_loss_rate: float = field(0.01, min=0.0, max=1.0,
                                   doc="per track and frame: the track ends (a later detection "
                                       "finds the point as a new track)")
    max_incidence: float = field(1.4, min=0.1, max=1.57,
                                 doc="a surface seen more obliquely than this from its normal "
                                     "gives no features, rad")
    tag_corner_std: float = field(0.2, min=0.0, max=10.0, doc="tag corner noise per axis, px")
    tag_min_cell_px: float = field(2.0, min=0.1, max=50.0,
                                   doc="a tag's cell (1/8 of its black square) this many px "
                                       "wide is decoded half the time")
    tag_softness_px: float = field(0.5, min=0.01, max=20.0,
                                   doc="width of the decode probability's logistic step, px")
    tag_blur_weight: float = field(0.5, min=0.0, max=10.0,
                                   doc="faults.motion_blur_px takes this times itself off the "
                                       "cell width in the decode probability")
    noise_px_per_grey: float = field(0.02, min=0.0, max=1.0,
                                     doc="faults.image_noise_std (grey levels) adds this many "
                                         "px of corner noise per grey level")
