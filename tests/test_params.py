"""Parameter dataclasses, the vehicle presets (seed 001 Table I) and strict YAML loading."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from fourws_gym.config import from_dict, load_yaml, to_dict
from fourws_gym.params import (
    GRAVITY,
    ActuatorParams,
    EKFParams,
    SensorParams,
    TireParams,
    VehicleParams,
    available_vehicles,
    load_vehicle,
    preset_path,
)
from fourws_gym.physics import layout as L

# --------------------------------------------------------------------------------------
# presets


def test_presets_available() -> None:
    assert {"sedan", "4wdev"} <= set(available_vehicles())
    for name in ("sedan", "4wdev"):
        v = load_vehicle(name)
        assert isinstance(v, VehicleParams) and v.name == name
        assert load_vehicle(v) is v
        assert load_vehicle(preset_path(name)) == v


def test_4wdev_is_table_i_of_seed_001(fourwdev: VehicleParams) -> None:
    """m 1022 kg, J 1471 kg m^2, a 1.197 m, b 1.203 m, d 1.367 m; stiffnesses per tire
    -70000 / -90000 N/rad -> positive axle values 2 x 70000 / 2 x 90000."""
    v = fourwdev
    assert (v.mass, v.yaw_inertia, v.cg_to_front_axle, v.cg_to_rear_axle, v.track) == (
        1022.0,
        1471.0,
        1.197,
        1.203,
        1.367,
    )
    assert v.model == "two_track" and v.tire.model == "unitire"
    assert v.tire.cornering_stiffness_front == 2 * 70000.0
    assert v.tire.cornering_stiffness_rear == 2 * 90000.0
    assert v.tire.longitudinal_stiffness_front == 2 * 70000.0
    assert v.tire.longitudinal_stiffness_rear == 2 * 90000.0
    assert v.has_yaw_moment


def test_sedan_preset(sedan: VehicleParams) -> None:
    assert sedan.model == "single_track" and sedan.tire.model == "brush"
    assert not sedan.has_yaw_moment
    assert sedan.tire.cornering_stiffness_front > 0 and sedan.tire.cornering_stiffness_rear > 0
    assert sedan.understeer_gradient > 0  # understeering, as production sedans are


@pytest.mark.parametrize("name", ["sedan", "4wdev"])
def test_derived_quantities(name: str) -> None:
    v = load_vehicle(name)
    m, a, b = v.mass, v.cg_to_front_axle, v.cg_to_rear_axle
    cf, cr = v.tire.cornering_stiffness_front, v.tire.cornering_stiffness_rear
    ll = a + b
    assert v.wheelbase == pytest.approx(ll, rel=1e-15)
    assert v.static_load_front == pytest.approx(m * 9.81 * b / ll, rel=1e-14)
    assert v.static_load_rear == pytest.approx(m * 9.81 * a / ll, rel=1e-14)
    assert v.static_load_front + v.static_load_rear == pytest.approx(m * GRAVITY, rel=1e-14)
    assert v.understeer_gradient == pytest.approx(m / ll**2 * (b / cf - a / cr), rel=1e-14)
    # zero-sideslip ratio (-b + a m v^2/(C_r l)) changes sign at v_0
    v0 = v.zero_sideslip_speed
    assert -b + a * m * v0**2 / (cr * ll) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("name", ["sedan", "4wdev"])
def test_to_array_layout(name: str) -> None:
    v = load_vehicle(name)
    p = v.to_array()
    assert p.shape == (L.NP,) and p.dtype == np.float64 and np.all(np.isfinite(p))
    expect = {
        L.P_M: v.mass,
        L.P_IZ: v.yaw_inertia,
        L.P_A: v.cg_to_front_axle,
        L.P_B: v.cg_to_rear_axle,
        L.P_H: v.cg_height,
        L.P_TRACK: v.track,
        L.P_CF: v.tire.cornering_stiffness_front,
        L.P_CR: v.tire.cornering_stiffness_rear,
        L.P_KXF: v.tire.longitudinal_stiffness_front,
        L.P_KXR: v.tire.longitudinal_stiffness_rear,
        L.P_E: v.tire.curvature_factor,
        L.P_SPLIT: v.drive_split_front,
        L.P_BSPLIT: v.brake_split_front,
        L.P_ROLLF: v.roll_stiffness_front_share,
        L.P_RATIO: v.steering_ratio,
        L.P_VMIN: v.min_speed,
        L.P_RMAX: v.actuators.rear_steer_max,
        L.P_RRATE: v.actuators.rear_steer_rate_max,
        L.P_RTAU: v.actuators.rear_steer_time_constant,
        L.P_OMAX: v.actuators.front_overlay_max,
        L.P_ORATE: v.actuators.front_overlay_rate_max,
        L.P_OTAU: v.actuators.front_overlay_time_constant,
        L.P_MMAX: v.actuators.yaw_moment_max,
        L.P_MRATE: v.actuators.yaw_moment_rate_max,
        L.P_MTAU: v.actuators.yaw_moment_time_constant,
        L.P_DFMAX: v.road_wheel_angle_max,
        L.P_MODEL: L.MODEL_TWO_TRACK if v.model == "two_track" else L.MODEL_SINGLE_TRACK,
        L.P_TIRE: {"linear": L.TIRE_LINEAR, "brush": L.TIRE_BRUSH, "unitire": L.TIRE_UNITIRE}[
            v.tire.model
        ],
    }
    assert sorted(expect) == list(range(L.NP))
    for i, val in expect.items():
        assert p[i] == val, i


def test_frozen_and_validated_copies(sedan: VehicleParams) -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        sedan.mass = 1.0  # type: ignore[misc]
    heavier = sedan.with_changes(mass=2000.0)
    assert heavier.mass == 2000.0 and sedan.mass == 1564.0
    with pytest.raises(ValueError, match=r"mass=-5\.0"):
        sedan.with_changes(mass=-5.0)


# --------------------------------------------------------------------------------------
# dataclass validation: a bad value raises naming the field, the value and the range


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("mass", 0.0),
        ("mass", 2.0e4),
        ("yaw_inertia", -1.0),
        ("cg_to_front_axle", 0.0),
        ("cg_to_rear_axle", 7.0),
        ("cg_height", -0.1),
        ("track", 0.1),
        ("steering_ratio", 0.5),
        ("drive_split_front", 1.5),
        ("brake_split_front", -0.2),
        ("roll_stiffness_front_share", 2.0),
        ("min_speed", 0.0),
        ("road_wheel_angle_max", 0.0),
        ("road_wheel_angle_max", math.radians(61.0)),
        ("mass", math.nan),
        ("track", math.inf),
    ],
)
def test_vehicle_field_out_of_range(sedan: VehicleParams, field: str, value: float) -> None:
    with pytest.raises(ValueError) as exc:
        dataclasses.replace(sedan, **{field: value})
    msg = str(exc.value)
    assert f"{field}={value!r}" in msg
    if math.isfinite(value):
        assert "allowed" in msg


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("cornering_stiffness_front", 0.0),
        ("cornering_stiffness_rear", -7.0e4),
        ("longitudinal_stiffness_front", 1.0e8),
        ("longitudinal_stiffness_rear", math.nan),
        ("curvature_factor", 3.0),
    ],
)
def test_tire_field_out_of_range(sedan: VehicleParams, field: str, value: float) -> None:
    """Seed 001's negative stiffness (-70000) must be rejected, not silently flipped."""
    with pytest.raises(ValueError, match=rf"{field}={value!r}"):
        dataclasses.replace(sedan.tire, **{field: value})


def test_tire_model_and_chassis_names(sedan: VehicleParams) -> None:
    with pytest.raises(ValueError, match="model='magic'"):
        dataclasses.replace(sedan.tire, model="magic")
    with pytest.raises(ValueError, match="model='three_track'"):
        dataclasses.replace(sedan, model="three_track")
    with pytest.raises(ValueError, match="tire="):
        dataclasses.replace(sedan, tire="brush")


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rear_steer_max", -0.1),
        ("rear_steer_max", 1.0),
        ("rear_steer_rate_max", 0.0),
        ("rear_steer_time_constant", 0.0),
        ("yaw_moment_max", -1.0),
        ("front_overlay_max", math.nan),
    ],
)
def test_actuator_field_out_of_range(sedan: VehicleParams, field: str, value: float) -> None:
    with pytest.raises(ValueError, match=rf"{field}={value!r}"):
        dataclasses.replace(sedan.actuators, **{field: value})


def test_sensor_and_ekf_params_validation() -> None:
    with pytest.raises(ValueError, match=r"yaw_rate_noise_std=-0\.1"):
        SensorParams(yaw_rate_noise_std=-0.1)
    with pytest.raises(ValueError, match=r"process_noise_std\[1\]=0\.0"):
        EKFParams(process_noise_std=(1e-3, 0.0, 1e-2))
    with pytest.raises(ValueError, match=r"measurement_noise_std"):
        EKFParams(measurement_noise_std=(0.1,))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"initial_std\[2\]=nan"):
        EKFParams(initial_std=(0.1, 0.1, math.nan))
    # issue 21: a measurement variance below 1e-12 is lost in double precision (the filter
    # chased the accelerometer's noise to NaN); the bound is part of the message
    with pytest.raises(ValueError, match=r"measurement_noise_std\[0\]=1e-07 is out of range; allowed: 1e-06 <= "):
        EKFParams(measurement_noise_std=(1e-7, 0.005))
    assert EKFParams(measurement_noise_std=(1e-6, 1e-6)).R[0, 0] == 1e-12


def test_road_wheel_angle_max_default_and_vehicle_files_without_it(tmp_path: Path, sedan: VehicleParams) -> None:
    """The rack's end stop: 45 deg in both presets (a ratio of 16 reaches it at 720 deg, the
    largest steering-wheel angle a maneuver may command); a vehicle file written before the
    field existed loads with that default (the one key a file may leave out)."""
    assert sedan.road_wheel_angle_max == pytest.approx(math.radians(45.0), rel=1e-9)
    assert load_vehicle("4wdev").road_wheel_angle_max == pytest.approx(math.radians(45.0), rel=1e-9)
    assert sedan.steering_wheel_max == math.radians(720.0)
    assert sedan.with_changes(steering_ratio=2.0).steering_wheel_max == pytest.approx(math.radians(90.0))
    lines = [ln for ln in preset_text().splitlines() if not ln.startswith("road_wheel_angle_max:")]
    old = load_vehicle(write(tmp_path, "\n".join(lines) + "\n", "old_car.yaml"))
    assert old.road_wheel_angle_max == math.radians(45.0)
    assert dataclasses.replace(old, road_wheel_angle_max=sedan.road_wheel_angle_max) == sedan


# --------------------------------------------------------------------------------------
# YAML: strict loading; errors name the file, the key and the value


def preset_text(name: str = "sedan") -> str:
    return (preset_path(name)).read_text()


def write(tmp_path: Path, text: str, name: str = "vehicle.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_yaml_round_trip(tmp_path: Path, sedan: VehicleParams, fourwdev: VehicleParams) -> None:
    for v in (sedan, fourwdev):
        path = write(tmp_path, yaml.safe_dump(to_dict(v)), f"{v.name}_copy.yaml")
        assert load_yaml(VehicleParams, path) == v
        assert load_vehicle(path) == v
        assert from_dict(VehicleParams, to_dict(v)) == v


def test_yaml_unknown_key(tmp_path: Path) -> None:
    path = write(tmp_path, preset_text() + "mas: 1564.0\n")
    with pytest.raises(ValueError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert str(path) in msg and "'mas'" in msg and "unknown" in msg


def test_yaml_unknown_nested_key(tmp_path: Path) -> None:
    text = preset_text().replace("  model: brush\n", "  model: brush\n  stifness: 1.0e+5\n")
    path = write(tmp_path, text)
    with pytest.raises(ValueError) as exc:
        load_yaml(VehicleParams, path)
    msg = str(exc.value)
    assert str(path) in msg and "tire" in msg and "'stifness'" in msg


def test_yaml_missing_key(tmp_path: Path) -> None:
    lines = [ln for ln in preset_text().splitlines() if not ln.startswith("track:")]
    path = write(tmp_path, "\n".join(lines) + "\n")
    with pytest.raises(ValueError) as exc:
        load_yaml(VehicleParams, path)
    msg = str(exc.value)
    assert str(path) in msg and "missing" in msg and "'track'" in msg


def test_yaml_1e5_is_a_number(tmp_path: Path) -> None:
    """PyYAML alone reads 1e5 (no dot, no sign) as the string '1e5'; our loader reads YAML 1.2
    floats, so the preset takes it as 100 000. A quoted '1e5' stays a string: rejected with
    a hint."""
    text = preset_text().replace("cornering_stiffness_front: 1.4e+5", "cornering_stiffness_front: 1e5")
    path = write(tmp_path, text)
    assert yaml.safe_load(path.read_text())["tire"]["cornering_stiffness_front"] == "1e5"
    assert load_vehicle(path).tire.cornering_stiffness_front == 1.0e5
    path = write(tmp_path, text.replace(": 1e5", ": '1e5'"), "quoted.yaml")
    with pytest.raises(ValueError) as exc:
        load_yaml(VehicleParams, path)
    msg = str(exc.value)
    assert str(path) in msg and "tire.cornering_stiffness_front" in msg and "'1e5'" in msg
    assert "1.0e+5" in msg  # the hint


@pytest.mark.parametrize(
    ("old", "new", "key", "value"),
    [
        ("mass: 1564.0", "mass: true", "mass", "True"),
        ("model: single_track", "model: bicycle", "model", "'bicycle'"),
        ("name: sedan", "name: 5", "name", "5"),
        ("min_speed: 3.0", "min_speed: [3.0]", "min_speed", "[3.0]"),
    ],
)
def test_yaml_wrong_types(tmp_path: Path, old: str, new: str, key: str, value: str) -> None:
    text = preset_text()
    assert old in text
    path = write(tmp_path, text.replace(old, new))
    with pytest.raises(ValueError) as exc:
        load_yaml(VehicleParams, path)
    msg = str(exc.value)
    assert str(path) in msg and f"{key}={value}" in msg


@pytest.mark.parametrize(
    ("old", "new", "key", "value"),
    [
        ("mass: 1564.0", "mass: 1.0e+6", "mass", "1000000.0"),
        (
            "cornering_stiffness_rear: 1.4e+5",
            "cornering_stiffness_rear: -7.0e+4",
            "cornering_stiffness_rear",
            "-70000.0",
        ),
        ("rear_steer_max: 0.0873", "rear_steer_max: 0.9", "rear_steer_max", "0.9"),
    ],
)
def test_yaml_out_of_range(tmp_path: Path, old: str, new: str, key: str, value: str) -> None:
    text = preset_text()
    assert old in text
    path = write(tmp_path, text.replace(old, new))
    with pytest.raises(ValueError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert str(path) in msg and f"{key}={value}" in msg and "allowed" in msg


def test_yaml_not_a_mapping_and_bad_syntax(tmp_path: Path) -> None:
    path = write(tmp_path, "- 1\n- 2\n", "list.yaml")
    with pytest.raises(ValueError, match=str(path).replace("\\", "\\\\")):
        load_yaml(VehicleParams, path)
    path = write(tmp_path, "mass: [1, 2\n", "broken.yaml")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_yaml(VehicleParams, path)


def test_unknown_preset_name() -> None:
    with pytest.raises(ValueError, match=r"'limousine'.*available"):
        load_vehicle("limousine")


def test_from_dict_names_source() -> None:
    data = to_dict(SensorParams()) | {"gyro_bias_std": "0.1"}
    with pytest.raises(ValueError, match=r"sensors\.yaml\.gyro_bias_std='0\.1'"):
        from_dict(SensorParams, data, source="sensors.yaml")
    assert from_dict(TireParams, to_dict(load_vehicle("sedan").tire)).model == "brush"
    assert (
        from_dict(ActuatorParams, to_dict(load_vehicle("4wdev").actuators)).yaw_moment_max == 1500.0
    )
    ekf = from_dict(
        EKFParams,
        {
            "process_noise_std": [1e-3, 2e-3, 3e-3],
            "measurement_noise_std": [0.2, 0.01],
            "initial_std": [0.1, 0.1, 1.0],
        },
    )
    assert ekf.process_noise_std == (1e-3, 2e-3, 3e-3)
