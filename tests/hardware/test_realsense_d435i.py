"""The RealSense D435i driver without a device (none is attached here, and librealsense is not
installed): its clock mapping keeps device timing exactly, and selecting it without
pyrealsense2 is a clear error. The frame path itself is exercised only on hardware."""

import pytest

from vioquad_drake.core.errors import MissingDependencyError
from vioquad_drake.hardware.realsense_d435i import _DeviceClock, import_pyrealsense2


def test_device_clock_maps_with_one_offset_never_before_arrival():
    device = [1.00, 1.03, 1.06, 1.10, 1.13, 1.16]
    arrival = [11.00, 11.05, 11.07, 11.13, 11.15, 11.18]   # delays 0, 20, 10, 30, 20, 20 ms
    feed = iter(arrival)
    clock = _DeviceClock(lambda: next(feed))
    mapped = [clock(d) for d in device]
    # The offset is the smallest device - arrival seen: the 30 ms sample's.
    assert clock.offset == pytest.approx(1.10 - 11.13)
    # No sample is stamped before it arrived, and once the offset holds the device spacing is
    # kept exactly (images and IMU share the offset, so their relative timing is exact).
    assert all(m >= a - 1e-12 for m, a in zip(mapped, arrival))
    assert mapped[5] - mapped[4] == pytest.approx(device[5] - device[4])
    assert mapped[4] - mapped[3] == pytest.approx(device[4] - device[3])


def test_missing_librealsense_is_a_missing_dependency():
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        with pytest.raises(MissingDependencyError, match="pyrealsense2"):
            import_pyrealsense2()
    else:
        pytest.skip("pyrealsense2 is installed: nothing to refuse")
