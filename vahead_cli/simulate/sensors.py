"""Sensor models: radar 20 Hz, camera 10 Hz, map grade 10 Hz, own CAN 50 Hz.

Each turns the true simulation steps into the messages of one reference topic
(:mod:`vahead_cli.messages`): time stamps [ns from the drive start] and one array per message
field. All noise comes from the generator passed in, so a seed reproduces every sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from vahead_cli.arrays import FloatArray, IntArray, ObjectArray
from vahead_cli.simulate.processes import ornstein_uhlenbeck
from vahead_cli.simulate.road import RoadProfile
from vahead_cli.simulate.scenario import SensorParams
from vahead_cli.simulate.truck import VehicleTrace

#: Lead kinds per step (``SimulatedDrive.lead_key``): 0 none, 1 the target truck, 2 + j car j.
NO_LEAD: Final = 0
TRUCK_LEAD: Final = 1
#: Camera classes shown instead of a truck's during a misclassification burst.
TRUCK_CONFUSIONS: Final = ("car", "unknown")
#: A new track is "unknown" to the camera this long while it classifies it [s].
CAMERA_CLASSIFY_S: Final = 0.3
#: Spacing of the map error process [m].
MAP_ERROR_STEP_M: Final = 10.0


@dataclass(frozen=True, kw_only=True)
class TopicData:
    """The messages of one topic: stamps [ns from the drive start] and message fields."""

    topic: str
    t_ns: IntArray
    fields: dict[str, npt.NDArray[Any]]

    def __len__(self) -> int:
        return len(self.t_ns)


@dataclass(frozen=True, kw_only=True)
class SensorClock:
    """When one sensor samples the simulated drive: its topic and rate, the drive's steps."""

    topic: str
    rate_hz: float
    #: The simulation step [s] and the drive's length [s].
    dt_s: float
    duration_s: float

    @property
    def dt_ns(self) -> int:
        """The simulation step [ns]."""
        return round(self.dt_s * 1e9)

    def sample_times_ns(self) -> IntArray:
        """The sensor's sample stamps [ns from the drive start]."""
        return sample_times_ns(self.duration_s, self.rate_hz)

    def steps(self, t_ns: IntArray, n: int) -> IntArray:
        """The simulation step each stamp falls in, the last of ``n`` steps at most."""
        return np.minimum(t_ns // self.dt_ns, n - 1)


def sample_times_ns(duration_s: float, rate_hz: float) -> IntArray:
    """Sample stamps [ns] of a sensor at ``rate_hz`` [Hz] within ``[0, duration_s)``."""
    period_ns = round(1e9 / rate_hz)
    count = math.ceil(duration_s * 1e9 / period_ns - 1e-9)
    return np.arange(count, dtype=np.int64) * period_ns


def _events(
    rng: np.random.Generator, duration_s: float, per_min: float, length_s: tuple[float, float]
) -> list[tuple[float, float]]:
    """Poisson events over the drive as ``(start_s, end_s)``."""
    count = int(rng.poisson(per_min * duration_s / 60.0))
    starts = np.sort(rng.uniform(0.0, duration_s, count))
    lengths = rng.uniform(length_s[0], length_s[1], count)
    return [(float(s), float(s + d)) for s, d in zip(starts, lengths, strict=True)]


def _in_events(t_s: FloatArray, events: list[tuple[float, float]]) -> npt.NDArray[np.bool_]:
    mask = np.zeros(len(t_s), dtype=np.bool_)
    for start, end in events:
        mask |= (t_s >= start) & (t_s < end)
    return mask


def radar(
    *,
    clock: SensorClock,
    lead_key: IntArray,
    track_id: ObjectArray,
    range_m: FloatArray,
    range_rate_mps: FloatArray,
    params: SensorParams,
    rng: np.random.Generator,
) -> TopicData:
    """Radar: the vehicle directly ahead, range and range rate with noise, resolution, dropouts.

    Between simulation steps the true range is interpolated linearly within one track (at a
    track change the earlier step's value is held). During a dropout range and range rate
    are NaN while the track id stays.
    """
    t_ns = clock.sample_times_ns()
    dt_ns = clock.dt_ns
    k = t_ns // dt_ns
    frac = (t_ns - k * dt_ns) / dt_ns
    k_next = np.minimum(k + 1, len(lead_key) - 1)
    same = lead_key[k_next] == lead_key[k]
    w = np.where(same, frac, 0.0)
    rng_true = range_m[k] + w * (range_m[k_next] - range_m[k])
    rate_true = range_rate_mps[k] + w * (range_rate_mps[k_next] - range_rate_mps[k])
    noise_r = rng.normal(0.0, params.radar_range_sigma_m, len(t_ns))
    noise_rr = rng.normal(0.0, params.radar_range_rate_sigma_mps, len(t_ns))
    t_s = t_ns / 1e9
    dropouts = _in_events(
        t_s, _events(rng, clock.duration_s, params.radar_dropouts_per_min, params.radar_dropout_s)
    )
    has_target = lead_key[k] != NO_LEAD
    valid = has_target & ~dropouts
    measured_range = _quantise(rng_true + noise_r, params.radar_range_resolution_m)
    measured_rate = _quantise(rate_true + noise_rr, params.radar_range_rate_resolution_mps)
    out_range = np.where(valid, measured_range, np.nan)
    out_rate = np.where(valid, measured_rate, np.nan)
    ids = np.where(has_target, track_id[k], "").astype(object)
    return TopicData(
        topic=clock.topic,
        t_ns=t_ns,
        fields={"track_id": ids, "range_m": out_range, "range_rate_mps": out_rate},
    )


def camera(
    *,
    clock: SensorClock,
    lead_key: IntArray,
    track_id: ObjectArray,
    track_start_s: FloatArray,
    params: SensorParams,
    rng: np.random.Generator,
) -> TopicData:
    """Camera: class of the vehicle ahead, with short misclassification bursts.

    Trucks are ``truck``, cut-in cars ``car``; a burst shows a truck as ``car`` or
    ``unknown`` and a car as ``unknown``; a new track is ``unknown`` for its first 0.3 s.
    ``track_start_s`` is the start of the current track per simulation step.
    """
    t_ns = clock.sample_times_ns()
    k = clock.steps(t_ns, len(lead_key))
    key = lead_key[k]
    classes = np.where(key == TRUCK_LEAD, "truck", np.where(key == NO_LEAD, "", "car"))
    classes = classes.astype(object)
    t_s = t_ns / 1e9
    for start, end in _events(
        rng, clock.duration_s, params.camera_misclass_per_min, params.camera_misclass_s
    ):
        confusion = TRUCK_CONFUSIONS[int(rng.integers(len(TRUCK_CONFUSIONS)))]
        burst = (t_s >= start) & (t_s < end)
        classes[burst & (key == TRUCK_LEAD)] = confusion
        classes[burst & (key > TRUCK_LEAD)] = "unknown"
    young = (key != NO_LEAD) & (t_s - track_start_s[k] < CAMERA_CLASSIFY_S)
    classes[young] = "unknown"
    ids = np.where(key != NO_LEAD, track_id[k], "").astype(object)
    return TopicData(topic=clock.topic, t_ns=t_ns, fields={"track_id": ids, "class_name": classes})


def map_grade(
    *,
    clock: SensorClock,
    own_position_m: FloatArray,
    road: RoadProfile,
    params: SensorParams,
    rng: np.random.Generator,
    bias_rng: np.random.Generator,
) -> TopicData:
    """Map grade at the own front [%]: point grade + smooth map errors + white noise, rounded.

    The smooth error (``map_error_pct``, ``map_error_length_m``) draws from ``rng``; the
    slower bias along the road (``map_bias_pct``, ``map_bias_length_m``, off by default) from
    ``bias_rng``, so switching it on leaves every other draw as it was.
    """
    t_ns = clock.sample_times_ns()
    k = clock.steps(t_ns, len(own_position_m))
    x = own_position_m[k]
    n_err = int(road.length_m / MAP_ERROR_STEP_M) + 2
    x_err = np.arange(n_err, dtype=np.float64) * MAP_ERROR_STEP_M
    error = map_error_pct(rng, n_err, params.map_error_pct, params.map_error_length_m)
    grade = (
        road.grade_at(x)
        + np.interp(x, x_err, error)
        + rng.normal(0.0, params.map_noise_pct, len(t_ns))
    )
    if params.map_bias_pct > 0.0:
        bias = map_error_pct(bias_rng, n_err, params.map_bias_pct, params.map_bias_length_m)
        grade = grade + np.interp(x, x_err, bias)
    grade = _quantise(grade, params.map_resolution_pct)
    return TopicData(topic=clock.topic, t_ns=t_ns, fields={"grade_pct": grade})


def map_error_pct(rng: np.random.Generator, n: int, sd_pct: float, length_m: float) -> FloatArray:
    """A smooth map grade error [%] every ``MAP_ERROR_STEP_M`` metres (OU along the road)."""
    phi = math.exp(-MAP_ERROR_STEP_M / max(length_m, 1e-9))
    values = ornstein_uhlenbeck(rng, n, sd=sd_pct, phi=phi, skip_initial=True)
    return np.asarray(values, dtype=np.float64)


def own_can(
    *,
    clock: SensorClock,
    trace: VehicleTrace,
    mass_kg: float,
    torque_quantum_nm: float,
    params: SensorParams,
    rng: np.random.Generator,
) -> TopicData:
    """Own CAN: wheel speed (noise, then 1/256 km/h), torques (1 %), engine speed, brake, mass."""
    t_ns = clock.sample_times_ns()
    k = clock.steps(t_ns, len(trace.speed_mps))
    speed_kmh = trace.speed_mps[k] * 3.6 + rng.normal(0.0, params.speed_noise_kmh, len(t_ns))
    speed_mps = _quantise(np.maximum(speed_kmh, 0.0), params.speed_resolution_kmh) / 3.6
    torque = _quantise(trace.engine_torque_nm[k], torque_quantum_nm)
    friction = _quantise(trace.friction_torque_nm[k], torque_quantum_nm)
    rpm = _quantise(trace.engine_speed_rpm[k], params.engine_speed_resolution_rpm)
    return TopicData(
        topic=clock.topic,
        t_ns=t_ns,
        fields={
            "speed_mps": speed_mps,
            "engine_torque_nm": torque,
            "engine_friction_torque_nm": friction,
            "engine_speed_rpm": rpm,
            "brake_active": trace.brake_active[k].copy(),
            "mass_kg": np.full(len(t_ns), float(mass_kg)),
        },
    )


def _quantise(values: FloatArray, quantum: float) -> FloatArray:
    if quantum <= 0:
        return np.asarray(values, dtype=np.float64)
    return np.asarray(np.round(values / quantum) * quantum, dtype=np.float64)
