"""Driver and gearbox-control settings of a simulated truck.

The same driver drives the target and the own truck: cruise control at a set speed with a
PI throttle, ACC at a time gap behind whatever is ahead, eco-roll coasting when no fuel is
needed, downhill speed control with the auxiliary brake, and an automated gearbox. The
control law itself lives in :mod:`vahead_cli.simulate.truck`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class DriverParams:
    """Cruise/ACC, coasting, downhill and gear-shift settings (SI units).

    Parameters
    ----------
    set_speed_mps
        Cruise set speed [m/s].
    time_gap_s
        ACC time gap to the vehicle ahead [s].
    """

    #: Cruise set speed [m/s] (82 km/h: Swedish trucks run at the 80 km/h limit + a margin).
    set_speed_mps: float = 82.0 / 3.6
    #: ACC time gap [s] (truck ACCs offer 1–3 s; 2.5 s keeps 55–65 m at 80 km/h).
    time_gap_s: float = 2.5
    #: ACC gap at standstill [m].
    standstill_gap_m: float = 5.0
    #: ACC: reference speed = lead speed + gain·(gap − desired gap) [1/s].
    gap_gain_per_s: float = 0.12
    #: PI throttle: fraction of full load per m/s of speed error [s/m].
    kp_per_mps: float = 0.4
    #: PI throttle: fraction per metre of integrated speed error [1/m].
    ki_per_m: float = 0.04
    #: Coast (eco-roll) after the PI has asked for no fuel this long [s].
    coast_entry_delay_s: float = 1.0
    #: Leave coasting when the speed is this far below the reference [m/s] (~2 km/h).
    coast_exit_error_mps: float = 0.6
    #: Downhill speed control: auxiliary brake above set speed + this [m/s] (5 km/h).
    dsc_offset_mps: float = 5.0 / 3.6
    #: Downhill speed control: deceleration demand per m/s of overspeed [1/s].
    dsc_gain_per_s: float = 0.5
    #: Downhill speed control: deceleration demand per metre of integrated overspeed [1/s²];
    #: 0 = proportional only (≈ 1 km/h above its set speed on a 3 % descent). A PI as in
    #: truck cruise controls with a brake set speed holds it (0.05: settles in ~30 s).
    dsc_ki_per_s2: float = 0.0
    #: ACC brakes when faster than its reference by more than this [m/s].
    acc_brake_margin_mps: float = 1.0
    #: ACC: deceleration demand per m/s beyond the margin [1/s].
    acc_brake_gain_per_s: float = 0.6
    #: Upshift above this engine speed at part load [rpm] (economy shifting).
    upshift_part_rpm: float = 1400.0
    #: Downshift below this engine speed at part load [rpm].
    downshift_part_rpm: float = 950.0
    #: Upshift above this engine speed at full load [rpm] (near rated speed).
    upshift_full_rpm: float = 1850.0
    #: At full load, downshift below this engine speed [rpm] into the power band.
    downshift_full_rpm: float = 1250.0
    #: No new shift for this long after one [s] (prevents hunting).
    shift_hold_s: float = 3.0

    def problems(self) -> list[str]:
        """Invalid values, as ``"key = value (expected ...)"`` lines."""
        out: list[str] = []
        if not (math.isfinite(self.set_speed_mps) and 5.0 <= self.set_speed_mps <= 40.0):
            out.append(f"set_speed_mps = {self.set_speed_mps!r} (expected 5 to 40 m/s)")
        for name in (
            "time_gap_s",
            "gap_gain_per_s",
            "kp_per_mps",
            "dsc_gain_per_s",
            "acc_brake_gain_per_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                out.append(f"{name} = {value!r} (expected a number > 0)")
        for name in (
            "standstill_gap_m",
            "ki_per_m",
            "coast_entry_delay_s",
            "coast_exit_error_mps",
            "dsc_offset_mps",
            "dsc_ki_per_s2",
            "acc_brake_margin_mps",
            "shift_hold_s",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                out.append(f"{name} = {value!r} (expected a number >= 0)")
        if not self.downshift_part_rpm < self.upshift_part_rpm:
            out.append("downshift_part_rpm < upshift_part_rpm expected")
        if not self.downshift_full_rpm < self.upshift_full_rpm:
            out.append("downshift_full_rpm < upshift_full_rpm expected")
        return out
