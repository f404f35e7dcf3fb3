"""The project's reference topics and message definitions.

These are the topics :mod:`vahead_cli.simulate` writes and the readers' built-in signal map
reads (see ``docs/topics.md``). Custom types live in the package ``vahead_msgs``; their
definitions are embedded in every log written, so any MCAP/ROS tool decodes them without
registration. ``HEADER`` types are the standard ``std_msgs/Header`` of each ROS version.

Rates [Hz] are those of the simulated sensors (thesis chapter 2: radar update 50 ms).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final


@dataclass(frozen=True, kw_only=True)
class ReferenceTopic:
    """One reference topic: its name, message type, definition body and nominal rate."""

    topic: str
    msgtype: str
    #: Message definition (``.msg`` syntax) without the header dependency.
    definition: str
    rate_hz: float


EGO: Final = ReferenceTopic(
    topic="/vehicle/ego",
    msgtype="vahead_msgs/msg/EgoState",
    definition=(
        "std_msgs/Header header\n"
        "float64 speed_mps\n"
        "float64 engine_torque_nm\n"
        "float64 engine_friction_torque_nm\n"
        "float64 engine_speed_rpm\n"
        "bool brake_active\n"
        "float64 mass_kg\n"
    ),
    rate_hz=50.0,
)

RADAR: Final = ReferenceTopic(
    topic="/radar/target",
    msgtype="vahead_msgs/msg/RadarTarget",
    definition=(
        "std_msgs/Header header\nstring track_id\nfloat64 range_m\nfloat64 range_rate_mps\n"
    ),
    rate_hz=20.0,
)

CAMERA: Final = ReferenceTopic(
    topic="/camera/target",
    msgtype="vahead_msgs/msg/TargetClass",
    definition=("std_msgs/Header header\nstring track_id\nstring class_name\n"),
    rate_hz=10.0,
)

MAP: Final = ReferenceTopic(
    topic="/map/grade",
    msgtype="vahead_msgs/msg/RoadGrade",
    definition=("std_msgs/Header header\nfloat64 grade_pct\n"),
    rate_hz=10.0,
)

REFERENCE_TOPICS: Final = (EGO, RADAR, CAMERA, MAP)

#: Canonical signal -> (topic, field) of the built-in map.
BUILTIN_FIELDS: Final[dict[str, tuple[str, str]]] = {
    "ego_speed_mps": (EGO.topic, "speed_mps"),
    "ego_engine_torque_nm": (EGO.topic, "engine_torque_nm"),
    "ego_engine_friction_torque_nm": (EGO.topic, "engine_friction_torque_nm"),
    "ego_engine_speed_rpm": (EGO.topic, "engine_speed_rpm"),
    "ego_brake_active": (EGO.topic, "brake_active"),
    "ego_mass_kg": (EGO.topic, "mass_kg"),
    "target_id": (RADAR.topic, "track_id"),
    "target_range_m": (RADAR.topic, "range_m"),
    "target_range_rate_mps": (RADAR.topic, "range_rate_mps"),
    "target_class": (CAMERA.topic, "class_name"),
    "road_grade_pct": (MAP.topic, "grade_pct"),
}

ROS2_HEADER_DEFINITION: Final = "builtin_interfaces/Time stamp\nstring frame_id\n"
ROS2_TIME_DEFINITION: Final = "int32 sec\nuint32 nanosec\n"
ROS1_HEADER_DEFINITION: Final = "uint32 seq\ntime stamp\nstring frame_id\n"
