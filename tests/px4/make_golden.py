"""Writes services/lib/px4/tests/golden.txt: each line a name and the hex
of one sample as PyPI `cyclonedds` serializes it (encapsulation header
first). Run: python3 tests/px4/make_golden.py (in an environment with
`cyclonedds`; the px4 test provisions one)."""

import math
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import px4_types as t  # noqa: E402

samples = {
    "sensor_combined": t.SensorCombined(
        timestamp=123_456_789_012,
        gyro_rad=[0.125, -0.25, 1.5],
        gyro_integral_dt=4000,
        accelerometer_timestamp_relative=-120,
        accelerometer_m_s2=[0.5, -0.75, -9.8125],
        accelerometer_integral_dt=4000,
        accelerometer_clipping=1,
        gyro_clipping=4,
        accel_calibration_count=7,
        gyro_calibration_count=9,
    ),
    "vehicle_odometry": t.VehicleOdometry(
        timestamp=2_000_000_123,
        timestamp_sample=2_000_000_001,
        pose_frame=1,
        position=[1.5, -2.25, -0.375],
        q=[0.5, 0.5, -0.5, 0.5],
        velocity_frame=1,
        velocity=[0.25, 0.5, -0.125],
        angular_velocity=[0.0625, -0.5, 2.0],
        position_variance=[0.0001, 0.0004, 0.0009],
        orientation_variance=[0.01, 0.02, 0.03],
        velocity_variance=[0.5, 0.25, 0.125],
        reset_counter=3,
        quality=-5,
    ),
    "actuator_motors": t.ActuatorMotors(
        timestamp=77_000_001,
        timestamp_sample=77_000_000,
        reversible_flags=0x0102,
        control=[0.0, 0.125, 0.25, 0.5, 0.75, 1.0] + [math.nan] * 6,
    ),
    "offboard_control_mode": t.OffboardControlMode(
        timestamp=99_999_999_999,
        position=False,
        velocity=True,
        acceleration=False,
        attitude=False,
        body_rate=True,
        thrust_and_torque=False,
        direct_actuator=True,
    ),
    "vehicle_command": t.VehicleCommand(
        timestamp=5_000_000_000,
        param1=1.0,
        param2=6.0,
        param3=-0.5,
        param4=0.25,
        param5=47.397742,
        param6=8.545594,
        param7=488.5,
        command=176,
        target_system=1,
        target_component=1,
        source_system=255,
        source_component=190,
        confirmation=2,
        from_external=True,
    ),
}
for release in ["1.15", "1.16", "1.18"]:
    cls, names = t.vehicle_status_type(release)
    values = {}
    for i, n in enumerate(names):
        ann = cls.__annotations__[n]
        values[n] = (i % 2 == 0) if ann is bool else (i * 37 + 11) % 200
    values.update(timestamp=31_415_926_535, arming_state=2, nav_state=14, failsafe=True,
                  pre_flight_checks_pass=True)
    samples[f"vehicle_status_{release}"] = cls(**values)

out = pathlib.Path(__file__).resolve().parents[2] / "services/lib/px4/tests/golden.txt"
lines = [f"{name} {s.serialize().hex()}" for name, s in samples.items()]
out.write_text("# made by tests/px4/make_golden.py with PyPI cyclonedds; do not edit\n" + "\n".join(lines) + "\n")
print(f"wrote {len(lines)} samples to {out}")
