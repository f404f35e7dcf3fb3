"""The own truck as a sensor (issue 22): map grade error, wind and air density from its own CAN.

With its wheel force known from CAN (eq. 3.6: P = (M_engine − M_friction)·ω·η, F = P/v), the
own vehicle's longitudinal balance (3.7) leaves the specific residual

    r = F/m − (m_eff/m) a − g sin α_map − g c_r cos α − ρC_dA (v + w̄)|v + w̄|/(2m)   [m/s²],

(m_eff: the mass with its rotating parts; w̄: the drive's mean head wind where it is measured),
which is g·(sin α_true − sin α_map) plus the air force of the wind's changes, the own
parameters' errors and noise. Indexed by travelled distance and averaged over a length that
is long against the noise and the short map errors, 100·r/g is the **grade correction** [%]
(true ≈ map + correction) along the road. Averaged over time, the air force per mass
D = F/m − (m_eff/m) a − g(sin α_map + c_r cos α) = ρC_dA(v + w)|v + w|/(2m) gives the **air
speed** and the **head wind** w; with the own C_dA known and the wind at its prior, **ρ**.
ρ from the log's ambient temperature and pressure (ideal gas, dry air) is exact when they
exist.

Only samples where the own force is known count: not braking, engine torque, engine speed and
mass valid, speed above :attr:`OwnSensorSettings.min_speed_mps`. Every function here is a pure
function of arrays; ``causal=True`` uses trailing windows (only what has been driven so far),
the offline variant centred ones. docs/own_sensor.md gives the equations and test figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.ndimage import binary_erosion

from vahead_cli.arrays import BoolArray, FloatArray
from vahead_cli.frame.drive import DriveFrame
from vahead_cli.frame.normalise import (
    NormaliseSettings,
    ego_distance_m,
    own_track,
    smooth_and_differentiate,
)
from vahead_cli.physics import (
    VehicleParams,
    own_net_wheel_power_w,
    specific_road_load_mps2,
)

#: Specific gas constant of dry air [J/(kg·K)] (ISO 2533).
R_DRY_AIR_J_PER_KG_K = 287.05
#: 0 °C in kelvin.
ZERO_CELSIUS_K = 273.15


@dataclass(frozen=True, kw_only=True)
class OwnVehicleModel:
    """The own vehicle's parameters with their 1σ uncertainty (defaults: thesis Table 4.1)."""

    #: C_d·A [m²]; Table 4.1: 0.7 × 10 m².
    drag_area_m2: float = 7.0
    #: Its 1σ [m²]: Table 7.2 spans C_d 0.64–1.1 and A 9–12 m², about ±20 %.
    drag_area_sd_m2: float = 1.4
    #: Whether C_dA comes from the vehicle file (only then is ρ taken from the air term).
    drag_area_known: bool = False
    #: Rolling resistance c_r [-]; Table 4.1: 0.007 (light).
    cr: float = 0.007
    #: Its 1σ [-]: half the step between Table 4.1's 0.007 and 0.009.
    cr_sd: float = 0.001
    #: η of eq. (3.6) [-]; physics.VehicleParams: 0.9.
    driveline_efficiency: float = 0.9
    #: Its 1σ [-]: gearbox 0.96–0.98 × axle 0.93–0.96 gives 0.89–0.94.
    driveline_efficiency_sd: float = 0.03
    #: Air density when the log has no temperature/pressure [kg/m³]; Table 4.1: 1.125.
    rho_kg_m3: float = 1.125
    #: Its 1σ [kg/m³]: 1.10–1.35 kg/m³ spans 48 … −12 °C at 1013 hPa (docs/simulator.md).
    rho_sd_kg_m3: float = 0.08
    #: Gravitational acceleration [m/s²]; Table 4.1: 9.82.
    g_mps2: float = 9.82
    #: Equivalent mass of the rotating parts [kg]: m_eff = m + this in the balance
    #: (m_eff a = F − road load). 12 wheels with tyres and drums ≈ 15 kg·m² each at a 0.5 m
    #: rolling radius reflect ≈ 0.7 t, the engine through the top gear < 0.1 t (the target's
    #: δ prior, ``RobustSettings.inertia_prior``, from the same parts). Left out, the own
    #: truck's coasts down the descents where the targets coast read as a 0.02–0.03 % lower
    #: grade (simulator, own truck known).
    rotating_mass_kg: float = 800.0
    #: Vehicle length [m]: the grade force acts on the mean slope under the truck, centred
    #: half a length behind the map's position (its front); 16.5 m, the EU limit of a
    #: tractor with semitrailer (Directive 96/53/EC).
    length_m: float = 16.5


#: Relative 1σ of a vehicle-file C_dA or η (a coast-down or a data sheet: a few percent).
GIVEN_RELATIVE_SD = 0.03
#: Relative 1σ of a prior C_dA: Table 7.2 spans C_d 0.64–1.1 and A 9–12 m².
PRIOR_DRAG_AREA_RELATIVE_SD = 0.2
#: 1σ of a vehicle-file c_r [-] (tyre-label classes are 0.001 wide; a measured value is better).
GIVEN_CR_SD = 0.0003


def own_model_from_params(params: VehicleParams, given: frozenset[str]) -> OwnVehicleModel:
    """The observer's model from the own vehicle file's parameters.

    Parameters
    ----------
    params
        The vehicle file's parameters (Table 4.1 defaults where it is silent).
    given
        Names of the fields the file set (``OwnVehicle.given``); they get the small 1σ of a
        measured value, the others the prior's.
    """
    prior = OwnVehicleModel()
    cda = params.drag_area_m2
    known_cda = {"cd", "front_area_m2"} <= given
    eta = params.driveline_efficiency
    cr_given = "cr_light" in given or "cr_heavy" in given
    return OwnVehicleModel(
        drag_area_m2=cda,
        drag_area_sd_m2=(GIVEN_RELATIVE_SD if known_cda else PRIOR_DRAG_AREA_RELATIVE_SD) * cda,
        drag_area_known=known_cda,
        cr=params.cr_light,
        cr_sd=GIVEN_CR_SD if cr_given else prior.cr_sd,
        driveline_efficiency=eta,
        driveline_efficiency_sd=(
            GIVEN_RELATIVE_SD * eta
            if "driveline_efficiency" in given
            else prior.driveline_efficiency_sd
        ),
        rho_kg_m3=params.rho_kg_m3,
        rho_sd_kg_m3=prior.rho_sd_kg_m3,
        g_mps2=params.g_mps2,
    )


@dataclass(frozen=True, kw_only=True)
class OwnSensorSettings:
    """Thresholds and lengths of the own-vehicle observer (each with its reason)."""

    #: Lowest speed that counts [m/s]: F = P/v and the map's position degrade near standstill;
    #: 8 m/s is below any highway manoeuvre of the drives.
    min_speed_mps: float = 8.0
    #: Distance bin of the grade correction [m]: the simulator's map-error step.
    grade_bin_m: float = 10.0
    #: Averaging length of the grade correction [m]: long against the residual noise and the
    #: survey map's 400 m errors, short against navigation-map biases over whole hills (km).
    grade_smoothing_m: float = 1000.0
    #: Fewest grade windows along a drive for the map error's size to be taken from the
    #: drive (:func:`map_signal_sd_pct`) [-]: the variance of n independent windows is known
    #: to √(2/n), ±60 % at 5; shorter drives take the map prior's.
    min_map_windows: float = 5.0
    #: Length over which the residual's noise is correlated [m]: 5 s gusts at 80 km/h.
    noise_correlation_m: float = 110.0
    #: Time bin of wind and ρ [s].
    time_bin_s: float = 1.0
    #: Averaging time of wind and ρ [s]: twelve 5 s gust times; resolves a 120 s front ramp.
    wind_window_s: float = 60.0
    #: Time over which the residual's noise is correlated [s]: the gusts' 5 s.
    noise_correlation_s: float = 5.0
    #: Fraction of a window that must hold known samples for an estimate [-].
    min_window_fraction: float = 0.3
    #: 1σ of the map's short errors [%]: survey-grade maps are within ~0.1 % (docs/simulator.md).
    map_error_prior_pct: float = 0.1
    #: Their correlation length [m] (the simulator's 400 m).
    map_error_length_m: float = 400.0
    #: 1σ of a navigation map's bias along the road [%]: off by 0.2–0.5 % over whole hills.
    map_bias_prior_pct: float = 0.3
    #: Its correlation length [m] (the simulator's 3 km).
    map_bias_length_m: float = 3000.0
    #: 1σ of the head wind when ρ is taken from the air term [m/s]: a 3–5 m/s wind at truck
    #: height from a random direction.
    wind_prior_sd_mps: float = 2.5
    #: Subtract the drive's (causal: the drive so far's) mean residual from the grade
    #: correction: a constant own-parameter error (c_r, η, C_dA at cruise speed) cannot be told
    #: from a constant map bias; the unobservable mean bias enters the uncertainty instead.
    remove_drive_mean: bool = True


@dataclass(frozen=True, kw_only=True)
class OwnSignals:
    """The own vehicle's signals on one clock (arrays of equal length; NaN = no sample)."""

    t_s: FloatArray
    speed_mps: FloatArray
    accel_mps2: FloatArray
    distance_m: FloatArray
    grade_pct: FloatArray
    mass_kg: FloatArray
    engine_torque_nm: FloatArray
    friction_torque_nm: FloatArray
    engine_speed_rpm: FloatArray
    brake_active: FloatArray
    ambient_temperature_c: FloatArray
    ambient_pressure_pa: FloatArray
    #: The smoothing whose Savitzky–Golay derivative of the speed gave ``accel_mps2``; the
    #: force is filtered the same way (:func:`own_balance`). None: a logged acceleration of
    #: unknown filtering, the force taken per sample.
    accel_smoothing: NormaliseSettings | None = None


#: Signals without which the observer has nothing to observe.
NEEDED_COLUMNS = ("ego_mass_kg", "ego_engine_torque_nm", "ego_engine_speed_rpm", "ego_brake_active")


def own_signals_available(frame: DriveFrame) -> bool:
    """True when the frame carries the own CAN signals the observer needs."""
    return all(frame.has(name) for name in NEEDED_COLUMNS)


def own_signals_from_frame(frame: DriveFrame) -> OwnSignals:
    """The observer's inputs from a DriveFrame: smoothed own speed and acceleration
    (:func:`~vahead_cli.frame.normalise.own_track`), distance, map grade and CAN signals
    (friction torque 0 when absent, like eq. 3.6's validation)."""
    smoothing = NormaliseSettings()
    track = own_track(frame, smoothing)
    n = len(frame.t_s)
    friction = (
        frame.column("ego_engine_friction_torque_nm")
        if frame.has("ego_engine_friction_torque_nm")
        else np.zeros(n)
    )
    return OwnSignals(
        t_s=frame.t_s,
        speed_mps=track.speed_mps,
        accel_mps2=track.accel_mps2,
        distance_m=ego_distance_m(frame),
        grade_pct=track.grade_pct,
        mass_kg=frame.column("ego_mass_kg"),
        engine_torque_nm=frame.column("ego_engine_torque_nm"),
        friction_torque_nm=friction,
        engine_speed_rpm=frame.column("ego_engine_speed_rpm"),
        brake_active=frame.column("ego_brake_active"),
        ambient_temperature_c=frame.column("ambient_temperature_c"),
        ambient_pressure_pa=frame.column("ambient_pressure_pa"),
        accel_smoothing=None if frame.has("ego_accel_mps2") else smoothing,
    )


@dataclass(frozen=True, kw_only=True)
class GradeCorrection:
    """Map grade correction along the road: true grade ≈ map grade + ``correction_pct``."""

    #: Bin centres of travelled distance [m] (the ``ego_distance_m`` axis).
    distance_m: FloatArray
    correction_pct: FloatArray
    #: 1σ [%] of the window's noise (the scatter of the own residual in it).
    noise_sd_pct: FloatArray
    #: 1σ [%] of the constant the observer cannot see: the drive mean of a map bias (removed
    #: with the drive mean) or, with the mean kept, the own c_r's.
    constant_sd_pct: float
    #: 1σ [%] of the map's error averaged over the window, from this drive: the spread of the
    #: correction along the road less its noise (:func:`map_signal_sd_pct`), or the map
    #: prior's (:func:`map_window_sd_pct`) on a drive too short to tell.
    map_sd_pct: float

    @property
    def sd_pct(self) -> FloatArray:
        """1σ [%] of the correction: the window's noise and the constant."""
        return np.hypot(self.noise_sd_pct, self.constant_sd_pct)

    def at(self, distance_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Correction and its 1σ [%] at travelled distances [m] (e.g. ``ego_distance_m +
        target_range_m``, where the target is); NaN outside the observed road."""
        return _interp_nan(distance_m, self.distance_m, self.correction_pct, self.sd_pct)

    def blended_at(self, distance_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """The correction to add to the map grade and the 1σ [%] left: the inverse-variance
        combination of the map (correction 0 ± ``map_sd_pct``) and the observer (the
        correction ± its window noise). On a survey map whose errors are as small as the
        observer's noise about half the correction applies, on a navigation map's bias
        nearly all of it; where few own samples fill the window it shrinks towards the map.
        The constant the observer cannot see (the drive mean) is the map's and the
        correction's alike: it changes no weight and stays in the 1σ left. NaN outside the
        observed road."""
        correction, noise = _interp_nan(
            distance_m, self.distance_m, self.correction_pct, self.noise_sd_pct
        )
        return _blended(correction, noise, self.constant_sd_pct, self.map_sd_pct)

    def blended_sd_pct(self) -> FloatArray:
        """The 1σ [%] left after :meth:`blended_at` in every bin."""
        return _blended(
            self.correction_pct, self.noise_sd_pct, self.constant_sd_pct, self.map_sd_pct
        )[1]


def _blended(
    correction_pct: FloatArray, noise_sd_pct: FloatArray, constant_sd_pct: float, map_sd_pct: float
) -> tuple[FloatArray, FloatArray]:
    """Inverse-variance combination of the map (0 ± ``map_sd_pct``) and a correction with
    window noise ``noise_sd_pct``; the 1σ left adds the constant."""
    with np.errstate(invalid="ignore", divide="ignore"):  # a map error of 0 and no noise
        weight = map_sd_pct**2 / (map_sd_pct**2 + noise_sd_pct**2)
        window_sd = map_sd_pct * noise_sd_pct / np.hypot(map_sd_pct, noise_sd_pct)
    left: FloatArray = np.hypot(window_sd, constant_sd_pct)
    blended: FloatArray = weight * correction_pct
    return blended, left


def map_signal_sd_pct(
    correction_pct: FloatArray,
    noise_sd_pct: FloatArray,
    span_m: float,
    settings: OwnSensorSettings,
) -> float:
    """1σ [%] of the map's window-mean error on this drive (empirical Bayes).

    Along the road the correction is the map's error over the window plus the window's
    noise, independent of it, so the spread of the correction over the drive less the
    noise's mean square is the map error's own variance. NaN on a drive shorter than
    ``settings.min_map_windows`` windows, where that spread says too little.
    """
    ok = np.isfinite(correction_pct) & np.isfinite(noise_sd_pct)
    if span_m < settings.min_map_windows * settings.grade_smoothing_m or ok.sum() < 2:
        return float("nan")
    spread = float(np.var(correction_pct[ok]))
    noise = float(np.mean(noise_sd_pct[ok] ** 2))
    return math.sqrt(max(spread - noise, 0.0))


def map_window_sd_pct(settings: OwnSensorSettings) -> float:
    """1σ [%] of the map grade's error averaged over the correction's window: its short
    errors and its bias along the road (``map_error_prior_pct``, ``map_bias_prior_pct``)
    over ``grade_smoothing_m``."""
    window = settings.grade_smoothing_m
    return math.hypot(
        _mean_sd_pct(window, settings.map_error_prior_pct, settings.map_error_length_m),
        _mean_sd_pct(window, settings.map_bias_prior_pct, settings.map_bias_length_m),
    )


@dataclass(frozen=True, kw_only=True)
class AirEstimate:
    """Head wind, air speed and air density over time, each with its 1σ (NaN = unknown)."""

    t_s: FloatArray
    wind_mps: FloatArray
    wind_sd_mps: FloatArray
    #: Air speed v + w [m/s] the air term sees.
    air_speed_mps: FloatArray
    #: ρ used for the wind: from temperature/pressure, else the own model's prior [kg/m³].
    rho_kg_m3: FloatArray
    rho_sd_kg_m3: FloatArray
    #: ρ from the air term (only with the own C_dA known; the wind at its prior) [kg/m³].
    rho_air_term_kg_m3: FloatArray
    rho_air_term_sd_kg_m3: FloatArray
    #: "ambient" (temperature/pressure in the log) or "prior".
    rho_source: str

    def at(self, t_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Head wind and its 1σ [m/s] at times [s]; NaN outside the estimated span."""
        return _interp_nan(t_s, self.t_s, self.wind_mps, self.wind_sd_mps)


@dataclass(frozen=True, kw_only=True)
class OwnSensorResult:
    """What the own truck observed (docs/own_sensor.md)."""

    grade: GradeCorrection
    air: AirEstimate
    #: Per sample of the input: the specific residual r [m/s²] (NaN where the force is unknown).
    residual_mps2: FloatArray
    #: Per sample: whether the own force is known and the sample counts.
    known: BoolArray
    causal: bool


def air_density_kg_m3(temperature_c: npt.ArrayLike, pressure_pa: npt.ArrayLike) -> FloatArray:
    """Dry-air density ρ = p/(R T) [kg/m³] from temperature [°C] and pressure [Pa]."""
    t_k = np.asarray(temperature_c, dtype=np.float64) + ZERO_CELSIUS_K
    return np.asarray(pressure_pa, dtype=np.float64) / (R_DRY_AIR_J_PER_KG_K * t_k)


def own_force_per_mass_mps2(
    signals: OwnSignals, model: OwnVehicleModel, settings: OwnSensorSettings
) -> tuple[FloatArray, BoolArray]:
    """Own wheel force per mass F/m [m/s²] and where it is known.

    F = P/v with P from eq. (3.6); where the engine drags (net torque < 0) the losses run the
    other way, P_wheel = (M − M_f)·ω/η. Known: not braking, torque, speed, mass valid,
    v ≥ ``min_speed_mps``.
    """
    eta = model.driveline_efficiency
    power = own_net_wheel_power_w(
        signals.engine_torque_nm, signals.friction_torque_nm, signals.engine_speed_rpm, eta
    )
    power = np.where(power < 0.0, power / (eta * eta), power)
    v = signals.speed_mps
    with np.errstate(invalid="ignore", divide="ignore"):
        known = (
            np.isfinite(power)
            & np.isfinite(signals.accel_mps2)
            & np.isfinite(signals.grade_pct)
            & np.isfinite(signals.distance_m)
            & (signals.brake_active < 0.5)
            & (signals.mass_kg > 0.0)
            & (v >= settings.min_speed_mps)
        )
        force = np.where(known, power / v / signals.mass_kg, np.nan)
    return force, known


def _grade_behind_pct(signals: OwnSignals, model: OwnVehicleModel) -> tuple[FloatArray, FloatArray]:
    """Distance of the mass centre [m] and the map grade there [%] (the map's history)."""
    x = signals.distance_m
    ok = np.isfinite(x) & np.isfinite(signals.grade_pct)
    centre = x - 0.5 * model.length_m
    if not np.any(ok):
        return centre, np.full(x.size, np.nan)
    grade = np.interp(centre, x[ok], signals.grade_pct[ok])
    return centre, np.where(np.isfinite(centre), grade, np.nan)


@dataclass(frozen=True, kw_only=True)
class OwnBalance:
    """The own vehicle's longitudinal balance per sample (NaN where the force is unknown)."""

    #: Wheel force per mass F/m [m/s²].
    force_mps2: FloatArray
    #: D = F/m − (m_eff/m) a − g(sin α_map + c_r cos α) [m/s²]: the air term plus grade
    #: error and noise.
    air_mps2: FloatArray
    #: Travelled distance of the mass centre [m] (``ego_distance_m`` − L/2).
    centre_m: FloatArray
    #: Where the own force is known and the sample counts.
    known: BoolArray


def filtered_like_speed(
    t_s: FloatArray, force_mps2: FloatArray, known: BoolArray, smoothing: NormaliseSettings
) -> tuple[FloatArray, BoolArray]:
    """F/m [m/s²] seen through the filter that gave the acceleration, and where it is known.

    The acceleration is the Savitzky–Golay derivative of the speed over
    ``smoothing.smoothing_window_s``; the force per sample is not smoothed. Where the force
    steps (the fuel cut at a coast's start, a shift's open clutch, full load) the two sides of
    the balance then differ by the filter's smear, and not at random: measured on the varied
    set (own truck known), the residual was off by −0.17 % of grade in the own truck's in-gear
    coasts, −4.5 % in its shifts and +1.7 % at its full power — on the descents where the
    target coasts. The same derivative of the force's time integral is the force through the
    same filter (the speed is the integral of the acceleration). Samples whose window reaches
    an unknown force (braking, low speed) are dropped: their acceleration holds the brake.
    """
    dt = float(np.median(np.diff(t_s))) if t_s.size > 1 else 1.0
    impulse = np.cumsum(np.where(known, force_mps2, 0.0)) * dt
    _, filtered = smooth_and_differentiate(t_s, np.where(known, impulse, np.nan), smoothing)
    # The window of smooth_and_differentiate, in samples.
    width = max(round(smoothing.smoothing_window_s / dt) | 1, smoothing.smoothing_polyorder + 2)
    inside = binary_erosion(known, structure=np.ones(width, dtype=bool))
    kept = np.asarray(inside, dtype=bool) & np.isfinite(filtered)
    return np.where(kept, filtered, np.nan), kept


def own_balance(
    signals: OwnSignals, model: OwnVehicleModel, settings: OwnSensorSettings
) -> OwnBalance:
    """Wheel force and air force per mass of the own vehicle, per sample (module docstring)."""
    force, known = own_force_per_mass_mps2(signals, model, settings)
    if signals.accel_smoothing is not None:
        force, known = filtered_like_speed(signals.t_s, force, known, signals.accel_smoothing)
    centre, grade = _grade_behind_pct(signals, model)
    known = known & np.isfinite(grade)
    with np.errstate(invalid="ignore", divide="ignore"):
        accel = signals.accel_mps2 * (1.0 + model.rotating_mass_kg / signals.mass_kg)
    load = specific_road_load_mps2(accel, grade, model.cr, model.g_mps2)
    return OwnBalance(
        force_mps2=np.where(known, force, np.nan),
        air_mps2=np.where(known, force - load, np.nan),
        centre_m=centre,
        known=known,
    )


@dataclass(frozen=True, kw_only=True)
class _Windowed:
    """Window means over bins: mean, 1σ of the mean from the scatter, bins with data."""

    centre: FloatArray
    mean: FloatArray
    sd: FloatArray
    filled: FloatArray


def _window_mean(
    axis: FloatArray,
    values: FloatArray,
    bin_width: float,
    window: float,
    correlation: float,
    causal: bool,
) -> _Windowed:
    """Means of ``values`` over windows of ``window`` along ``axis`` (bins of ``bin_width``);
    centred, or trailing when ``causal``. The 1σ is the sample scatter over √(independent
    pieces), one piece per ``correlation`` of covered axis."""
    ok = np.isfinite(axis) & np.isfinite(values)
    if not np.any(ok):
        empty = np.empty(0)
        return _Windowed(centre=empty, mean=empty, sd=empty, filled=empty)
    lo = math.floor(float(np.min(axis[ok])) / bin_width)
    hi = math.floor(float(np.max(axis[ok])) / bin_width)
    index = np.floor(axis[ok] / bin_width).astype(np.int64) - lo
    n_bins = hi - lo + 1
    count = np.bincount(index, minlength=n_bins).astype(np.float64)
    total = np.bincount(index, weights=values[ok], minlength=n_bins).astype(np.float64)
    squares = np.bincount(index, weights=values[ok] ** 2, minlength=n_bins).astype(np.float64)
    filled = (count > 0).astype(np.float64)
    width = max(1, round(window / bin_width))

    def windowed(per_bin: FloatArray) -> FloatArray:
        cum = np.concatenate([[0.0], np.cumsum(per_bin)])
        i = np.arange(n_bins)
        start = i - width + 1 if causal else i - width // 2
        stop = i + 1 if causal else i - width // 2 + width
        diff = cum[np.clip(stop, 0, n_bins)] - cum[np.clip(start, 0, n_bins)]
        return np.asarray(diff, dtype=np.float64)

    n = windowed(count)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = windowed(total) / n
        var = np.maximum(windowed(squares) / n - mean**2, 0.0)
        pieces = np.maximum(windowed(filled) * bin_width / correlation, 1.0)
        sd = np.sqrt(var / pieces)
    covered = windowed(filled) / width
    centre = (np.arange(n_bins) + lo + 0.5) * bin_width
    return _Windowed(
        centre=centre,
        mean=mean,
        sd=sd,
        filled=covered,
    )


def _interp_nan(
    at: npt.ArrayLike, axis: FloatArray, values: FloatArray, sd: FloatArray
) -> tuple[FloatArray, FloatArray]:
    x = np.asarray(at, dtype=np.float64)
    ok = np.isfinite(values) & np.isfinite(sd)
    if not np.any(ok):
        return np.full(x.shape, np.nan), np.full(x.shape, np.nan)
    a, v, s = axis[ok], values[ok], sd[ok]
    return (
        np.interp(x, a, v, left=np.nan, right=np.nan),
        np.interp(x, a, s, left=np.nan, right=np.nan),
    )


def _mean_sd_pct(span: float, sd_pct: float, length_m: float) -> float:
    """1σ [%] of the mean of an OU error (1σ ``sd_pct``, correlation ``length_m``) over
    ``span`` [m]: √(2L/span) of it for a long span, all of it for a short one."""
    if span <= 0.0:
        return sd_pct
    return sd_pct * math.sqrt(min(1.0, 2.0 * length_m / span))


def grade_correction(
    residual_mps2: FloatArray,
    centre_m: FloatArray,
    model: OwnVehicleModel,
    settings: OwnSensorSettings,
    causal: bool,
) -> GradeCorrection:
    """Grade correction [%] along the mass-centre distance from the specific residual."""
    r = residual_mps2.copy()
    ok = np.isfinite(r)
    g = model.g_mps2
    if settings.remove_drive_mean:
        if causal:
            running = np.cumsum(np.where(ok, r, 0.0)) / np.maximum(np.cumsum(ok), 1)
            r = r - running
        elif np.any(ok):
            r = r - float(np.mean(r[ok]))
    w = _window_mean(
        centre_m,
        100.0 * r / g,
        settings.grade_bin_m,
        settings.grade_smoothing_m,
        settings.noise_correlation_m,
        causal,
    )
    span = float(np.ptp(centre_m[ok])) if np.any(ok) else 0.0
    if settings.remove_drive_mean:
        constant = _mean_sd_pct(span, settings.map_bias_prior_pct, settings.map_bias_length_m)
    else:
        constant = 100.0 * model.cr_sd
    keep = w.filled >= settings.min_window_fraction
    correction = np.where(keep, w.mean, np.nan)
    noise = np.where(keep, w.sd, np.nan)
    signal = map_signal_sd_pct(correction, noise, span, settings)
    return GradeCorrection(
        distance_m=w.centre,
        correction_pct=correction,
        noise_sd_pct=noise,
        constant_sd_pct=constant,
        map_sd_pct=signal if math.isfinite(signal) else map_window_sd_pct(settings),
    )


def _air_density(signals: OwnSignals, model: OwnVehicleModel) -> tuple[FloatArray, FloatArray, str]:
    rho = air_density_kg_m3(signals.ambient_temperature_c, signals.ambient_pressure_pa)
    if np.any(np.isfinite(rho)):
        ok = np.isfinite(rho)
        held = np.interp(signals.t_s, signals.t_s[ok], rho[ok])
        return held, np.zeros(held.size), "ambient"
    n = signals.t_s.size
    return np.full(n, model.rho_kg_m3), np.full(n, model.rho_sd_kg_m3), "prior"


def air_estimate(
    signals: OwnSignals,
    balance: OwnBalance,
    model: OwnVehicleModel,
    settings: OwnSensorSettings,
    causal: bool,
) -> AirEstimate:
    """Head wind, air speed and ρ over time from the air force per mass (module docstring)."""
    d, known = balance.air_mps2, balance.known
    rho, rho_sd, source = _air_density(signals, model)
    t = signals.t_s
    v = np.where(known, signals.speed_mps, np.nan)
    mass = np.where(known, signals.mass_kg, np.nan)
    # v_air|v_air| per sample: 2m D/(ρ C_dA), averaged over the window like D itself.
    air2 = 2.0 * mass * d / (rho * model.drag_area_m2)

    def win(values: FloatArray, correlation: float) -> _Windowed:
        return _window_mean(
            t, values, settings.time_bin_s, settings.wind_window_s, correlation, causal
        )

    w_air2 = win(air2, settings.noise_correlation_s)
    w_v = win(v, settings.noise_correlation_s)
    w_d = win(d, settings.noise_correlation_s)
    w_force = win(balance.force_mps2, settings.time_bin_s)
    # ρ itself is a measurement (or the prior): taken at the bin centres, not averaged.
    rho_at = np.interp(w_v.centre, t, rho)
    rho_sd_at = np.interp(w_v.centre, t, rho_sd)
    g = model.g_mps2
    map_sd = _mean_sd_pct(
        float(np.nanmean(w_v.mean)) * settings.wind_window_s if np.any(known) else 0.0,
        settings.map_error_prior_pct,
        settings.map_error_length_m,
    )
    d_sd = np.sqrt(
        w_d.sd**2
        + (g * map_sd / 100.0) ** 2
        + (g * model.cr_sd) ** 2
        + (model.driveline_efficiency_sd / model.driveline_efficiency * w_force.mean) ** 2
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        air_speed = np.sign(w_air2.mean) * np.sqrt(np.abs(w_air2.mean))
        rel = np.sqrt(
            (d_sd / w_d.mean) ** 2
            + (rho_sd_at / rho_at) ** 2
            + (model.drag_area_sd_m2 / model.drag_area_m2) ** 2
        )
        wind_sd = 0.5 * np.abs(air_speed) * rel
        rho_air = rho_at * w_air2.mean / w_v.mean**2
        rho_rel = np.sqrt(
            (d_sd / w_d.mean) ** 2
            + (model.drag_area_sd_m2 / model.drag_area_m2) ** 2
            + (2.0 * settings.wind_prior_sd_mps / w_v.mean) ** 2
        )
    keep = w_v.filled >= settings.min_window_fraction
    nan = np.full(keep.size, np.nan)
    known_cda = model.drag_area_known
    return AirEstimate(
        t_s=w_v.centre,
        wind_mps=np.where(keep, air_speed - w_v.mean, nan),
        wind_sd_mps=np.where(keep, wind_sd, nan),
        air_speed_mps=np.where(keep, air_speed, nan),
        rho_kg_m3=np.where(keep, rho_at, nan),
        rho_sd_kg_m3=np.where(keep, rho_sd_at, nan),
        rho_air_term_kg_m3=np.where(keep & known_cda, rho_air, nan),
        rho_air_term_sd_kg_m3=np.where(keep & known_cda, np.abs(rho_air) * rho_rel, nan),
        rho_source=source,
    )


def observe_own(
    signals: OwnSignals,
    model: OwnVehicleModel | None = None,
    settings: OwnSensorSettings | None = None,
    *,
    causal: bool = False,
) -> OwnSensorResult:
    """Run the own-vehicle road-load observer.

    Parameters
    ----------
    signals
        The own vehicle's signals on one clock (:func:`own_signals_from_frame`).
    model
        The own vehicle's parameters and their 1σ (default: Table 4.1 priors).
    settings
        Observer settings (default :class:`OwnSensorSettings`).
    causal
        Trailing windows (what an on-line observer knows) instead of centred ones.

    Returns
    -------
    OwnSensorResult
        Grade correction along the distance, wind/air speed/ρ over time, the residual.
    """
    model = model or OwnVehicleModel()
    settings = settings or OwnSensorSettings()
    balance = own_balance(signals, model, settings)
    known = balance.known
    air = air_estimate(signals, balance, model, settings, causal)
    rho, _, _ = _air_density(signals, model)
    air_speed = signals.speed_mps + wind_level_mps(signals.t_s, air, settings, causal)
    with np.errstate(invalid="ignore"):
        air_term = rho * model.drag_area_m2 * air_speed * np.abs(air_speed)
        residual = balance.air_mps2 - air_term / (2.0 * signals.mass_kg)
    residual = np.where(known, residual, np.nan)
    return OwnSensorResult(
        grade=grade_correction(residual, balance.centre_m, model, settings, causal),
        air=air,
        residual_mps2=residual,
        known=known,
        causal=causal,
    )


def wind_level_mps(
    t_s: FloatArray, air: AirEstimate, settings: OwnSensorSettings, causal: bool
) -> FloatArray:
    """The head wind [m/s] per sample that the grade residual's air term takes: the drive's
    mean (causal: the mean so far) where ρ is measured and the mean's 1σ is below the wind
    prior's, else 0.

    A steady head wind w adds ρC_dA(2vw + w²)/(2m) to the residual. Its constant part goes
    with the drive mean, but 2vw follows the speed along the road (−4 m/s on a climb is
    −0.04 % of grade at 5 m/s and 80 km/h on a 40 t truck), and would be read as map error
    at the climbs. The wind's changes stay in the residual: over the grade window they
    cannot be told from a map error, and the target passes them in the same air.
    """
    ok = np.isfinite(air.wind_mps) & np.isfinite(air.wind_sd_mps)
    if air.rho_source != "ambient" or not ok.any():
        return np.zeros(t_s.size)
    if float(np.median(air.wind_sd_mps[ok])) >= settings.wind_prior_sd_mps:
        return np.zeros(t_s.size)
    if not causal:
        return np.full(t_s.size, float(np.mean(air.wind_mps[ok])))
    running = np.cumsum(np.where(ok, air.wind_mps, 0.0)) / np.maximum(np.cumsum(ok), 1)
    level = np.where(np.cumsum(ok) > 0, running, 0.0)
    return np.interp(t_s, air.t_s, level, left=0.0)
