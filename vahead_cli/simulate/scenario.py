"""Simulation scenarios: the built-in ones and TOML scenario files.

A scenario fixes everything but the noise: road, weather, traffic, both trucks and their
drivers, and the sensors. ``simulate(scenario, seed=...)`` then draws the random parts
(gusts, cut-in times, sensor noise, track ids) from the seed. Every key of a scenario file
is documented in ``docs/simulator.md``.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Final

from vahead_cli.errors import ScenarioError
from vahead_cli.simulate.driver import DriverParams
from vahead_cli.simulate.road import RouteSpec
from vahead_cli.simulate.vehicle import VehicleParams, air_density_kg_m3

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: Metric horsepower [W]: Scania rates its engines in metric hp (DC16 580 hp = 427 kW).
HP_W: Final = 735.49875
#: Default absolute start of a drive: 2026-01-01T08:00:00Z.
DEFAULT_START: Final = "2026-01-01T08:00:00Z"
#: Longest drive a scenario may ask for [s] (memory: ~1 GB of traces beyond this).
MAX_DURATION_S: Final = 6 * 3600.0


@dataclass(frozen=True, kw_only=True)
class Environment:
    """Weather: air density from temperature and pressure, and the wind.

    Parameters
    ----------
    temperature_c
        Air temperature [°C].
    pressure_pa
        Air pressure [Pa].
    wind_mean_mps
        Mean head-wind component along the road [m/s]; negative = tail wind.
    wind_gust_mps
        Standard deviation of the gusts [m/s] (Ornstein–Uhlenbeck process per truck).
    wind_gust_time_constant_s
        Correlation time of the gusts [s].
    front_time_s
        Start of a weather front [s from the drive start]; ``None`` = no front.
    front_ramp_s
        The front's change is a linear ramp over this long [s] (0 = a step).
    front_wind_change_mps, front_temperature_change_c, front_pressure_change_pa
        Change of the mean head wind [m/s], of the temperature [°C] and of the pressure [Pa]
        across the front (the air density follows from temperature and pressure).
    """

    temperature_c: float = 15.0
    pressure_pa: float = 101325.0
    wind_mean_mps: float = 0.0
    wind_gust_mps: float = 0.8
    wind_gust_time_constant_s: float = 5.0
    front_time_s: float | None = None
    #: A cold front passes a point in minutes: its wind shift and temperature drop take
    #: 2–10 min (surface observations of frontal passages).
    front_ramp_s: float = 120.0
    #: Typical frontal passage: wind shift of a few m/s, −3 … −8 °C, +1 … +3 hPa.
    front_wind_change_mps: float = 0.0
    front_temperature_change_c: float = 0.0
    front_pressure_change_pa: float = 0.0

    @property
    def rho_kg_m3(self) -> float:
        """Air density at the start of the drive [kg/m³]."""
        return air_density_kg_m3(self.temperature_c, self.pressure_pa)

    def front_fraction(self, t_s: float) -> float:
        """How far the front has passed at ``t_s`` [s]: 0 before it, 1 after its ramp."""
        if self.front_time_s is None or t_s < self.front_time_s:
            return 0.0
        if self.front_ramp_s <= 0.0 or t_s >= self.front_time_s + self.front_ramp_s:
            return 1.0
        return (t_s - self.front_time_s) / self.front_ramp_s

    def mean_wind_mps(self, t_s: float) -> float:
        """Mean head wind at ``t_s`` [m/s] (without gusts)."""
        return self.wind_mean_mps + self.front_fraction(t_s) * self.front_wind_change_mps

    def rho_at_kg_m3(self, t_s: float) -> float:
        """Air density at ``t_s`` [kg/m³], across the front from temperature and pressure."""
        f = self.front_fraction(t_s)
        if f == 0.0:
            return self.rho_kg_m3
        return air_density_kg_m3(
            self.temperature_c + f * self.front_temperature_change_c,
            self.pressure_pa + f * self.front_pressure_change_pa,
        )

    def problems(self) -> list[str]:
        """Invalid values, as ``"key = value (expected ...)"`` lines."""
        out: list[str] = []
        if not (math.isfinite(self.temperature_c) and -50.0 <= self.temperature_c <= 60.0):
            out.append(f"temperature_c = {self.temperature_c!r} (expected -50 to 60)")
        if not (math.isfinite(self.pressure_pa) and 50e3 <= self.pressure_pa <= 110e3):
            out.append(f"pressure_pa = {self.pressure_pa!r} (expected 50000 to 110000)")
        if not (math.isfinite(self.wind_mean_mps) and abs(self.wind_mean_mps) <= 20.0):
            out.append(f"wind_mean_mps = {self.wind_mean_mps!r} (expected within ±20)")
        if not (math.isfinite(self.wind_gust_mps) and 0.0 <= self.wind_gust_mps <= 10.0):
            out.append(f"wind_gust_mps = {self.wind_gust_mps!r} (expected 0 to 10)")
        if not self.wind_gust_time_constant_s > 0:
            out.append(
                f"wind_gust_time_constant_s = {self.wind_gust_time_constant_s!r} (expected > 0)"
            )
        if self.front_time_s is not None and not (
            math.isfinite(self.front_time_s) and self.front_time_s >= 0
        ):
            out.append(f"front_time_s = {self.front_time_s!r} (expected >= 0 or absent)")
        if not (math.isfinite(self.front_ramp_s) and self.front_ramp_s >= 0):
            out.append(f"front_ramp_s = {self.front_ramp_s!r} (expected >= 0)")
        after = dataclasses.replace(
            self,
            temperature_c=self.temperature_c + self.front_temperature_change_c,
            pressure_pa=self.pressure_pa + self.front_pressure_change_pa,
            wind_mean_mps=self.wind_mean_mps + self.front_wind_change_mps,
            front_time_s=None,
        )
        if self.front_time_s is not None:
            out.extend(f"{p} after the front" for p in after.problems())
        return out


@dataclass(frozen=True, kw_only=True)
class Traffic:
    """Other road users: cars cutting in before the own truck, slower traffic before the target.

    Times are drawn from the seed: events are spread evenly over the drive with jitter.
    """

    #: Cars that cut in between the own truck and the target (each a new radar track).
    cut_ins: int = 1
    #: How long a cut-in car stays [s], uniform in [lo, hi].
    cut_in_duration_s: tuple[float, float] = (20.0, 60.0)
    #: Episodes in which the target follows a slower vehicle with its ACC.
    slow_vehicles: int = 0
    #: Speed of the slower vehicle [m/s], uniform in [lo, hi] (68–76 km/h).
    slow_vehicle_speed_mps: tuple[float, float] = (19.0, 21.0)
    #: Duration of a slow-vehicle episode [s], uniform in [lo, hi].
    slow_vehicle_duration_s: tuple[float, float] = (60.0, 150.0)
    #: No event before this time [s] (let the estimators start on the first target).
    first_event_s: float = 120.0
    #: The target follows its own leader all drive (a vehicle the own radar cannot see)
    #: with its ACC; the leader's speed varies, so the target's throttle is modulated around
    #: light load, it coasts and retards when closing in — as trucks in traffic drive.
    target_leader: bool = False
    #: Mean speed of the leader [m/s] (77 km/h: a truck ahead at the 80 km/h limit − margin).
    leader_speed_mps: float = 77.0 / 3.6
    #: Standard deviation of the leader's speed variations [m/s] (OU process; ±5 km/h).
    leader_speed_sd_mps: float = 1.4
    #: Correlation time of the leader's speed [s] (a slowdown/speed-up every minute or so).
    leader_time_constant_s: float = 40.0
    #: Leader acceleration limits [m/s²] (a heavy truck: −1.0 … +0.4 m/s² in traffic).
    leader_accel_limits_mps2: tuple[float, float] = (-1.0, 0.4)

    def problems(self) -> list[str]:
        """Invalid values, as ``"key = value (expected ...)"`` lines."""
        out: list[str] = []
        for name in ("cut_ins", "slow_vehicles"):
            value = getattr(self, name)
            if not 0 <= value <= 100:
                out.append(f"{name} = {value!r} (expected 0 to 100)")
        for name in ("cut_in_duration_s", "slow_vehicle_speed_mps", "slow_vehicle_duration_s"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                out.append(f"{name} = [{lo!r}, {hi!r}] (expected 0 < lo <= hi)")
        if not (math.isfinite(self.first_event_s) and self.first_event_s >= 0):
            out.append(f"first_event_s = {self.first_event_s!r} (expected >= 0)")
        if not (math.isfinite(self.leader_speed_mps) and 5.0 <= self.leader_speed_mps <= 40.0):
            out.append(f"leader_speed_mps = {self.leader_speed_mps!r} (expected 5 to 40 m/s)")
        if not (math.isfinite(self.leader_speed_sd_mps) and 0.0 <= self.leader_speed_sd_mps <= 5):
            out.append(f"leader_speed_sd_mps = {self.leader_speed_sd_mps!r} (expected 0 to 5)")
        if not self.leader_time_constant_s > 0:
            out.append(f"leader_time_constant_s = {self.leader_time_constant_s!r} (expected > 0)")
        lo, hi = self.leader_accel_limits_mps2
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < 0 < hi):
            out.append(f"leader_accel_limits_mps2 = [{lo!r}, {hi!r}] (expected lo < 0 < hi)")
        return out


@dataclass(frozen=True, kw_only=True)
class SensorParams:
    """Sensor noise, resolutions and faults (rates are fixed by ``vahead_cli.messages``)."""

    #: Radar range noise, 1σ [m] (Delphi ESR: ±0.25 m accuracy).
    radar_range_sigma_m: float = 0.15
    #: Radar range-rate noise, 1σ [m/s] (Delphi ESR: ±0.12 m/s accuracy).
    radar_range_rate_sigma_mps: float = 0.08
    #: Radar range resolution [m] (Delphi ESR CAN track message: 0.1 m).
    radar_range_resolution_m: float = 0.1
    #: Radar range-rate resolution [m/s] (Delphi ESR CAN track message: 0.01 m/s).
    radar_range_rate_resolution_mps: float = 0.01
    #: Longest range at which the radar tracks the vehicle ahead [m] (ESR long range: 174 m).
    radar_max_range_m: float = 150.0
    #: Radar dropouts (range and range rate NaN under the same track id) per minute.
    radar_dropouts_per_min: float = 0.4
    #: Dropout length [s], uniform in [lo, hi].
    radar_dropout_s: tuple[float, float] = (0.5, 4.0)
    #: Camera misclassification bursts per minute.
    camera_misclass_per_min: float = 0.5
    #: Burst length [s], uniform in [lo, hi] (always < 1 s).
    camera_misclass_s: tuple[float, float] = (0.1, 0.9)
    #: White noise of the map grade, 1σ [%].
    map_noise_pct: float = 0.03
    #: Smooth map error (Ornstein–Uhlenbeck along the road), 1σ [%].
    map_error_pct: float = 0.08
    #: Correlation length of the smooth map error [m].
    map_error_length_m: float = 400.0
    #: Slow map grade bias along the road (a second OU process), 1σ [%]; 0 = off (default).
    #: Survey-grade maps of Swedish roads are within ~0.1 % over kilometres; older
    #: navigation maps are off by 0.2–0.5 % over whole hills.
    map_bias_pct: float = 0.0
    #: Correlation length of the map bias [m] (a hill's length: kilometres).
    map_bias_length_m: float = 3000.0
    #: Map grade resolution [%].
    map_resolution_pct: float = 0.01
    #: Wheel-speed noise before quantisation, 1σ [km/h].
    speed_noise_kmh: float = 0.02
    #: Wheel-speed resolution [km/h] (J1939 SPN 84: 1/256 km/h).
    speed_resolution_kmh: float = 1.0 / 256.0
    #: Engine torque resolution, % of the plateau torque (J1939 SPN 513/514: 1 %).
    torque_resolution_pct: float = 1.0
    #: Engine speed resolution [rpm] (J1939 SPN 190: 0.125 rpm).
    engine_speed_resolution_rpm: float = 0.125

    def problems(self) -> list[str]:
        """Invalid values, as ``"key = value (expected ...)"`` lines."""
        out: list[str] = []
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            if not all(math.isfinite(x) and x >= 0 for x in values):
                out.append(f"{f.name} = {value!r} (expected numbers >= 0)")
        for name in ("radar_dropout_s", "camera_misclass_s"):
            lo, hi = getattr(self, name)
            if not 0 < lo <= hi:
                out.append(f"{name} = [{lo!r}, {hi!r}] (expected 0 < lo <= hi)")
        if not self.radar_max_range_m >= 30.0:
            out.append(f"radar_max_range_m = {self.radar_max_range_m!r} (expected >= 30)")
        return out


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A complete simulation set-up (everything but the seed)."""

    name: str = "custom"
    #: Length of the drive [s].
    duration_s: float = 600.0
    #: Absolute time of t = 0, ISO 8601 in UTC.
    start_time: str = DEFAULT_START
    #: Initial gap own front → target rear [m].
    initial_gap_m: float = 60.0
    #: Radar track id of the first target; later ids count up in random steps.
    first_track_id: int = 17
    route: RouteSpec = field(default_factory=RouteSpec)
    environment: Environment = field(default_factory=Environment)
    traffic: Traffic = field(default_factory=Traffic)
    sensors: SensorParams = field(default_factory=SensorParams)
    #: The truck ahead (the vehicle the estimator estimates).
    target: VehicleParams = field(default_factory=lambda: VehicleParams(mass_kg=21120.0))
    target_driver: DriverParams = field(default_factory=DriverParams)
    #: The own (ego) truck carrying radar, camera and map.
    own: VehicleParams = field(default_factory=VehicleParams)
    own_driver: DriverParams = field(default_factory=lambda: DriverParams(set_speed_mps=86.0 / 3.6))

    @property
    def start_time_ns(self) -> int:
        """``start_time`` as ns since the Unix epoch."""
        return _parse_start(self.start_time)

    def problems(self) -> list[str]:
        """Every invalid value, as ``"section.key = value (expected ...)"`` lines."""
        out: list[str] = []
        if not (math.isfinite(self.duration_s) and 10.0 <= self.duration_s <= MAX_DURATION_S):
            out.append(f"duration_s = {self.duration_s!r} (expected 10 to {MAX_DURATION_S:g})")
        if not (math.isfinite(self.initial_gap_m) and 20.0 <= self.initial_gap_m <= 140.0):
            out.append(f"initial_gap_m = {self.initial_gap_m!r} (expected 20 to 140)")
        if not 0 <= self.first_track_id < 10**6:
            out.append(f"first_track_id = {self.first_track_id!r} (expected 0 to 999999)")
        try:
            _parse_start(self.start_time)
        except ValueError as err:
            out.append(f"start_time = {self.start_time!r} ({err})")
        parts: tuple[tuple[str, Any], ...] = (
            ("route", self.route),
            ("environment", self.environment),
            ("traffic", self.traffic),
            ("sensors", self.sensors),
            ("target", self.target),
            ("target.driver", self.target_driver),
            ("own", self.own),
            ("own.driver", self.own_driver),
        )
        for prefix, part in parts:
            out.extend(f"{prefix}.{p}" for p in part.problems())
        return out

    def checked(self, where: str = "scenario") -> Scenario:
        """Self, or :class:`ScenarioError` naming ``where`` and the first invalid values."""
        problems = self.problems()
        if problems:
            more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
            raise ScenarioError(f"{where}: invalid {'; '.join(problems[:3])}{more}")
        return self


def _parse_start(text: str) -> int:
    stamp = datetime.fromisoformat(text.replace("Z", "+00:00"))
    if stamp.tzinfo is None:
        raise ValueError("expected a time zone, e.g. 2026-01-01T08:00:00Z")
    delta = stamp - datetime(1970, 1, 1, tzinfo=timezone.utc)
    return (delta.days * 86400 + delta.seconds) * 10**9 + delta.microseconds * 1000


# ----------------------------------------------------------------------------- built-ins


def _thesis() -> Scenario:
    """The thesis's test drive (chapter 6): 48 min behind a 21 120 kg truck, six segments.

    48 rather than 50 minutes keeps its MCAP within the 8 MB of a sample log.
    """
    return Scenario(
        name="thesis",
        duration_s=2880.0,
        route=RouteSpec(name="thesis"),
        environment=Environment(
            temperature_c=12.0, pressure_pa=101000.0, wind_mean_mps=1.0, wind_gust_mps=0.8
        ),
        traffic=Traffic(cut_ins=5, cut_in_duration_s=(25.0, 70.0), slow_vehicles=3),
        # Target: 21 120 kg (section 6.1); a DC13-class 400 hp tractor with semitrailer.
        target=VehicleParams(
            mass_kg=21120.0,
            rated_power_w=400 * HP_W,
            cd=0.62,
            front_area_m2=9.8,
            cr0=0.0055,
            coast_mode="freewheel",
        ),
        target_driver=DriverParams(set_speed_mps=82.0 / 3.6),
        # Own: a strong, lightly loaded truck that keeps up on every hill.
        own=VehicleParams(mass_kg=24000.0, rated_power_w=580 * HP_W, cd=0.6),
        own_driver=DriverParams(set_speed_mps=86.0 / 3.6),
    )


def _validation(
    name: str, *, mass_kg: float, net_hp: float, final_drive: float, cr0: float
) -> Scenario:
    """A Table 7.1 truck as the OWN vehicle, driving itself (cruise, coasting, full power).

    Its rated power is chosen so that the net wheel power at 80 km/h (the truth's
    ``max_power_w``) equals the thesis's "net P_max from CAN".
    """
    efficiency = 0.92
    own = VehicleParams(
        mass_kg=mass_kg,
        rated_power_w=net_hp * HP_W / efficiency,
        final_drive_ratio=final_drive,
        driveline_efficiency=efficiency,
        cd=0.6,
        front_area_m2=10.0,
        cr0=cr0,
        coast_mode="freewheel",
    )
    return Scenario(
        name=name,
        duration_s=1200.0,
        route=RouteSpec(name="thesis"),
        environment=Environment(temperature_c=10.0, wind_mean_mps=0.5),
        traffic=Traffic(cut_ins=1, slow_vehicles=0),
        # A truck ahead with 10 % more power per mass: it pulls away on hills and the own
        # truck, cruising 1 km/h faster, catches up on the flats.
        target=VehicleParams(
            mass_kg=0.8 * mass_kg, rated_power_w=0.88 * own.rated_power_w, cd=0.62
        ),
        target_driver=DriverParams(set_speed_mps=81.0 / 3.6),
        own=own,
        # Own cruise slightly faster than the target so ACC engages on flats; a long time gap
        # so the own truck climbs and coasts on its own most of the time.
        own_driver=DriverParams(set_speed_mps=82.0 / 3.6, time_gap_s=3.0),
    )


def _validation_acc() -> Scenario:
    """Truck A of Table 7.1 as the own vehicle, itself following with ACC most of the drive.

    The truck ahead follows its own leader (77 ± 5 km/h), the own truck follows it at 1.8 s
    with a set speed of 86 km/h: its throttle is modulated around light load, it coasts and
    retards when closing in, and true coasts are rare — as for a truck in traffic (issue 18).
    """
    base = _validation("truck-a-acc", mass_kg=42000.0, net_hp=490.0, final_drive=2.85, cr0=0.0055)
    # A truck ahead with less power per mass than the own: the own ACC closes in on climbs too.
    target = dataclasses.replace(
        base.target, mass_kg=44000.0, rated_power_w=0.85 * base.own.rated_power_w
    )
    return dataclasses.replace(
        base,
        target=target,
        traffic=dataclasses.replace(base.traffic, target_leader=True, slow_vehicles=0),
        target_driver=dataclasses.replace(base.target_driver, set_speed_mps=84.0 / 3.6),
        own_driver=dataclasses.replace(base.own_driver, set_speed_mps=86.0 / 3.6, time_gap_s=1.8),
    )


def _short() -> Scenario:
    """Three minutes over one climb and one descent, with one cut-in: for tests and samples."""
    return Scenario(
        name="short",
        duration_s=180.0,
        route=RouteSpec(name="short"),
        traffic=Traffic(cut_ins=1, cut_in_duration_s=(15.0, 20.0), first_event_s=120.0),
        target=VehicleParams(mass_kg=21120.0, rated_power_w=400 * HP_W, cd=0.62),
        own=VehicleParams(mass_kg=24000.0, rated_power_w=580 * HP_W),
    )


BUILTIN_SCENARIOS: Final[dict[str, Callable[[], Scenario]]] = {
    "thesis": _thesis,
    "truck-a": lambda: _validation(
        "truck-a", mass_kg=42000.0, net_hp=490.0, final_drive=2.85, cr0=0.0055
    ),
    "truck-b": lambda: _validation(
        "truck-b", mass_kg=15000.0, net_hp=270.0, final_drive=2.59, cr0=0.006
    ),
    "truck-c": lambda: _validation(
        "truck-c", mass_kg=57000.0, net_hp=560.0, final_drive=3.08, cr0=0.0055
    ),
    "truck-a-acc": _validation_acc,
    "short": _short,
}


def builtin_scenario(name: str) -> Scenario:
    """A built-in scenario by name; :class:`ScenarioError` if there is none."""
    factory = BUILTIN_SCENARIOS.get(name)
    if factory is None:
        raise ScenarioError(
            f"unknown scenario {name!r}: expected one of {', '.join(BUILTIN_SCENARIOS)} "
            "or a .toml file"
        )
    return factory()


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file (``*.toml`` or an existing path)."""
    text = str(name_or_path)
    path = Path(text)
    if text in BUILTIN_SCENARIOS and not path.suffix:
        return builtin_scenario(text)
    if path.suffix.lower() == ".toml" or path.exists():
        return scenario_from_toml(path)
    return builtin_scenario(text)


def scenario_from_toml(path: str | Path) -> Scenario:
    """Parse and check a scenario file; :class:`ScenarioError` names the file and the key."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise ScenarioError(f"{path}: scenario file not found") from err
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"{path}: cannot read scenario file ({err})") from err
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML ({err})") from err
    return scenario_from_dict(data, where=str(path))


#: TOML tables that map one-to-one onto a Scenario field of the same name.
_SECTIONS: Final = ("route", "environment", "traffic", "sensors")


def scenario_from_dict(data: Mapping[str, Any], *, where: str = "scenario") -> Scenario:
    """Build a scenario from parsed TOML; keys as in ``docs/simulator.md``.

    ``base = "<built-in name>"`` starts from that scenario; every other key overrides it.
    """
    data = dict(data)
    base_name = data.pop("base", None)
    if base_name is None:
        base = Scenario()
    elif isinstance(base_name, str):
        try:
            base = builtin_scenario(base_name)
        except ScenarioError as err:
            raise ScenarioError(f"{where}: base = {base_name!r}: {err}") from err
    else:
        raise ScenarioError(f"{where}: base = {base_name!r} (expected a built-in scenario name)")
    changes: dict[str, Any] = {}
    top_keys = {"name", "duration_s", "start_time", "initial_gap_m", "first_track_id"}
    for key, value in data.items():
        if key in top_keys:
            changes[key] = _convert(value, _hints(Scenario)[key], f"{where}: {key}")
        elif key in _SECTIONS:
            table = _table(value, f"{where}: [{key}]")
            current = getattr(base, key)
            if key == "route" and table and "name" not in table:
                current = RouteSpec(name=None)
            changes[key] = _update(current, table, f"{where}: {key}")
        elif key in ("target", "own"):
            table = dict(_table(value, f"{where}: [{key}]"))
            driver_table = _table(table.pop("driver", {}), f"{where}: [{key}.driver]")
            changes[key] = _update(getattr(base, key), table, f"{where}: {key}")
            changes[f"{key}_driver"] = _update(
                getattr(base, f"{key}_driver"), driver_table, f"{where}: {key}.driver"
            )
        else:
            allowed = sorted([*top_keys, "base", *_SECTIONS, "target", "own"])
            raise ScenarioError(f"{where}: unknown key {key!r} (expected one of {allowed})")
    scenario = dataclasses.replace(base, **changes)
    return scenario.checked(where)


def _table(value: Any, where: str) -> Mapping[str, Any]:
    if not isinstance(value, Mapping):
        raise ScenarioError(f"{where} must be a table, got {type(value).__name__}")
    return value


_T = typing.TypeVar("_T")


def _update(obj: _T, table: Mapping[str, Any], where: str) -> _T:
    hints = _hints(type(obj))
    names = {f.name for f in dataclasses.fields(obj)}  # type: ignore[arg-type]
    changes: dict[str, Any] = {}
    for key, value in table.items():
        if key not in names:
            raise ScenarioError(
                f"{where}: unknown key {key!r} (expected one of {', '.join(sorted(names))})"
            )
        changes[key] = _convert(value, hints[key], f"{where}.{key}")
    return dataclasses.replace(obj, **changes)  # type: ignore[type-var]


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _convert(value: Any, hint: Any, where: str) -> Any:
    """Check a TOML value against a field's type hint; ints are accepted for floats."""
    origin = typing.get_origin(hint)
    args = typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(value, inner[0], where)
    if origin is typing.Literal:
        if value not in args:
            raise ScenarioError(f"{where} = {value!r} (expected one of {list(args)})")
        return value
    if origin is tuple:
        if not isinstance(value, list):
            raise ScenarioError(f"{where} = {value!r} (expected an array)")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ScenarioError(f"{where} = {value!r} (expected {len(args)} values)")
        return tuple(
            _convert(v, a, f"{where}[{i}]")
            for i, (v, a) in enumerate(zip(value, args, strict=True))
        )
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where} = {value!r} (expected a number)")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ScenarioError(f"{where} = {value!r} (expected an integer)")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where} = {value!r} (expected a string)")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where} = {value!r} (expected true or false)")
        return value
    raise ScenarioError(f"{where}: unsupported setting type {hint!r}")  # pragma: no cover
