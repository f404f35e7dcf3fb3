"""Run a scenario: the target truck, traffic, the own truck and the sensors.

The target drives first (its driver sees only the slower vehicles the scenario puts before
it); then the own truck drives behind it with its ACC on whatever the radar sees: the target,
or a car that cut in. Both trucks use the same driver and physics
(:mod:`vahead_cli.simulate.truck`). Everything random is drawn from ``seed`` in separate
streams, so the same seed and scenario give bit-identical drives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final

import numpy as np
import pandas as pd

from vahead_cli.arrays import FloatArray, IntArray, ObjectArray
from vahead_cli.frame.schema import COLUMNS
from vahead_cli.messages import BUILTIN_FIELDS, CAMERA, EGO, MAP, RADAR, ReferenceTopic
from vahead_cli.simulate import sensors
from vahead_cli.simulate.driver import DriverParams
from vahead_cli.simulate.processes import ornstein_uhlenbeck
from vahead_cli.simulate.road import RoadProfile, build_route
from vahead_cli.simulate.scenario import Scenario
from vahead_cli.simulate.sensors import NO_LEAD, TRUCK_LEAD, TopicData
from vahead_cli.simulate.truck import Truck, VehicleTrace
from vahead_cli.simulate.vehicle import VehicleParams

#: Simulation step [s]: the own CAN rate (50 Hz); radar and camera sample between steps.
DT_S: Final = 0.02
#: Front position of the own truck at t = 0 [m] (room behind it on the road grid).
OWN_START_M: Final = 300.0
#: Cut-in car: length [m], speed above the own truck when it cuts in [m/s].
CAR_LENGTH_M: Final = 4.6
CAR_CUT_IN_SPEED_MPS: Final = 1.0
#: A car cuts in only where the gap own → target exceeds this [m]; it lands at 45 % of it.
CUT_IN_MIN_GAP_M: Final = 30.0
CUT_IN_POSITION: Final = 0.45
#: Cut-in car's own following law: gap 6 m + 1.2 s, accel limits [m/s²].
CAR_GAP_M: Final = 6.0
CAR_TIME_GAP_S: Final = 1.2
CAR_ACCEL_LIMITS: Final = (-3.0, 1.5)
#: Slower vehicle before the target: appears this far ahead of it [m]; its length [m].
SLOW_VEHICLE_GAP_M: Final = 110.0
SLOW_VEHICLE_LENGTH_M: Final = 12.0
#: Radar track loss / reacquisition hysteresis beyond the radar's range [m].
RADAR_LOSS_MARGIN_M: Final = 10.0
#: Traffic events end this long before the drive does [s] (the last segment stays usable).
EVENT_TAIL_S: Final = 10.0
#: Track ids count up from the scenario's first id by 1–8 per new track.
TRACK_ID_STEP: Final = (1, 9)

# Independent random streams (appending a stream keeps the others' draws unchanged).
_STREAM_WIND_TARGET, _STREAM_WIND_OWN, _STREAM_TRAFFIC, _STREAM_IDS = 1, 2, 3, 4
_STREAM_RADAR, _STREAM_CAMERA, _STREAM_MAP, _STREAM_CAN = 5, 6, 7, 8
_STREAM_MAP_BIAS, _STREAM_LEADER = 9, 10


@dataclass(frozen=True, kw_only=True)
class Track:
    """One radar track: the target truck or a cut-in car, over ``[t_start_s, t_end_s)``."""

    track_id: str
    kind: str
    t_start_s: float
    t_end_s: float


@dataclass(frozen=True, kw_only=True)
class Leader:
    """The target's own leader: rear position [m] and speed [m/s] per step (virtual)."""

    rear_m: list[float]
    speed_mps: list[float]


@dataclass(frozen=True, kw_only=True)
class SimulatedDrive:
    """A simulated drive: true traces of both trucks, the radar's view, and sensor messages.

    Per-step arrays share the clock ``t_s = k·dt_s``; sensor topics carry their own stamps.
    """

    scenario: Scenario
    seed: int
    dt_s: float
    #: Absolute time of t = 0 [ns since the Unix epoch].
    start_time_ns: int
    road: RoadProfile
    target: VehicleTrace
    own: VehicleTrace
    #: What the radar tracks per step: 0 nothing, 1 the target truck, 2 + j cut-in car j.
    lead_key: IntArray
    #: Radar track id per step ("" = nothing tracked).
    track_id: ObjectArray
    #: True range own front → rear of the tracked vehicle [m] (NaN = nothing tracked).
    range_m: FloatArray
    #: True range rate (tracked vehicle's speed − own speed) [m/s].
    range_rate_mps: FloatArray
    tracks: tuple[Track, ...]
    ego_topic: TopicData
    radar_topic: TopicData
    camera_topic: TopicData
    map_topic: TopicData
    #: The target's own leader (``traffic.target_leader``), or ``None``.
    leader: Leader | None = None

    @property
    def t_s(self) -> FloatArray:
        """Simulation step times [s]."""
        return np.arange(len(self.lead_key), dtype=np.float64) * self.dt_s

    @property
    def duration_s(self) -> float:
        """Length of the drive [s]."""
        return len(self.lead_key) * self.dt_s

    @property
    def topics(self) -> tuple[TopicData, ...]:
        """The four reference topics, ego first."""
        return (self.ego_topic, self.radar_topic, self.camera_topic, self.map_topic)

    @property
    def truck_tracks(self) -> tuple[Track, ...]:
        """Tracks of the target truck (one per segment between cut-ins)."""
        return tuple(t for t in self.tracks if t.kind == "truck")

    def to_frame(self) -> pd.DataFrame:
        """The sensor messages as one sparse canonical table.

        Column ``t_s`` [s from the start] plus the canonical columns the topics carry
        (order of ``frame.schema.COLUMNS``); one row per distinct sensor stamp, NaN where
        that column's sensor did not sample at that stamp. Strings stay strings; the
        "nothing tracked" id/class ``""`` becomes NaN; ``ego_brake_active`` is 0/1.
        """
        topics = {t.topic: t for t in self.topics}
        stamps = np.unique(np.concatenate([t.t_ns for t in self.topics]))
        data: dict[str, object] = {"t_s": stamps / 1e9}
        for column in COLUMNS:
            source = BUILTIN_FIELDS.get(column.name)
            if source is None:
                continue
            topic = topics[source[0]]
            values = topic.fields[source[1]]
            rows = np.searchsorted(stamps, topic.t_ns)
            if column.kind == "str":
                out = np.full(len(stamps), np.nan, dtype=object)
                out[rows] = np.where(values == "", np.nan, values)
            else:
                out = np.full(len(stamps), np.nan)
                out[rows] = values.astype(np.float64)
            data[column.name] = out
        return pd.DataFrame(data)


def simulate(scenario: Scenario, seed: int = 0) -> SimulatedDrive:
    """Simulate ``scenario`` with the random draws of ``seed``.

    Parameters
    ----------
    scenario
        What to drive (checked; :class:`~vahead_cli.errors.ScenarioError` if invalid).
    seed
        Seed of every random stream (gusts, traffic, track ids, sensor noise).

    Returns
    -------
    SimulatedDrive
        True traces and sensor messages; write it with :func:`write_drive`.
    """
    scenario.checked(f"scenario {scenario.name!r}")
    n = round(scenario.duration_s / DT_S)
    duration_s = n * DT_S
    needed_m = OWN_START_M + scenario.initial_gap_m + 500.0 + 45.0 * duration_s
    road = build_route(scenario.route).extended(needed_m)
    rho = _densities(scenario, n)

    def stream(index: int) -> np.random.Generator:
        return np.random.default_rng([seed, index])

    target_wind = _gusts(stream(_STREAM_WIND_TARGET), scenario, n)
    own_wind = _gusts(stream(_STREAM_WIND_OWN), scenario, n)
    slow_events, slow_speeds, cut_ins = _traffic_events(
        stream(_STREAM_TRAFFIC), scenario, duration_s
    )

    v0 = scenario.target_driver.set_speed_mps
    x0_target = OWN_START_M + scenario.initial_gap_m + scenario.target.length_m
    target = _truck(scenario.target, scenario.target_driver, road, target_wind, rho, x0_target, v0)
    leader = _leader(stream(_STREAM_LEADER), scenario, n, target.x)
    _drive_target(target, slow_events, slow_speeds, leader)
    target_trace = target.trace()

    own = _truck(scenario.own, scenario.own_driver, road, own_wind, rho, OWN_START_M, v0)
    lead_key, range_m, lead_speed = _drive_own(own, target_trace, scenario, cut_ins, n)
    own_trace = own.trace()

    track_id, track_start_s, tracks = _track_ids(
        lead_key, scenario.first_track_id, stream(_STREAM_IDS)
    )
    range_rate = np.where(lead_key != NO_LEAD, lead_speed - own_trace.speed_mps, np.nan)
    range_true = np.where(lead_key != NO_LEAD, range_m, np.nan)
    params = scenario.sensors

    def clock(topic: ReferenceTopic) -> sensors.SensorClock:
        return sensors.SensorClock(
            topic=topic.topic, rate_hz=topic.rate_hz, dt_s=DT_S, duration_s=duration_s
        )

    radar_topic = sensors.radar(
        clock=clock(RADAR),
        lead_key=lead_key,
        track_id=track_id,
        range_m=range_true,
        range_rate_mps=range_rate,
        params=params,
        rng=stream(_STREAM_RADAR),
    )
    camera_topic = sensors.camera(
        clock=clock(CAMERA),
        lead_key=lead_key,
        track_id=track_id,
        track_start_s=track_start_s,
        params=params,
        rng=stream(_STREAM_CAMERA),
    )
    map_topic = sensors.map_grade(
        clock=clock(MAP),
        own_position_m=own_trace.position_m,
        road=road,
        params=params,
        rng=stream(_STREAM_MAP),
        bias_rng=stream(_STREAM_MAP_BIAS),
    )
    ego_topic = sensors.own_can(
        clock=clock(EGO),
        trace=own_trace,
        mass_kg=scenario.own.mass_kg,
        torque_quantum_nm=params.torque_resolution_pct / 100.0 * scenario.own.plateau_torque_nm,
        params=params,
        rng=stream(_STREAM_CAN),
    )
    return SimulatedDrive(
        scenario=scenario,
        seed=seed,
        dt_s=DT_S,
        start_time_ns=scenario.start_time_ns,
        road=road,
        target=target_trace,
        own=own_trace,
        lead_key=lead_key,
        track_id=track_id,
        range_m=range_true,
        range_rate_mps=range_rate,
        tracks=tracks,
        ego_topic=ego_topic,
        radar_topic=radar_topic,
        camera_topic=camera_topic,
        map_topic=map_topic,
        leader=leader,
    )


def _truck(
    vehicle: VehicleParams,
    driver: DriverParams,
    road: RoadProfile,
    wind_mps: list[float],
    rho_kg_m3: list[float],
    x0_m: float,
    v0_mps: float,
) -> Truck:
    """A truck stepped at :data:`DT_S` for as many steps as ``wind_mps`` has values."""
    return Truck(
        vehicle=vehicle,
        driver=driver,
        road=road,
        wind_mps=wind_mps,
        rho_kg_m3=rho_kg_m3,
        dt_s=DT_S,
        n_steps=len(wind_mps),
        x0_m=x0_m,
        v0_mps=v0_mps,
    )


def _gusts(rng: np.random.Generator, scenario: Scenario, n: int) -> list[float]:
    """Mean head wind (across a front, if any) + Ornstein–Uhlenbeck gusts per step [m/s]."""
    env = scenario.environment
    phi = math.exp(-DT_S / env.wind_gust_time_constant_s)
    gusts = ornstein_uhlenbeck(rng, n, sd=env.wind_gust_mps, phi=phi, skip_initial=False)
    if env.front_time_s is None:
        mean = env.wind_mean_mps
        return [mean + g for g in gusts]
    return [env.mean_wind_mps(k * DT_S) + g for k, g in enumerate(gusts)]


def _densities(scenario: Scenario, n: int) -> list[float]:
    """Air density per step [kg/m³] (constant unless a front passes)."""
    env = scenario.environment
    if env.front_time_s is None:
        return [env.rho_kg_m3] * n
    return [env.rho_at_kg_m3(k * DT_S) for k in range(n)]


def _leader(
    rng: np.random.Generator, scenario: Scenario, n: int, target_front_m: float
) -> Leader | None:
    """The leader the target's ACC follows all drive (``traffic.target_leader``), or ``None``.

    Its speed tracks an Ornstein–Uhlenbeck reference around ``leader_speed_mps`` within the
    acceleration limits; it starts at the target's desired ACC gap, at the reference speed.
    """
    traffic = scenario.traffic
    if not traffic.target_leader:
        return None
    phi = math.exp(-DT_S / traffic.leader_time_constant_s)
    wobble = ornstein_uhlenbeck(rng, n, sd=traffic.leader_speed_sd_mps, phi=phi, skip_initial=False)
    lo, hi = traffic.leader_accel_limits_mps2
    driver = scenario.target_driver
    v = traffic.leader_speed_mps + wobble[0]
    x = target_front_m + driver.standstill_gap_m + driver.time_gap_s * driver.set_speed_mps
    rear, speed = [0.0] * n, [0.0] * n
    for k in range(n):
        rear[k], speed[k] = x, v
        # a first-order speed follower (time constant 5 s) within the accel limits
        accel = min(hi, max(lo, (traffic.leader_speed_mps + wobble[k] - v) / 5.0))
        x += v * DT_S + 0.5 * accel * DT_S * DT_S
        v = max(0.0, v + accel * DT_S)
    return Leader(rear_m=rear, speed_mps=speed)


def _traffic_events(
    rng: np.random.Generator, scenario: Scenario, duration_s: float
) -> tuple[list[tuple[float, float]], list[float], list[tuple[float, float]]]:
    """Slow-vehicle episodes, their speeds [m/s] and cut-ins as ``(start_s, end_s)``."""
    traffic = scenario.traffic
    slow_events = _schedule(
        rng,
        traffic.slow_vehicles,
        traffic.slow_vehicle_duration_s,
        traffic.first_event_s,
        duration_s,
    )
    slow_speeds = rng.uniform(*traffic.slow_vehicle_speed_mps, len(slow_events)).tolist()
    cut_ins = _schedule(
        rng, traffic.cut_ins, traffic.cut_in_duration_s, traffic.first_event_s, duration_s
    )
    return slow_events, slow_speeds, cut_ins


def _schedule(
    rng: np.random.Generator,
    count: int,
    duration_range_s: tuple[float, float],
    first_s: float,
    drive_s: float,
) -> list[tuple[float, float]]:
    """``count`` events ``(start_s, end_s)`` spread evenly over the drive with jitter."""
    span = drive_s - EVENT_TAIL_S - first_s
    if count == 0 or span <= 0:
        return []
    spacing = span / count
    events = []
    for i in range(count):
        start = first_s + (i + float(rng.uniform(0.1, 0.4))) * spacing
        length = float(rng.uniform(*duration_range_s))
        length = min(length, 0.55 * spacing, drive_s - 0.5 * EVENT_TAIL_S - start)
        if length > 1.0:
            events.append((start, start + length))
    return events


def _drive_target(
    target: Truck,
    slow_events: list[tuple[float, float]],
    slow_speeds: list[float],
    leader: Leader | None,
) -> None:
    """Step the target; its ACC follows its leader, or a slower vehicle during an episode."""
    step_of = [(int(s / DT_S), int(e / DT_S)) for s, e in slow_events]
    event = 0
    slow_rear = 0.0
    inf = math.inf
    for k in range(target.n_steps):
        gap, lead_v = inf, 0.0
        if event < len(step_of):
            k_start, k_end = step_of[event]
            if k == k_start:
                slow_rear = target.x + SLOW_VEHICLE_GAP_M
            if k_start <= k < k_end:
                lead_v = slow_speeds[event]
                slow_rear += lead_v * DT_S
                gap = slow_rear - target.x
            elif k >= k_end:
                event += 1
        if leader is not None and leader.rear_m[k] - target.x < gap:
            gap, lead_v = leader.rear_m[k] - target.x, leader.speed_mps[k]
        target.step(gap, lead_v)


def _drive_own(
    own: Truck,
    target: VehicleTrace,
    scenario: Scenario,
    cut_ins: list[tuple[float, float]],
    n: int,
) -> tuple[IntArray, FloatArray, FloatArray]:
    """Step the own truck behind the target, with cars cutting in; the radar's lead per step."""
    x_t = target.position_m.tolist()
    v_t = target.speed_mps.tolist()
    length_t = scenario.target.length_m
    max_range = scenario.sensors.radar_max_range_m
    key = [0] * n
    ranges = [0.0] * n
    speeds = [0.0] * n
    inf = math.inf
    event = 0
    car_active = False
    car_front = car_v = 0.0
    car_end_k = car_index = 0
    truck_tracked = True
    lo_a, hi_a = CAR_ACCEL_LIMITS
    for k in range(n):
        truck_rear = x_t[k] - length_t
        gap_truck = truck_rear - own.x
        if not car_active and event < len(cut_ins):
            start_s, end_s = cut_ins[event]
            if k * DT_S >= start_s:
                if gap_truck >= CUT_IN_MIN_GAP_M:
                    car_active = True
                    car_front = own.x + CUT_IN_POSITION * gap_truck + CAR_LENGTH_M
                    car_v = own.v + CAR_CUT_IN_SPEED_MPS
                    car_end_k = int((end_s + (k * DT_S - start_s)) / DT_S)
                    car_index = event
                    event += 1
                elif k * DT_S >= end_s:
                    event += 1  # never found room: this cut-in does not happen
        if car_active:
            if k >= car_end_k:
                car_active = False
                truck_tracked = True
            else:
                gap_ct = truck_rear - car_front
                accel = 0.2 * (gap_ct - CAR_GAP_M - CAR_TIME_GAP_S * car_v) + 0.8 * (v_t[k] - car_v)
                accel = min(hi_a, max(lo_a, accel))
                gap = car_front - CAR_LENGTH_M - own.x
                key[k] = 2 + car_index
                ranges[k] = gap
                speeds[k] = car_v
                own.step(gap, car_v)
                car_front += car_v * DT_S + 0.5 * accel * DT_S * DT_S
                car_v += accel * DT_S
                continue
        if truck_tracked and gap_truck > max_range + RADAR_LOSS_MARGIN_M:
            truck_tracked = False
        elif not truck_tracked and gap_truck < max_range:
            truck_tracked = True
        if truck_tracked:
            key[k] = TRUCK_LEAD
            ranges[k] = gap_truck
            speeds[k] = v_t[k]
            own.step(gap_truck, v_t[k])
        else:
            own.step(inf, 0.0)
    return (
        np.asarray(key, dtype=np.int64),
        np.asarray(ranges, dtype=np.float64),
        np.asarray(speeds, dtype=np.float64),
    )


def _track_ids(
    lead_key: IntArray, first_id: int, rng: np.random.Generator
) -> tuple[ObjectArray, FloatArray, tuple[Track, ...]]:
    """A new radar track id for every run of the same lead; per-step ids and track starts."""
    n = len(lead_key)
    ids = np.full(n, "", dtype=object)
    starts = np.zeros(n)
    change = np.flatnonzero(np.diff(lead_key) != 0) + 1
    bounds = np.concatenate([[0], change, [n]])
    tracks: list[Track] = []
    next_id = first_id
    for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
        kind_key = int(lead_key[a])
        if kind_key == NO_LEAD:
            continue
        track_id = str(next_id)
        next_id += int(rng.integers(*TRACK_ID_STEP))
        ids[a:b] = track_id
        starts[a:b] = round(a * DT_S, 9)
        tracks.append(
            Track(
                track_id=track_id,
                kind="truck" if kind_key == TRUCK_LEAD else "car",
                t_start_s=round(a * DT_S, 9),
                t_end_s=round(b * DT_S, 9),
            )
        )
    return ids, starts, tuple(tracks)
