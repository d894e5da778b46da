"""Dryden turbulence: the spectra and intensities of MIL-F-8785C, seeded and reproducible."""

import math

import numpy as np
import pytest
from scipy.signal import welch

from vioquad_drake.config.loader import ScenarioError
from vioquad_drake.config.scenario import load_scenario
from vioquad_drake.config.wind_config import KNOT, TurbulenceConfig, WindConfig
from vioquad_drake.vehicle.dryden_turbulence import (DrydenTurbulence, dryden_output,
                                                     dryden_psd, dryden_sigmas, dryden_step,
                                                     low_altitude_scales, stationary_state,
                                                     step_noise)


def series(n, dt, V, h, seed=3):
    L_u, L_v, L_w, _ = low_altitude_scales(h)
    x = stationary_state(step_noise(seed, 0))
    out = np.empty((n, 3))
    for k in range(n):
        x = dryden_step(x, step_noise(seed, k + 1), V * dt / L_u, V * dt / L_v, V * dt / L_w)
        out[k] = dryden_output(x)
    return out


def test_low_altitude_scales_are_the_standards():
    # MIL-F-8785C at h = 100 ft: L_w = 100 ft, L_u = 100 / (0.177 + 0.0823)^1.2 ft.
    L_u, L_v, L_w, ratio = low_altitude_scales(100 * 0.3048)
    assert L_w == pytest.approx(30.48)
    assert L_u == pytest.approx(100 / 0.2593 ** 1.2 * 0.3048, rel=1e-9) == L_v
    assert ratio == pytest.approx(1 / 0.2593 ** 0.4, rel=1e-9)
    # Below 10 ft every scale is held at its 10 ft value (the standard's lower bound).
    assert low_altitude_scales(0.5) == low_altitude_scales(10 * 0.3048)
    assert low_altitude_scales(0.0)[2] == pytest.approx(3.048)


def test_intensities_are_the_standards_w20():
    # sigma_w = 0.1 W20; light W20 = 15 kt, moderate 30 kt, severe 45 kt.
    for name, kt in (("light", 15.0), ("moderate", 30.0), ("severe", 45.0)):
        w20 = TurbulenceConfig(intensity=name).w20_mps()
        assert w20 == pytest.approx(kt * 0.514444)
        assert dryden_sigmas(20 * 0.3048, w20=w20)[2] == pytest.approx(0.1 * kt * KNOT)
    # sigma_u / sigma_w = 1 / (0.177 + 0.000823 h)^0.4; sigma given directly is horizontal.
    s = dryden_sigmas(10 * 0.3048, sigma=1.2)
    assert s[0] == s[1] == 1.2 and s[2] == pytest.approx(1.2 * (0.177 + 0.00823) ** 0.4)


DT, V, H = 0.05, 5.0, 3.0


@pytest.fixture(scope="module")
def long_series():
    return series(400_000, DT, V, H)          # 20000 s of turbulence flown through at 5 m/s


@pytest.mark.parametrize("axis, longitudinal", [(0, True), (1, False), (2, False)])
def test_spectrum_matches_the_dryden_psd(long_series, axis, longitudinal):
    """Welch over a long seeded series at 5 m/s, 3 m: within 20 % of Phi(omega) / V averaged
    over each octave from a quarter of the corner to eight times it. Welch's own scatter is
    about 7 % (1 sigma) at the lowest octave, less above; aliasing at the top about 2 %. The
    longitudinal and lateral shapes differ by 1.5 to 2 there, so a wrong shape fails."""
    x = long_series[:, axis]
    L = low_altitude_scales(H)[axis]
    f, P = welch(x, fs=1 / DT, nperseg=16384)      # one-sided, per Hz, unit sigma
    model = dryden_psd(2 * math.pi * f, 1.0, L, V, longitudinal) * 2 * math.pi    # per Hz
    corner = V / L / (2 * math.pi)
    edges = corner * 2.0 ** np.arange(-2.0, 3.5, 1.0)
    ratios = [P[band].mean() / model[band].mean()
              for band in ((f >= lo) & (f < hi) for lo, hi in zip(edges[:-1], edges[1:]))]
    assert len(ratios) == 5
    np.testing.assert_allclose(ratios, 1.0, atol=0.2)
    assert np.var(x) == pytest.approx(1.0, rel=0.1)            # unit variance


def system_output(config, seed, times, plant_state=None):
    system = DrydenTurbulence(config, seed)
    context = system.CreateDefaultContext()
    state = np.zeros(13)
    state[0] = 1.0
    state[6] = 3.0
    system.get_input_port().FixValue(context, state if plant_state is None else plant_state)
    from pydrake.systems.analysis import Simulator
    simulator = Simulator(system, context)
    out = []
    for t in times:
        simulator.AdvanceTo(t)
        out.append(system.get_output_port().Eval(context).copy())
    return np.array(out)


def test_seeded_and_reproducible():
    config = WindConfig(mean=[5.0, 0.0, 0.0], turbulence=TurbulenceConfig(intensity="light"))
    times = np.arange(0.1, 5.0, 0.1)
    a = system_output(config, 7, times)
    b = system_output(config, 7, times)
    c = system_output(config, 8, times)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 0.1


def test_hover_in_calm_air_still_moves_the_field():
    """At zero airspeed the field is carried at the reference airspeed: it decorrelates."""
    config = WindConfig(turbulence=TurbulenceConfig(sigma=1.0, reference_airspeed=1.0))
    out = system_output(config, 1, np.arange(1.0, 400.0, 1.0))
    assert np.all(np.isfinite(out))
    assert 0.5 < np.std(out[:, 0]) < 1.5              # sigma 1 m/s, L_u 23 m at 1 m/s
    assert np.std(out[:, 2]) > 0.2


def test_no_turbulence_is_the_mean_exactly():
    config = WindConfig(mean=[2.0, -1.0, 0.5])
    out = system_output(config, 3, [0.5, 2.0])
    np.testing.assert_array_equal(out, [[2.0, -1.0, 0.5]] * 2)


def test_system_intensities_at_the_vehicle():
    """Flown through at 5 m/s (the mean wind, vehicle at rest) at 3 m: horizontal RMS the
    sigma given, vertical RMS sigma_w = sigma (0.177 + 0.000823 h)^0.4, h held at 10 ft."""
    config = WindConfig(mean=[0.0, 5.0, 0.0], turbulence=TurbulenceConfig(sigma=1.0))
    out = system_output(config, 2, np.arange(0.5, 600.0, 0.5)) - [0.0, 5.0, 0.0]
    np.testing.assert_allclose(np.std(out[:, 0:2], axis=0), 1.0, rtol=0.25)
    assert np.std(out[:, 2]) == pytest.approx((0.177 + 0.00823) ** 0.4, rel=0.15)


def test_two_strengths_are_an_error():
    with pytest.raises(ScenarioError, match="turbulence.*one of intensity, w20 or sigma"):
        load_scenario("sim_landing", ["vehicle.wind.turbulence.intensity=light",
                                      "vehicle.wind.turbulence.sigma=1.0"])


@pytest.mark.parametrize("key", ["constant=[1, 0, 0]", "gust_std=0.3"])
def test_old_force_keys_say_what_replaced_them(key):
    with pytest.raises(ScenarioError, match=r"no longer read.*vehicle\.wind\.mean"):
        load_scenario("sim_landing", [f"vehicle.wind.{key}"])
