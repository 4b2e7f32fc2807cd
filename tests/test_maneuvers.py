"""Maneuver profiles: FMVSS 126 sine with dwell, ramp-step, sines, multisine, tables and CSV,
speed and friction profiles, all evaluated through Maneuver.to_arrays and the kernel-side
steering_wheel_at / speed_at / friction_at against formulas written here."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from fourws_gym import maneuvers as M


def sw_series(profile: M.SteeringProfile, t: np.ndarray, duration: float = 20.0) -> np.ndarray:
    man = M.Maneuver(profile, M.SpeedProfile(20.0), M.FrictionProfile(1.0), duration)
    s, tab = man.to_arrays()
    return np.array([M.steering_wheel_at(s, tab, float(ti)) for ti in t])


def man_arrays(man: M.Maneuver) -> tuple[np.ndarray, np.ndarray]:
    return man.to_arrays()


# --------------------------------------------------------------------------------------
# FMVSS 126 sine with dwell


@pytest.mark.parametrize("amp", [90.0, -150.0])
def test_sine_with_dwell_fmvss126_timing(amp: float) -> None:
    """0.7 Hz, 500 ms dwell: 3/4 period of a sine, the second peak held for the dwell, the last
    quarter period, zero; steering completes 1/f + dwell = 1.9286 s after the start."""
    f, dwell, t0 = 0.7, 0.5, 1.0
    prof = M.sine_with_dwell(amp, f, dwell, t0)
    A = math.radians(amp)
    t_end = t0 + 1.0 / f + dwell
    assert t_end - t0 == pytest.approx(1.9286, abs=1e-4)
    t = np.arange(0.0, 5.0, 0.0005)
    sw = sw_series(prof, t)
    tt = t - t0
    t34 = 0.75 / f
    expect = np.where(
        tt < 0,
        0.0,
        np.where(
            tt < t34,
            A * np.sin(2 * np.pi * f * tt),
            np.where(
                tt < t34 + dwell,
                -A,
                np.where(tt < 1 / f + dwell, A * np.sin(2 * np.pi * f * (tt - dwell)), 0.0),
            ),
        ),
    )
    np.testing.assert_allclose(sw, expect, rtol=0, atol=1e-12)
    # first peak +A at t0 + 1/(4f), second peak -A reached at t0 + 3/(4f) and held
    assert float(
        M.steering_wheel_at(
            *man_arrays(M.Maneuver(prof, M.SpeedProfile(20.0), M.FrictionProfile(1.0), 9.0)),
            t0 + 0.25 / f,
        )
    ) == pytest.approx(A, rel=1e-12)
    dwell_part = (tt >= t34) & (tt < t34 + dwell)
    assert np.all(sw[dwell_part] == -A)
    assert dwell_part.sum() == pytest.approx(dwell / 0.0005, abs=2)
    # continuous everywhere (max jump per 0.5 ms sample bounded by the sine slope)
    assert np.max(np.abs(np.diff(sw))) <= 2 * np.pi * f * abs(A) * 0.0005 * 1.001
    # zero before the start and after completion, not zero just before completion
    assert np.all(sw[t < t0] == 0.0) and np.all(sw[t >= t_end + 1e-9] == 0.0)
    assert abs(sw[np.searchsorted(t, t_end - 0.05)]) > 0.0
    # the steer's sign: positive amplitude turns left first (ISO 8855: positive = left)
    assert np.sign(sw[np.searchsorted(t, t0 + 0.1)]) == np.sign(amp)


# --------------------------------------------------------------------------------------
# ramp-step


@pytest.mark.parametrize(("amp", "rate"), [(86.0, 500.0), (-40.0, 100.0), (270.0, 13.5)])
def test_ramp_step_rate(amp: float, rate: float) -> None:
    """ISO 7401 ramp-step: 0 until t0, then |sw| grows at rate until the amplitude, held."""
    t0 = 0.5
    prof = M.step_steer(amp, rate_deg_s=rate, t0=t0)
    t_ramp = abs(amp) / rate
    t = np.linspace(0.0, t0 + t_ramp + 2.0, 4001)
    sw = np.degrees(sw_series(prof, t, duration=t[-1] + 1))
    expect = np.sign(amp) * np.clip((t - t0) * rate, 0.0, abs(amp))
    np.testing.assert_allclose(sw, expect, rtol=0, atol=1e-9)
    ramp = (t > t0 + 0.01 * t_ramp) & (t < t0 + 0.99 * t_ramp)
    slope = np.diff(sw[ramp]) / np.diff(t[ramp])
    np.testing.assert_allclose(slope, np.sign(amp) * rate, rtol=1e-9)
    # ramp_steer is a slow ramp-step
    slow = sw_series(M.ramp_steer(13.5, t0=0.5, max_deg=100.0), np.array([0.5 + 2.0]))
    assert math.degrees(float(slow[0])) == pytest.approx(27.0, rel=1e-12)


# --------------------------------------------------------------------------------------
# other steering profiles, through to_arrays


def test_constant_sine_single_sine_multisine() -> None:
    t = np.linspace(0.0, 8.0, 1601)
    A = math.radians(30.0)
    np.testing.assert_allclose(sw_series(M.constant_steer(30.0), t), A, rtol=1e-15)
    f, t0 = 0.4, 1.0
    expect = np.where(t < t0, 0.0, A * np.sin(2 * np.pi * f * (t - t0)))
    np.testing.assert_allclose(sw_series(M.sine_steer(30.0, f, t0), t), expect, atol=1e-12)
    expect = np.where((t < t0) | (t >= t0 + 1 / f), 0.0, A * np.sin(2 * np.pi * f * (t - t0)))
    np.testing.assert_allclose(sw_series(M.single_sine(30.0, f, t0), t), expect, atol=1e-12)
    amps, freqs, phases = (10.0, 5.0, 2.0), (0.2, 0.7, 1.9), (0.0, 1.0, -2.0)
    prof = M.multisine(amps, freqs, phases, t0=0.5)
    tt = np.maximum(t - 0.5, 0.0)
    acc = sum(
        math.radians(a) * np.sin(2 * np.pi * fr * tt + ph)
        for a, fr, ph in zip(amps, freqs, phases, strict=True)
    )
    expect = np.where(t < 0.5, 0.0, acc * np.minimum(tt, 1.0))
    np.testing.assert_allclose(sw_series(prof, t), expect, atol=1e-12)
    with pytest.raises(ValueError, match="multisine"):
        M.multisine((1.0,) * 5, (0.1,) * 5, (0.0,) * 5)


# --------------------------------------------------------------------------------------
# tables and CSV


def test_table_steer_round_trip() -> None:
    t_s = np.array([0.0, 0.3, 1.0, 1.05, 2.5])
    deg = np.array([0.0, 20.0, -45.0, -40.0, 10.0])
    prof = M.table_steer(t_s, deg, dt=0.01)
    t = np.linspace(0.0, 4.0, 801)
    np.testing.assert_allclose(sw_series(prof, t), np.radians(np.interp(t, t_s, deg)), atol=1e-12)


def test_table_steer_from_csv_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    t_s = np.round(np.arange(0.0, 3.0, 0.05), 10)
    deg = np.round(rng.uniform(-90.0, 90.0, t_s.size), 6)
    path = tmp_path / "steer.csv"
    with path.open("w") as fh:
        fh.write("t_s,steering_wheel_deg\n")
        for ti, di in zip(t_s, deg, strict=True):
            fh.write(f"{float(ti)!r},{float(di)!r}\n")
    prof = M.table_steer_from_csv(path, dt=0.01)
    assert prof == M.table_steer(t_s, deg, dt=0.01)
    np.testing.assert_allclose(sw_series(prof, t_s), np.radians(deg), atol=1e-12)
    t = rng.uniform(0.0, 3.5, 500)
    np.testing.assert_allclose(sw_series(prof, t), np.radians(np.interp(t, t_s, deg)), atol=1e-9)


def test_csv_errors(tmp_path: Path) -> None:
    bad_cols = tmp_path / "cols.csv"
    bad_cols.write_text("time,angle\n0,1\n1,2\n")
    with pytest.raises(ValueError, match="t_s and steering_wheel_deg"):
        M.table_steer_from_csv(bad_cols)
    bad_val = tmp_path / "val.csv"
    bad_val.write_text("t_s,steering_wheel_deg\n0,1\n1,abc\n")
    with pytest.raises(ValueError, match=r"line 3: steering_wheel_deg='abc' is not a number"):
        M.table_steer_from_csv(bad_val)
    with pytest.raises(ValueError, match="increasing"):
        M.table_steer(np.array([0.0, 1.0, 1.0]), np.array([0.0, 1.0, 2.0]))
    with pytest.raises(ValueError, match="start at 0"):
        M.table_steer(np.array([0.5, 1.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="NaN"):
        M.table_steer(np.array([0.0, 1.0]), np.array([0.0, math.nan]))


# --------------------------------------------------------------------------------------
# speed and friction


def test_speed_profile_window_and_table() -> None:
    sp = M.SpeedProfile(20.0, accel=-2.0, t_start=1.0, t_end=4.0)
    man = M.Maneuver(M.constant_steer(0.0), sp, M.FrictionProfile(1.0), 10.0)
    s, tab = man.to_arrays()
    for t in np.linspace(0.0, 6.0, 121):
        v, a = M.speed_at(s, tab, float(t))
        assert v == pytest.approx(20.0 - 2.0 * (min(max(t, 1.0), 4.0) - 1.0), rel=1e-12)
        assert a == (-2.0 if 1.0 <= t < 4.0 else 0.0)
    assert M.SpeedProfile.from_kmh(72.0).speed == pytest.approx(20.0, rel=1e-15)
    # a table in km/h
    t_s = np.array([0.0, 2.0, 5.0])
    kmh = np.array([50.0, 80.0, 80.0])
    spt = M.SpeedProfile.from_series(t_s, kmh, dt=0.01)
    man = M.Maneuver(M.constant_steer(0.0), spt, M.FrictionProfile(1.0), 6.0)
    s, tab = man.to_arrays()
    for t in (0.0, 0.5, 1.999, 3.0, 7.0):
        v, a = M.speed_at(s, tab, t)
        assert v == pytest.approx(float(np.interp(t, t_s, kmh)) / 3.6, rel=1e-9)
    v, a = M.speed_at(s, tab, 1.0)
    assert a == pytest.approx(30.0 / 3.6 / 2.0, rel=1e-6)
    with pytest.raises(ValueError, match="final speed"):
        M.SpeedProfile(10.0, accel=-5.0, t_start=0.0, t_end=2.0)


def test_friction_profile_jump_and_table() -> None:
    fr = M.FrictionProfile(1.0, mu_after=0.3, t_jump=2.0)
    man = M.Maneuver(M.constant_steer(0.0), M.SpeedProfile(20.0), fr, 5.0)
    s, tab = man.to_arrays()
    assert M.friction_at(s, tab, 1.999) == 1.0
    assert M.friction_at(s, tab, 2.0) == 0.3
    s, tab = M.Maneuver(
        M.constant_steer(0.0), M.SpeedProfile(20.0), M.FrictionProfile(0.6), 5.0
    ).to_arrays()
    assert M.friction_at(s, tab, 1.0e6) == 0.6
    t_s, mus = np.array([0.0, 1.0, 3.0]), np.array([1.0, 0.2, 0.8])
    frt = M.FrictionProfile.from_series(t_s, mus)
    s, tab = M.Maneuver(M.constant_steer(0.0), M.SpeedProfile(20.0), frt, 5.0).to_arrays()
    for t in np.linspace(0.0, 4.0, 41):
        assert M.friction_at(s, tab, float(t)) == pytest.approx(
            float(np.interp(t, t_s, mus)), rel=1e-9
        )
    with pytest.raises(ValueError, match="mu_after"):
        M.FrictionProfile(1.0, mu_after=2.0)


def test_all_tables_in_one_maneuver() -> None:
    """Steering, speed and friction tables share one spacing and evaluate independently."""
    t_s = np.array([0.0, 1.0, 2.0])
    man = M.Maneuver(
        M.table_steer(t_s, np.array([0.0, 10.0, 0.0])),
        M.SpeedProfile.from_series(t_s, np.array([36.0, 72.0, 72.0])),
        M.FrictionProfile.from_series(np.array([0.0, 3.0]), np.array([1.0, 0.4])),
        3.0,
    )
    s, tab = man.to_arrays()
    assert tab.shape == (3, man.table_length)
    assert M.steering_wheel_at(s, tab, 1.5) == pytest.approx(math.radians(5.0), rel=1e-9)
    assert M.speed_at(s, tab, 0.5)[0] == pytest.approx(15.0, rel=1e-9)
    assert M.friction_at(s, tab, 1.5) == pytest.approx(0.7, rel=1e-9)
    # padding keeps the values
    s2, tab2 = man.to_arrays(table_length=man.table_length + 50)
    assert M.friction_at(s2, tab2, 2.9) == pytest.approx(M.friction_at(s, tab, 2.9), rel=1e-12)
    with pytest.raises(ValueError, match="table_length"):
        man.to_arrays(table_length=2)
    with pytest.raises(ValueError, match="spacing"):
        M.Maneuver(
            M.table_steer(t_s, t_s, dt=0.01),
            M.SpeedProfile.from_series(t_s, 3.6 * (t_s + 10), dt=0.02),
            M.FrictionProfile(1.0),
            3.0,
        )


def test_maneuver_validation() -> None:
    with pytest.raises(ValueError, match="amplitude"):
        M.step_steer(math.nan)
    with pytest.raises(ValueError, match="amplitude"):
        M.constant_steer(1000.0)
    with pytest.raises(ValueError, match="rate_deg_s"):
        M.step_steer(10.0, rate_deg_s=0.0)
    with pytest.raises(ValueError, match="freq_hz"):
        M.sine_with_dwell(10.0, freq_hz=0.0)
    with pytest.raises(ValueError, match="speed"):
        M.SpeedProfile(math.inf)
    with pytest.raises(ValueError, match="duration"):
        M.Maneuver(M.constant_steer(0.0), M.SpeedProfile(20.0), M.FrictionProfile(1.0), 0.0)
    with pytest.raises(ValueError, match="steering"):
        M.Maneuver("step", M.SpeedProfile(20.0), M.FrictionProfile(1.0), 1.0)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------
# The standards' maneuvers as the standards run them (scenarios.py)


def test_fmvss126_series_as_the_standard_runs_it() -> None:
    """S7.9: amplitudes 1.5 A, 2 A, ... (steps of 0.5 A) up to max(6.5 A, 270 deg) capped at
    300 deg, each left first and right first; 80 km/h; throttle released at the beginning of
    steer (coast from BOS = t0)."""
    from fourws_gym import load_vehicle
    from fourws_gym.scenarios import FMVSS126_T0, fmvss126_series, slowly_increasing_steer

    veh = load_vehicle("sedan")
    a = slowly_increasing_steer(veh).a_deg
    runs = fmvss126_series(veh)
    amps = sorted({round(amp, 9) for amp, _, _ in runs})
    assert amps[0] == pytest.approx(1.5 * a)
    steps = np.diff(amps[:-1])
    np.testing.assert_allclose(steps, 0.5 * a, rtol=1e-9)
    assert amps[-1] == pytest.approx(min(max(6.5 * a, 270.0), 300.0))
    assert amps[-2] < amps[-1] <= amps[-2] + 0.5 * a + 1e-9
    assert len(runs) == 2 * len(amps)
    for amp, _, man in runs[:2]:
        s, tab = man.to_arrays()
        first = [math.degrees(M.steering_wheel_at(s, tab, t)) for t in (FMVSS126_T0 + 0.2,)]
        assert abs(first[0]) > 0.5 * amp
        assert man.speed.speed == pytest.approx(80.0 / 3.6)
        assert man.speed.coast_from == pytest.approx(FMVSS126_T0)
    signs = {np.sign(M.steering_wheel_at(*m.to_arrays(), FMVSS126_T0 + 0.2)) for _, _, m in runs[:2]}
    assert signs == {1.0, -1.0}


def test_fishhook_amplitude_reversal_and_coasting() -> None:
    """NHTSA fishhook: 6.5 A at 720 deg/s, a dwell, reversal to -6.5 A, hold, coasting."""
    from fourws_gym import load_vehicle
    from fourws_gym.scenarios import make_scenario, slowly_increasing_steer

    veh = load_vehicle("sedan")
    amp = 6.5 * slowly_increasing_steer(veh).a_deg
    man = make_scenario("fishhook_80", veh)
    s, tab = man.to_arrays()
    t = np.arange(0.0, man.duration, 0.01)
    sw = np.degrees([M.steering_wheel_at(s, tab, float(x)) for x in t])  # [deg]
    assert sw.max() == pytest.approx(amp, rel=1e-6)
    assert sw.min() == pytest.approx(-amp, rel=1e-6)
    assert t[np.argmax(sw)] < t[np.argmin(sw)]  # first one way, then the reversal
    rate = np.abs(np.diff(sw)).max() / 0.01
    assert rate == pytest.approx(720.0, rel=0.02)
    assert man.speed.speed == pytest.approx(80.0 / 3.6) and man.speed.coast_from == pytest.approx(0.5)
