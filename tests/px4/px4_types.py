"""PX4's messages as PyPI `cyclonedds` declares them: an encoder and
decoder independent of rollo's, field for field as `px4_msgs/msg/*.msg`
(constants are not serialized), with PX4's DDS type names.

VehicleStatus is given for each layout rollo supports (1.15, 1.16/1.17,
1.18/main); the field lists are copied from the px4_msgs release branches.
"""

import types
from dataclasses import dataclass

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, float64, int8, int32, uint8, uint16, uint32, uint64


@dataclass
class SensorCombined(IdlStruct, typename="px4_msgs::msg::dds_::SensorCombined_"):
    timestamp: uint64
    gyro_rad: array[float32, 3]
    gyro_integral_dt: uint32
    accelerometer_timestamp_relative: int32
    accelerometer_m_s2: array[float32, 3]
    accelerometer_integral_dt: uint32
    accelerometer_clipping: uint8
    gyro_clipping: uint8
    accel_calibration_count: uint8
    gyro_calibration_count: uint8


@dataclass
class VehicleOdometry(IdlStruct, typename="px4_msgs::msg::dds_::VehicleOdometry_"):
    timestamp: uint64
    timestamp_sample: uint64
    pose_frame: uint8
    position: array[float32, 3]
    q: array[float32, 4]
    velocity_frame: uint8
    velocity: array[float32, 3]
    angular_velocity: array[float32, 3]
    position_variance: array[float32, 3]
    orientation_variance: array[float32, 3]
    velocity_variance: array[float32, 3]
    reset_counter: uint8
    quality: int8


@dataclass
class ActuatorMotors(IdlStruct, typename="px4_msgs::msg::dds_::ActuatorMotors_"):
    timestamp: uint64
    timestamp_sample: uint64
    reversible_flags: uint16
    control: array[float32, 12]


@dataclass
class OffboardControlMode(IdlStruct, typename="px4_msgs::msg::dds_::OffboardControlMode_"):
    timestamp: uint64
    position: bool
    velocity: bool
    acceleration: bool
    attitude: bool
    body_rate: bool
    thrust_and_torque: bool
    direct_actuator: bool


@dataclass
class VehicleCommand(IdlStruct, typename="px4_msgs::msg::dds_::VehicleCommand_"):
    timestamp: uint64
    param1: float32
    param2: float32
    param3: float32
    param4: float32
    param5: float64
    param6: float64
    param7: float32
    command: uint32
    target_system: uint8
    target_component: uint8
    source_system: uint8
    source_component: uint16
    confirmation: uint8
    from_external: bool


_STATUS_HEAD = """timestamp:uint64 armed_time:uint64 takeoff_time:uint64 arming_state:uint8
latest_arming_reason:uint8 latest_disarming_reason:uint8 nav_state_timestamp:uint64
nav_state_user_intention:uint8 nav_state:uint8"""
_STATUS_TAIL_COMMON = """hil_state:uint8 vehicle_type:uint8 failsafe:bool failsafe_and_user_took_over:bool
failsafe_defer_state:uint8 gcs_connection_lost:bool gcs_connection_lost_counter:uint8
high_latency_data_link_lost:bool is_vtol:bool is_vtol_tailsitter:bool in_transition_mode:bool
in_transition_to_fw:bool system_type:uint8 system_id:uint8 component_id:uint8
safety_button_available:bool safety_off:bool power_input_valid:bool usb_connected:bool
open_drone_id_system_present:bool open_drone_id_system_healthy:bool parachute_system_present:bool
parachute_system_healthy:bool"""
STATUS_LAYOUTS = {
    "1.15": f"""{_STATUS_HEAD} executor_in_charge:uint8 valid_nav_states_mask:uint32
can_set_nav_states_mask:uint32 failure_detector_status:uint16 {_STATUS_TAIL_COMMON}
avoidance_system_required:bool avoidance_system_valid:bool rc_calibration_in_progress:bool
calibration_enabled:bool pre_flight_checks_pass:bool""",
    "1.16": f"""{_STATUS_HEAD} executor_in_charge:uint8 valid_nav_states_mask:uint32
can_set_nav_states_mask:uint32 failure_detector_status:uint16 {_STATUS_TAIL_COMMON}
rc_calibration_in_progress:bool calibration_enabled:bool pre_flight_checks_pass:bool""",
    "1.18": f"""{_STATUS_HEAD} executor_in_charge:uint8 nav_state_display:uint8
accepts_offboard_setpoints:bool valid_nav_states_mask:uint32 can_set_nav_states_mask:uint32
{_STATUS_TAIL_COMMON} traffic_avoidance_system_present:bool rc_calibration_in_progress:bool
calibration_enabled:bool pre_flight_checks_pass:bool""",
}
STATUS_LAYOUTS["1.17"] = STATUS_LAYOUTS["1.16"]
STATUS_LAYOUTS["main"] = STATUS_LAYOUTS["1.18"]

_TYPES = {"uint8": uint8, "uint16": uint16, "uint32": uint32, "uint64": uint64, "bool": bool}


def vehicle_status_type(release):
    """The VehicleStatus dataclass of `release`'s layout."""
    fields = [f.split(":") for f in STATUS_LAYOUTS[release].split()]
    body = {"__annotations__": {n: _TYPES[t] for n, t in fields}}
    cls = types.new_class(
        "VehicleStatus" + release.replace(".", "_"),
        (IdlStruct,),
        {"typename": "px4_msgs::msg::dds_::VehicleStatus_"},
        lambda ns: ns.update(body),
    )
    return dataclass(cls), [n for n, _ in fields]


def topic_name(release, direction, base, namespace=None):
    """PX4's DDS topic name, written out apart from rollo's code."""
    version = {"vehicle_status": {"1.15": 0, "1.16": 1, "1.17": 1, "1.18": 4, "main": 4}}
    v = version.get(base, {}).get(release, 0)
    suffix = f"_v{v}" if v else ""
    ns = f"{namespace}/" if namespace else ""
    return f"rt/{ns}fmu/{direction}/{base}{suffix}"
