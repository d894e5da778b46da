"""The pad estimator's Context state copies for real: Drake deep-copies abstract state on every
update and when a Context is cloned, and the copies' own `__deepcopy__` methods (cheaper than
the generic one) must leave nothing that the copy changes in place shared with the original."""

import copy
import dataclasses

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from vioquad_drake.config.scenario import PadEstimatorConfig
from vioquad_drake.core.port_types import PadEstimate, PadRelative
from vioquad_drake.estimation.pad.landing_pad_estimator import EstimatorState
from vioquad_drake.estimation.pad.pad_filter import FILTERS, make_filter
from vioquad_drake.estimation.pad.pad_tracker import StateHistory, TrackerState


def hover(x, y, z, yaw=0.0):
    s = np.zeros(13)
    s[0:3], s[6:10] = (x, y, z), (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    return s


def pad_at(x, yaw):
    return RigidTransform(RollPitchYaw(0.0, 0.0, yaw), [x, 2.0, 0.0])


@pytest.mark.parametrize("kind", FILTERS)
def test_a_copied_filter_goes_its_own_way(kind):
    f = make_filter(dataclasses.replace(PadEstimatorConfig(), filter=kind))
    f.update(0.0, pad_at(1.0, 0.2), np.eye(6) * 1e-2)
    before = f.estimate()
    twin = copy.deepcopy(f)
    twin.update(0.5, pad_at(1.4, 0.5), np.eye(6) * 4e-2)
    after = f.estimate()
    np.testing.assert_array_equal(after[0].GetAsMatrix4(), before[0].GetAsMatrix4())
    for a, b in zip(after[1:], before[1:]):
        np.testing.assert_array_equal(a, b)
    # and the copy did move: towards the new measurement
    assert twin.estimate()[0].translation()[0] > 1.0


def test_a_copied_history_goes_its_own_way():
    h = StateHistory(length=0.5, period=0.01)
    h.add(0.00, hover(0.0, 0.0, 1.0))
    h.add(0.01, hover(0.1, 0.0, 1.0))
    twin = copy.deepcopy(h)
    for k in range(2, 80):                     # past the buffer's length: it wraps around
        twin.add(0.01 * k, hover(0.1 * k, 0.0, 1.0))
    assert h.count == 2
    np.testing.assert_allclose(h.pose_at(0.005).translation(), [0.05, 0.0, 1.0])
    assert h.pose_at(0.5) is None
    np.testing.assert_allclose(twin.pose_at(0.785).translation(), [7.85, 0.0, 1.0])


def test_a_copied_tracker_state_shares_nothing_a_frame_changes_in_place():
    config = dataclasses.replace(PadEstimatorConfig(), filter="kalman")
    state = EstimatorState(
        TrackerState(filter=make_filter(config),
                     estimate=PadEstimate(X_WA=pad_at(1.0, 0.2), t_last=0.0, visible=True,
                                          valid=True),
                     relative=PadRelative(capture_time=0.0, visible=True),
                     pixel=np.array([300.0, 200.0, 1.0])),
        StateHistory())
    state.tracker.filter.update(0.0, pad_at(1.0, 0.2), np.eye(6) * 1e-2)
    twin = copy.deepcopy(state)
    # what PadTracker.process does to the state in place at the start of every frame
    t = twin.tracker
    t.estimate.visible = t.relative.visible = False
    t.pixel[2] = 0.0
    t.estimate.v_W[:] = 1.0
    t.estimate.covariance[:] = 0.0
    t.filter.update(0.3, pad_at(1.5, 0.4), np.eye(6) * 1e-2)
    twin.history.add(0.3, hover(1.0, 2.0, 1.5))
    o = state.tracker
    assert o.estimate.visible and o.relative.visible and o.pixel[2] == 1.0
    np.testing.assert_array_equal(o.estimate.v_W, np.zeros(3))
    np.testing.assert_array_equal(o.estimate.covariance, np.eye(6))
    assert o.filter.t == 0.0 and state.history.count == 0
