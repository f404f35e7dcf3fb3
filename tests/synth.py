"""Drives synthesised from the thesis model (3.7) itself, for testing the estimator.

The target obeys F_w − ½ρC_dA v² − m g c_r cos α − m g sin α = m a exactly, with the nominal
C_d, A, ρ, c_r (Table 4.1), so the estimator's model is true and its errors come from the
method and the noise alone. Used by the pipeline and detector tests; the independent, richer
simulator lives in ``vahead_cli.simulate``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from vahead_cli.arrays import FloatArray
from vahead_cli.frame import DriveFrame, FrameMeta

G = 9.82
RHO = 1.125
CD = 0.7
AREA = 10.0


@dataclass(frozen=True, kw_only=True)
class SynthTruck:
    mass_kg: float = 21_120.0
    #: Full-load wheel force [N], constant: the engine's torque plateau in top gear, the
    #: thesis's own model of F_w,max (5.8). P_max = F_max · 80/3.6 = 250 kW.
    max_force_n: float = 11_250.0
    cr: float = 0.007
    set_speed_mps: float = 80 / 3.6
    #: "coast": F_w = 0 on downhills; "brake": a light 2 kN retarder on downhills;
    #: "throttle": a light 1.5 kN throttle on downhills; "hold": brake or throttle to hold
    #: the set speed on downhills (a retarder's or a cruise control's speed holding).
    downhill: str = "coast"
    #: Engine drag [N] while coasting (an in-gear coast); 0 = freewheel.
    coast_drag_n: float = 0.0
    #: Rotating inertia as a share of the mass: m_eff = m (1 + inertia).
    inertia: float = 0.0
    #: Full load at constant power [W] instead of constant force (an engine in its power band
    #: with the gearbox keeping it there): F_full = min(max_force_n, P / v).
    full_load_power_w: float | None = None


def road_grade_pct(distance_m: FloatArray) -> FloatArray:
    """A hilly highway (period 4 km): climbs up to 5 %, gentle descents down to −2.2 %.

    The descents are gentle enough that a coasting 21 t truck stays below 88 km/h, so the
    clean drive has coasts without any overspeed braking.
    """
    x = np.asarray(distance_m) / 4000.0 * 2 * np.pi
    base = np.sin(x) + 0.25 * np.sin(2.3 * x + 0.4)
    return np.where(base > 0, 4.0 * base, 1.8 * base)


def simulate_target(
    truck: SynthTruck, duration_s: float = 1200.0, dt: float = 0.05
) -> dict[str, FloatArray]:
    """Integrate (3.7) for the target with a simple driver.

    Downhill (grade < −1 %): coast (or brake/throttle lightly, per ``truck.downhill``), with a
    proportional retarder above 88 km/h. Elsewhere a cruise controller holds the set speed,
    saturating at the full-load force on climbs it cannot hold (state "full").
    """
    n = int(duration_s / dt)
    v = np.empty(n)
    d = np.empty(n)
    f = np.empty(n)
    acc = np.empty(n)
    state = np.zeros(n, dtype=np.int8)  # 0 cruise, 1 coast, 2 full, 3 brake
    v_k, d_k = truck.set_speed_mps, 300.0
    half = 0.5 * RHO * CD * AREA
    for k in range(n):
        grade = float(road_grade_pct(np.array([d_k]))[0])
        alpha = np.arctan(grade / 100)
        resist = half * v_k**2 + truck.mass_kg * G * (truck.cr * np.cos(alpha) + np.sin(alpha))
        f_full = truck.max_force_n
        if truck.full_load_power_w is not None:
            f_full = min(f_full, truck.full_load_power_w / max(v_k, 1.0))
        if v_k > 88 / 3.6:
            # Downhill speed control: retarder torque proportional to the overspeed.
            fw, st = -20_000.0 * (v_k - 88 / 3.6), 3
        elif grade < -1.0 and truck.downhill == "hold":
            fw, st = resist + 20_000.0 * (truck.set_speed_mps - v_k), 3
        elif grade < -1.0:
            fw = {"coast": -truck.coast_drag_n, "brake": -2000.0, "throttle": 1500.0}[
                truck.downhill
            ]
            st = 1 if truck.downhill == "coast" else 3
        else:
            fw = float(np.clip(resist + 2000.0 * (truck.set_speed_mps - v_k), -5000, f_full))
            st = 2 if fw >= f_full else 0
        a_k = (fw - resist) / (truck.mass_kg * (1.0 + truck.inertia))
        v[k], d[k], f[k], acc[k], state[k] = v_k, d_k, fw, a_k, st
        v_k = max(v_k + a_k * dt, 1.0)
        d_k = d_k + v_k * dt
    return {
        "t_s": np.arange(n) * dt,
        "speed_mps": v,
        "distance_m": d,
        "force_n": f,
        "accel_mps2": acc,
        "state": state.astype(np.float64),
    }


def make_frame(
    truck: SynthTruck,
    *,
    duration_s: float = 1200.0,
    noise: bool = False,
    seed: int = 0,
    target_id: str = "17",
) -> tuple[DriveFrame, dict[str, FloatArray]]:
    """A DriveFrame of an own truck 60 m behind the target, on a 20 Hz clock.

    The own truck keeps the range near 60 m (it drives the target's speed profile delayed by
    60 m / v), so range, range rate and the map grade at the own position are consistent.
    With ``noise``: radar range σ 0.2 m, range rate σ 0.1 m/s; own speed σ 0.02 m/s; map grade
    σ 0.05 %.
    """
    tgt = simulate_target(truck, duration_s)
    t = tgt["t_s"]
    gap_m = 60.0
    d_ego = tgt["distance_m"] - gap_m - 5.0 * np.sin(2 * np.pi * t / 300.0)
    v_ego = np.gradient(d_ego, t)
    rng_m = tgt["distance_m"] - d_ego
    rr = tgt["speed_mps"] - v_ego
    grade_ego = road_grade_pct(d_ego)
    rng = np.random.default_rng(seed)
    if noise:
        rng_m = rng_m + rng.normal(0, 0.2, t.size)
        rr = rr + rng.normal(0, 0.1, t.size)
        v_ego = v_ego + rng.normal(0, 0.02, t.size)
        grade_ego = grade_ego + rng.normal(0, 0.05, t.size)
    data = pd.DataFrame(
        {
            "ego_speed_mps": v_ego,
            "road_grade_pct": grade_ego,
            "target_id": np.full(t.size, target_id, dtype=object),
            "target_range_m": rng_m,
            "target_range_rate_mps": rr,
            "target_class": np.full(t.size, "truck", dtype=object),
        },
        index=pd.Index(t, name="t_s"),
    )
    return DriveFrame(data=data, meta=FrameMeta(source=("synthetic",), format="synthetic")), tgt
