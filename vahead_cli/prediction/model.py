"""The speed of the truck ahead integrated forward over the road ahead (eq. 3.7 per mass).

Per unit of mass, with the lumped values the robust method identifies (docs/accuracy.md):

    (1 + δ) dv/dt = f − C_air v² − g (c_r cos α + sin α),

C_air = ρC_dA/(2m) [1/m], c_r the effective rolling resistance, δ the rotating-inertia share,
f = F_w/m the specific wheel force. The driver picks f:

- cruise: f = f_held + (v_set − v)/τ — a proportional speed controller towards the set
  speed on top of the force it holds, f_held, which follows the road load with a lag (a cruise
  control does not know the grade) and starts from the measured force; limited to
  [0, f_max(v)]: well below the set speed it is full power; above it the truck coasts (f = 0);
- full power: f_max(v) = min(p / v, f_cap), p = P/m the specific power of the full-power
  envelope (constant power through an automated gearbox) and f_cap its low-speed force cap;
- descent: above the hold speed v_hold the brakes hold it: f = min(f, load + (v_hold − v)/τ);
- gear shifts: at full power the speed changes through the gears, and every gear step of
  speed interrupts the force for a shift time, so on average (1 + δ) a = f_max (1 − k|a|) −
  load with k = t_shift / (v ln r) (:func:`shift_loss_s_per_m`): a climb costs speed
  faster than the power alone says, and the truck regains it slower; the steady crawl speed
  is the same (no shifts at constant speed).

Pure functions of plain arrays, vectorised across start times (and parameter variants): one
time step advances every start at once (:func:`integrate_speed`), so predictions from every
second of a 10 h drive cost one short loop over the horizon. :class:`SpeedPredictor` is the
small stateful wrapper of one start (filterpy style).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vahead_cli.arrays import FloatArray, IntArray
from vahead_cli.errors import VaheadError
from vahead_cli.physics import HIGHWAY_SPEED_MPS, sin_cos_grade


@dataclass(frozen=True, kw_only=True)
class PredictionSettings:
    """Every threshold of the prediction; variants via :func:`dataclasses.replace`.

    Attributes
    ----------
    horizons_s
        Horizons of predictions.csv [s]: 10, 30, 60, 120 (DESIGN.md).
    step_s
        Integration step [s]: 1. The fastest dynamics is the speed controller (τ = 5 s), so
        explicit Euler at 1 s is stable (step/τ = 0.2) and errs ≤ 0.5 km/h against 0.1 s
        steps in the transients of a climb and a descent (tests/test_prediction_model.py),
        a quarter of the prediction's own error at 60 s.
    g_mps2
        Gravitational acceleration [m/s²]: 9.82 (thesis Table 4.1).
    controller_time_s
        τ of the driver's speed controller [s] until the target's own history has chosen one
        (``controller_time_grid_s``): 5. A truck cruise control's PI reacts to a speed error
        of 1 m/s with ≈ 40 % load (≈ 0.2–0.3 m/s² of a loaded truck), i.e. closes the error
        in ≈ 4–5 s; ACC and downhill speed control act on the same time scale.
    inertia_factor
        δ, the rotating-inertia share of the mass: 0.03, the robust method's prior
        (RobustSettings.inertia_prior: wheels and axles ≈ 0.7–1 t of a 20–60 t truck).
    force_cap_speed_mps
        f_cap = p / this speed: 30 km/h. Below it the full-load torque of the lowest highway
        gears, not the power, limits the force; highway climbs stay above it, so it only
        keeps p/v finite near standstill.
    feedforward_time_s
        The controller takes over a change of the road load with this time constant [s]: 10.
        A cruise control does not know the grade; its integral term (reset time ≈ 10 s for
        a truck's PI speed controller — the simulator's driver uses the same) finds the new
        load through the speed error, so a climb first costs speed before the throttle
        follows. The prediction starts from the measured force, road load + (1 + δ) a.
        Used until the target's own history has chosen one (``feedforward_time_grid_s``).
    controller_time_grid_s, feedforward_time_grid_s
        The driver responses a target's history chooses from [s]: τ 3, 5, 8, 12 and the
        feedforward lag 5, 10, 20 (every pair). Drivers and controllers differ: an ACC or a
        "power" cruise mode closes a speed error in ≈ 3 s, economy modes and drivers who
        let the speed sag on a climb in 10 s and more, and a PI's reset time spans
        ≈ 5–20 s; steps of ≈ × 1.6 resolve that range at a fraction of the prediction's own
        error. The pair with the smallest mean absolute error of the target's own
        predictions resolved before the issue time (all horizons, against its measured
        speed: causal, no truth) is used (:func:`vahead_cli.prediction.learn.chosen_response`);
        the defaults above until ``response_min_count`` errors are resolved. Both grids
        must hold their default.
    response_min_count
        Resolved errors of a target before its history chooses its driver response: 30 (as
        ``residual_min_count``: the mean absolute error of 30 errors is within ≈ ± 20 %).
    response_sample_s
        The candidate responses predict from one start per this much issue time [s]: 10.
        Predictions issued a second apart share all but a second of their horizon, so their
        errors are nearly the same; every 10th start keeps the choice's information at a
        tenth of the cost (12 candidates then cost ≈ 1.2 integrations per start beside the
        band's 5).
    shift_time_s
        Torque interruption of one gear shift of an automated truck gearbox [s]: 0.7
        (Scania Opticruise, Volvo I-Shift and similar AMTs: 0.5–1 s from clutch open to
        clutch closed). 0 turns the shift loss off.
    gear_step_ratio
        Ratio step between neighbouring gears [-]: 1.28. A 12-speed range-splitter box
        spans ≈ 15–17:1 over 11 steps (16^(1/11) ≈ 1.29); splitter steps ≈ 1.2–1.3.
    min_speed_mps
        The predicted speed stays ≥ this [m/s]: 1, a crawling truck does not roll back.
    coast_above_set_mps
        Above set speed + this [m/s] the truck coasts (f = 0): 0. A cruise control asks for
        no fuel above its set speed (its P term is negative); trucks then coast in gear or
        with the driveline open (eco-roll) until the speed is back below the set speed.
    hold_offset_default_mps
        Descent hold speed before the target has shown one: set speed + 5 km/h, the factory
        setting of truck downhill speed control (brake cruise offset; the simulator's too).
    held_max_accel_mps2
        A 1 Hz sample counts as speed-held when |a| < this [m/s²]: 0.05. The target's
        acceleration from radar range rate has σ ≈ 0.01–0.02 m/s² (NormaliseSettings); a PI
        cruise control holds within ± 0.5 km/h, i.e. |a| ≲ 0.03 m/s².
    cruise_grade_pct
        Grades [%] on which a held speed is the cruise set speed: −0.5 to +1.0. Below
        −0.5 % the truck may be coasting or braked (equilibrium coasting grade ≈ −1 to −1.5 %,
        C_air v² + g c_r ≈ 0.1–0.15 m/s²); above +1 % a heavy truck may be at full power
        (critical grades start at ≈ 1 %).
    descent_push_mps2
        A held sample is a descent hold when coasting would accelerate it by more than this
        [m/s²]: 0.1 (ten times the acceleration noise: gravity clearly exceeds the road load,
        so only the brakes can hold the speed).
    nominal_c_air_per_m, nominal_cr
        Lumped values for the descent test before the target's own are estimated: C_air =
        ρC_dA/(2m) with ρ 1.225, C_dA 7 m², m 30 t (1.4e-4 1/m); c_r 0.0075 (the robust
        method's prior).
    power_rel_sd
        Relative standard deviation of p for the band: 0.023. Each climb's p is the median of
        its samples within 8 % below its own highest sustained p
        (RobustSettings.full_power_rel_tol), and p their weighted mean; a value uniform over
        that 8 % has σ = 0.08/√12 (one climb; more climbs only narrow it).
    typical_critical_grade_pct
        Until the target's own history shows its climbing power, it is taken to be at least
        a typical heavy truck's: the power that holds 80 km/h on 2 % with its own C_air and
        c_r (thesis §5.1 after Slettengren 2006: a 420 hp truck of 40 t can accelerate at
        80 km/h up to ≈ 2 %, of 20 t up to ≈ 4 %). The envelope's p before a climb has
        shown the engine's limit is only what the truck has needed so far — measured on
        the varied set, starts whose p was below 70 % of the track's final p erred by
        11.5 km/h at 60 s on climbs (a third of the whole climb error) — and the full-power
        evidence rule (RobustSettings.full_power_min_speed_loss_mps) passes part-load
        pulls too (cruise-dsc dsc1: 1.1 and 4.4 W/kg for 7.4 W/kg).
    typical_power_rel_sd
        Relative standard deviation of p for the band where p is the typical truck's: 0.3.
        The same engine spans ≈ 2–4 % of critical grade from 40 t to 20 t (thesis §5.1), a
        factor ≈ 1.6 in p: ± 0.3 about its middle.
    c_air_rel_sd_default
        Relative standard deviation of C_air when the estimate gives no interval: 0.15.
    band_z
        z of the central 90 % band: 1.645.
    cr_tradeoff_speed_mps
        A C_air variant moves c_r so that the road load at this speed stays: 80 km/h. Coasts
        decelerate through 70–85 km/h, so the fit fixes C_air v² + g c_r there and the two
        trade off along it (RobustSettings.cr_prior).
    climb_power_min_grade_pct, climb_power_min_decel_mps2, climb_power_speed_deficit_mps
        A 1 Hz sample shows the target's climbing power when the grade is > 1 % (clearly
        uphill: the road load is dominated by the grade, not the uncertain C_air), it
        decelerates by more than 0.05 m/s² (beyond the acceleration noise) and it is more
        than 2 m/s below its set speed (7 km/h: far beyond the ± 0.5 km/h a cruise control
        holds, where its proportional term alone asks for most of full load): a driver who
        wants the speed back and still loses it gives what the truck has. Measured on the
        varied set: 1 m/s / 2 m/s / none gave a 60 s climb MAE of 3.3 / 3.2 / 3.4 km/h and a
        minimum-speed MAE of 3.3 / 3.1 / 3.6 km/h; the running mean instead of the median
        removed the +1.8 km/h bias but raised the MAE (3.8 km/h), being noisier.
    climb_power_min_count
        The climbing power replaces the envelope's p from this many samples on: 20 (20 s of
        climbing at full power; the median's error is then ≈ σ/4).
    set_speed_push_accel_mps2
        The set speed is at least every speed at which the target accelerated by more than
        this [m/s²] uphill (grade > ``climb_power_min_grade_pct``): 0.1, five times the
        acceleration noise. Gravity does not push a truck up a climb, so it was under power
        below the speed its driver or cruise control wanted. The held speeds' median alone
        keeps a speed held behind slower traffic early in a track (the bundled sample's
        target 29: 70.7 km/h learned while it cruised at 82–85, predicted −11 km/h at 30 s);
        measured, the sample's 30 s MAE 5.0 → 3.9 km/h, the varied set's 60 s all / climb /
        minimum speed 1.76 / 1.99 / 2.31 → 1.73 / 2.00 / 2.30.
    residual_change_mps
        The band's past errors are scaled by (this + |predicted change|) [m/s] before their
        quantiles are taken, and the quantiles scaled back by the new prediction's own
        factor (normalised conformal prediction): 1 m/s (3.6 km/h, beyond the cruise
        scatter). A climb's errors grow with the speed change it predicts; unscaled, the
        many cruise errors would size the band of a climb.
    residual_prior_sd
        Standard deviation of the scaled error (error / (residual_change_mps + |predicted
        change|)) before the drive has shown residual_min_count errors: 0.5 — a prediction
        errs by about half the change it predicts (plus ± 1.8 km/h of cruise scatter). For
        comparison, measured on the varied set over whole drives: 90 % range of the scaled
        error −0.6 … +0.5, σ 0.3–0.45 by horizon; the prior is a little wider, as a drive's
        first minutes are the least known (with no prior, coverage there was 45–66 %).
    residual_min_count
        The band adds the predictor's own past errors (resolved before the issue time) once
        at least this many exist: 30 (their 5 % and 95 % quantiles then rest on ≥ 1.5
        samples each side).
    residual_bin, residual_range
        Resolution and range of the (scaled) error quantiles: 0.005 over ± 10 — at a
        predicted change of 5 m/s the quantile is exact to 0.03 m/s; the measured 90 % range
        of the scaled error is −0.6 … +0.5, so ± 10 clips nothing that matters.
    residual_refresh_s
        The residual quantiles are recomputed every this many seconds of issue time: 60 (the
        pool grows by ≤ 60 errors per target in that time, a few % of it after 30 min).
    climb_min_length_m
        A climb is at least this long [m]: 300 (issue 19).
    climb_smoothing_m
        The grade is averaged over this distance [m] before the climb test: 100. A truck's
        speed responds to the grade over ≥ 10 s ≈ 200 m; the map's sample-to-sample noise
        would otherwise split one climb into many.
    climb_lead_s
        The climb prediction is issued when the target is this far from the climb [s]: 60
        (issue 19).
    climb_max_horizon_s
        Longest climb prediction [s]: 900 (a 5 km climb at 20 km/h).
    road_step_m
        Resolution of the road-ahead grid [m]: 10 (the map's grade changes over ≥ 50 m).
    """

    horizons_s: tuple[float, ...] = (10.0, 30.0, 60.0, 120.0)
    step_s: float = 1.0
    g_mps2: float = 9.82
    controller_time_s: float = 5.0
    inertia_factor: float = 0.03
    force_cap_speed_mps: float = 30.0 / 3.6
    shift_time_s: float = 0.7
    gear_step_ratio: float = 1.28
    min_speed_mps: float = 1.0
    coast_above_set_mps: float = 0.0
    feedforward_time_s: float = 10.0
    controller_time_grid_s: tuple[float, ...] = (3.0, 5.0, 8.0, 12.0)
    feedforward_time_grid_s: tuple[float, ...] = (5.0, 10.0, 20.0)
    response_min_count: int = 30
    response_sample_s: float = 10.0
    hold_offset_default_mps: float = 5.0 / 3.6
    held_max_accel_mps2: float = 0.05
    cruise_grade_pct: tuple[float, float] = (-0.5, 1.0)
    descent_push_mps2: float = 0.1
    nominal_c_air_per_m: float = 1.4e-4
    nominal_cr: float = 0.0075
    power_rel_sd: float = 0.023
    typical_critical_grade_pct: float = 2.0
    typical_power_rel_sd: float = 0.3
    c_air_rel_sd_default: float = 0.15
    band_z: float = 1.645
    cr_tradeoff_speed_mps: float = 80.0 / 3.6
    climb_power_min_grade_pct: float = 1.0
    climb_power_min_decel_mps2: float = 0.05
    climb_power_speed_deficit_mps: float = 2.0
    climb_power_min_count: int = 20
    set_speed_push_accel_mps2: float = 0.1
    residual_change_mps: float = 1.0
    residual_prior_sd: float = 0.5
    residual_min_count: int = 30
    residual_refresh_s: float = 60.0
    residual_bin: float = 0.005
    residual_range: float = 10.0
    climb_min_length_m: float = 300.0
    climb_smoothing_m: float = 100.0
    climb_lead_s: float = 60.0
    climb_max_horizon_s: float = 900.0
    road_step_m: float = 10.0

    def __post_init__(self) -> None:
        bad = [
            name
            for name in (
                "step_s",
                "controller_time_s",
                "road_step_m",
                "climb_min_length_m",
                "response_sample_s",
            )
            if not (np.isfinite(getattr(self, name)) and getattr(self, name) > 0)
        ]
        if self.controller_time_s not in self.controller_time_grid_s or any(
            not t > 0 for t in self.controller_time_grid_s
        ):
            bad.append("controller_time_grid_s")
        if self.feedforward_time_s not in self.feedforward_time_grid_s or any(
            not t >= 0 for t in self.feedforward_time_grid_s
        ):
            bad.append("feedforward_time_grid_s")
        if not (self.gear_step_ratio > 1 and self.shift_time_s >= 0):
            bad.append("gear_step_ratio" if not self.gear_step_ratio > 1 else "shift_time_s")
        if bad or not self.horizons_s or min(self.horizons_s) <= 0:
            raise VaheadError(
                f"prediction settings: {', '.join(bad) or 'horizons_s'} must be > 0 (a grid: "
                "holding its default), got "
                + ", ".join(f"{n} = {getattr(self, n)!r}" for n in bad or ["horizons_s"])
            )


@dataclass(frozen=True, kw_only=True)
class RoadAhead:
    """The grade profile along the road, on a uniform distance grid (an e-horizon's content).

    ``sin_a[k]`` and ``cos_a[k]`` hold the road angle's sine and cosine over
    ``[start_m + k·step_m, start_m + (k+1)·step_m)``; beyond the grid the road is unknown and
    every prediction that reaches there is NaN.
    """

    start_m: float
    step_m: float
    grade_pct: FloatArray
    sin_a: FloatArray
    cos_a: FloatArray

    @property
    def end_m(self) -> float:
        """End of the known road [m]."""
        return self.start_m + self.step_m * self.grade_pct.size

    def cell(self, position_m: FloatArray) -> IntArray:
        """Grid index of each position; −1 where the road there is unknown."""
        with np.errstate(invalid="ignore"):
            k = np.floor((position_m - self.start_m) / self.step_m)
            ok = np.isfinite(k) & (k >= 0) & (k < self.grade_pct.size)
        return np.where(ok, k, -1).astype(np.int64)

    def grade_at(self, position_m: FloatArray) -> FloatArray:
        """Grade [%] at each position (NaN where unknown)."""
        k = self.cell(np.asarray(position_m, dtype=np.float64))
        return np.where(k >= 0, self.grade_pct[np.maximum(k, 0)], np.nan)


def road_ahead(distance_m: FloatArray, grade_pct: FloatArray, step_m: float = 10.0) -> RoadAhead:
    """The road grid from a grade profile over distance (NaN samples and standstill dropped).

    Offline the profile is the own vehicle's map grade over its travelled distance; online an
    e-horizon (ADASIS-like: grade by distance ahead) gives the same pairs.

    Raises
    ------
    VaheadError
        Fewer than two samples with a distance and a grade.
    """
    d = np.asarray(distance_m, dtype=np.float64)
    g = np.asarray(grade_pct, dtype=np.float64)
    ok = np.isfinite(d) & np.isfinite(g)
    d, g = d[ok], g[ok]
    if d.size:
        keep = np.concatenate([[True], np.diff(d) > 1e-6])
        d, g = d[keep], g[keep]
    if d.size < 2 or not np.all(np.diff(d) > 0):
        raise VaheadError(
            f"road ahead: expected ≥ 2 samples of increasing distance with a grade, got {d.size}"
        )
    n = max(int(np.floor((d[-1] - d[0]) / step_m)), 1)
    centres = d[0] + step_m * (np.arange(n) + 0.5)
    grid = np.interp(centres, d, g)
    sin_a, cos_a = sin_cos_grade(grid)
    return RoadAhead(start_m=float(d[0]), step_m=step_m, grade_pct=grid, sin_a=sin_a, cos_a=cos_a)


@dataclass(frozen=True, kw_only=True)
class LumpedVehicle:
    """The target's lumped parameters, one value per start (arrays broadcast together).

    Attributes
    ----------
    c_air_per_m
        C_air = ρC_dA/(2m) [1/m].
    cr
        Effective rolling-resistance coefficient [-].
    power_per_mass_w_kg
        p = P_max/m, the specific power of the full-power envelope [W/kg].
    """

    c_air_per_m: FloatArray
    cr: FloatArray
    power_per_mass_w_kg: FloatArray


@dataclass(frozen=True, kw_only=True)
class DriverModel:
    """The driver, values per start (arrays broadcast together).

    Attributes
    ----------
    set_speed_mps, hold_speed_mps
        Cruise set speed and descent hold speed [m/s].
    controller_time_s
        τ of its speed controller [s] (:class:`PredictionSettings`).
    feedforward_time_s
        Lag of its held force behind the road load [s]; 0: none.
    """

    set_speed_mps: FloatArray
    hold_speed_mps: FloatArray
    controller_time_s: FloatArray
    feedforward_time_s: FloatArray


def road_load_mps2(
    speed_mps: FloatArray,
    sin_a: FloatArray,
    cos_a: FloatArray,
    c_air_per_m: FloatArray,
    cr: FloatArray,
    g_mps2: float,
) -> FloatArray:
    """C_air v² + g (c_r cos α + sin α) [m/s²]: the specific force that holds the speed."""
    v = speed_mps
    load: FloatArray = c_air_per_m * v * v + g_mps2 * (cr * cos_a + sin_a)
    return load


def acceleration_mps2(
    speed_mps: FloatArray,
    load_mps2: FloatArray,
    feedforward_mps2: FloatArray,
    vehicle: LumpedVehicle,
    driver: DriverModel,
    settings: PredictionSettings,
) -> FloatArray:
    """dv/dt [m/s²] of the driver model (module docstring) at the given speed and road load.

    ``feedforward_mps2`` is the controller's held force (the road load it has taken over);
    with the load itself the controller knows the road at once.
    """
    v = speed_mps
    f_max = vehicle.power_per_mass_w_kg / np.maximum(v, settings.force_cap_speed_mps)
    tau = driver.controller_time_s
    f = np.clip(feedforward_mps2 + (driver.set_speed_mps - v) / tau, 0.0, f_max)
    # Above the set speed the fuel is cut: the truck coasts (eco-roll, or in gear).
    f = np.where(v > driver.set_speed_mps + settings.coast_above_set_mps, 0.0, f)
    f = np.minimum(f, load_mps2 + (driver.hold_speed_mps - v) / tau)
    inertia = 1.0 + settings.inertia_factor
    # At full power the gearbox shifts as the speed changes: each shift interrupts the force
    # for shift_time_s once per gear step of speed (module docstring).
    share = np.where(f >= f_max, f_max * shift_loss_s_per_m(v, settings), 0.0)
    share = np.minimum(share, 0.5 * inertia)
    out: FloatArray = (f - load_mps2) / (inertia + np.sign(f - load_mps2) * share)
    return out


def typical_power_w_kg(
    c_air_per_m: FloatArray, cr: FloatArray, settings: PredictionSettings
) -> FloatArray:
    """p [W/kg] of a typical heavy truck with these lumped values: the specific power that
    holds 80 km/h on ``settings.typical_critical_grade_pct`` (:class:`PredictionSettings`)."""
    sin_a, cos_a = sin_cos_grade(np.asarray(settings.typical_critical_grade_pct))
    load = road_load_mps2(
        np.asarray(HIGHWAY_SPEED_MPS), sin_a, cos_a, c_air_per_m, cr, settings.g_mps2
    )
    power: FloatArray = HIGHWAY_SPEED_MPS * load
    return power


def full_power_w_kg(
    speed_mps: FloatArray,
    accel_mps2: FloatArray,
    load_mps2: FloatArray,
    settings: PredictionSettings,
) -> FloatArray:
    """The specific power p [W/kg] that explains a full-power motion under the shift model:
    p = v ((1 + δ) a + load) / (1 − k |a|), the inverse of :func:`acceleration_mps2` there."""
    k = shift_loss_s_per_m(speed_mps, settings)
    gross = (1 + settings.inertia_factor) * accel_mps2 + load_mps2
    with np.errstate(invalid="ignore"):
        kept = np.maximum(1.0 - k * np.abs(accel_mps2), 0.5)
    p: FloatArray = np.maximum(speed_mps, settings.force_cap_speed_mps) * gross / kept
    return p


def shift_loss_s_per_m(speed_mps: FloatArray, settings: PredictionSettings) -> FloatArray:
    """k = t_shift / (v ln r) [s²/m]: the share of time at full power spent shifting per
    unit of |dv/dt|.

    At full power an automated gearbox shifts whenever the engine speed leaves its band:
    once per relative speed change ln r (r the ratio step), i.e. |dv/dt| / (v ln r) shifts
    per second, each interrupting the force for t_shift. The force lost on average is
    f_max k |dv/dt|, so (1 + δ) a = f_max (1 − k |a|) − load.
    """
    v = np.maximum(speed_mps, settings.force_cap_speed_mps)
    k: FloatArray = settings.shift_time_s / (v * np.log(settings.gear_step_ratio))
    return k


def integrate_speed(
    speed0_mps: FloatArray,
    position0_m: FloatArray,
    vehicle: LumpedVehicle,
    driver: DriverModel,
    road: RoadAhead,
    record_steps: IntArray,
    settings: PredictionSettings,
    force0_mps2: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Speed and position of every start after each of ``record_steps`` time steps.

    Explicit Euler on speed, the trapezoid on position, one step of ``settings.step_s`` for
    all starts at once. Once a start's position leaves the known road its values are NaN.

    Parameters
    ----------
    speed0_mps, position0_m
        Start speed [m/s] and position along the road [m], any common shape S.
    vehicle, driver
        Parameters broadcasting against S.
    road
        The road ahead.
    record_steps
        Increasing step counts at which the state is recorded (0 = the start).
    settings
        Step and model constants.
    force0_mps2
        The specific wheel force at the start [m/s²] (measured: road load + (1 + δ) a);
        the controller's held force starts there and follows the road load with
        ``driver.feedforward_time_s``. None: it starts at the road load.

    Returns
    -------
    speed_mps, position_m
        Shape (len(record_steps),) + S.
    """
    v = np.array(speed0_mps, dtype=np.float64)
    s = np.array(position0_m, dtype=np.float64)
    steps = np.asarray(record_steps, dtype=np.int64)
    out_v = np.full((steps.size, *v.shape), np.nan)
    out_s = np.full((steps.size, *v.shape), np.nan)
    ff = None if force0_mps2 is None else np.array(np.broadcast_to(force0_mps2, v.shape))
    slot = 0
    last = int(steps[-1]) if steps.size else -1
    for k in range(last + 1):
        while slot < steps.size and steps[slot] == k:
            out_v[slot], out_s[slot] = v, s
            slot += 1
        if k == last:
            break
        v, s, ff = step_state(v, s, ff, vehicle, driver, road, settings)
    return out_v, out_s


def step_state(
    speed_mps: FloatArray,
    position_m: FloatArray,
    force_mps2: FloatArray | None,
    vehicle: LumpedVehicle,
    driver: DriverModel,
    road: RoadAhead,
    settings: PredictionSettings,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """One step of :func:`integrate_speed`: (speed, position, held force) after ``step_s``.

    ``force_mps2``: the controller's held force [m/s²] (None: the road load here).
    """
    dt = settings.step_s
    cell = road.cell(position_m)
    known = cell >= 0
    c = np.maximum(cell, 0)
    v = speed_mps
    load = road_load_mps2(
        v, road.sin_a[c], road.cos_a[c], vehicle.c_air_per_m, vehicle.cr, settings.g_mps2
    )
    ff = load if force_mps2 is None else force_mps2
    a = acceleration_mps2(v, load, ff, vehicle, driver, settings)
    lag_s = np.asarray(driver.feedforward_time_s, dtype=np.float64)
    lag = np.minimum(dt / np.where(lag_s > 0, lag_s, dt), 1.0)
    v_new = np.maximum(v + a * dt, settings.min_speed_mps)
    s = np.where(known, position_m + 0.5 * (v + v_new) * dt, np.nan)
    return np.where(known, v_new, np.nan), s, ff + lag * (load - ff)


class SpeedPredictor:
    """One target's prediction stepped in time (the stateful wrapper of :func:`integrate_speed`).

    ``reset(speed, position)`` starts it; ``step()`` advances one ``settings.step_s``.
    """

    def __init__(
        self,
        vehicle: LumpedVehicle,
        driver: DriverModel,
        road: RoadAhead,
        settings: PredictionSettings | None = None,
    ) -> None:
        self.vehicle, self.driver, self.road = vehicle, driver, road
        self.settings = settings or PredictionSettings()
        self.speed_mps = float("nan")
        self.position_m = float("nan")
        self.force_mps2: FloatArray | None = None

    def reset(self, speed_mps: float, position_m: float, force_mps2: float | None = None) -> None:
        """Start from a speed [m/s] at a position along the road [m] (and a force [m/s²])."""
        self.speed_mps, self.position_m = float(speed_mps), float(position_m)
        self.force_mps2 = None if force_mps2 is None else np.array(force_mps2)

    def step(self) -> float:
        """Advance one step; returns the new speed [m/s] (NaN beyond the known road)."""
        v, s, ff = step_state(
            np.array(self.speed_mps),
            np.array(self.position_m),
            self.force_mps2,
            self.vehicle,
            self.driver,
            self.road,
            self.settings,
        )
        self.speed_mps, self.position_m, self.force_mps2 = float(v), float(s), ff
        return self.speed_mps


def crawl_speed_mps(
    grade_pct: float, vehicle: LumpedVehicle, settings: PredictionSettings
) -> float:
    """Steady full-power speed on a constant grade [m/s]: p/v = C_air v² + g(c_r cos α + sin α).

    The closed form the integrator must converge to (bisection on the monotone balance; above
    the force cap's speed). NaN when the truck cannot move up the grade at all.
    """
    sin_grade, cos_grade = sin_cos_grade(float(grade_pct))
    c, cr, p = (
        float(np.asarray(x)) for x in (vehicle.c_air_per_m, vehicle.cr, vehicle.power_per_mass_w_kg)
    )
    g = settings.g_mps2
    sin_a, cos_a = float(sin_grade), float(cos_grade)

    def surplus(v: float) -> float:
        return float(
            p / max(v, settings.force_cap_speed_mps) - c * v * v - g * (cr * cos_a + sin_a)
        )

    lo, hi = settings.force_cap_speed_mps, 100.0
    if surplus(lo) < 0:
        return float("nan")
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if surplus(mid) > 0 else (lo, mid)
    return 0.5 * (lo + hi)
