"""Self-calibration on the simulator's own truth (docs/self_calibration.md; no ROS).

A HalfCar drives a long class-A approach (the bridge far ahead); the stretch where both axles
are on the road and the start-from-rest transient has died out (``skip_s``: e^{-ζω t} of the
body bounce ≈ e^{-18}) goes through ``crossing.calibration``. The truth is the model's own:
θ = (Mw/kT, Mb/kT) from ``HalfCar.body_mass_matrix()``, and the CP the solver's contact point
``cp_acc_mps2`` band-limited by the same filter as the estimate. The CP check runs over the
whole record, bridge included (Eq. 5 holds anywhere), edges trimmed.

    python -m cp_sim.study.self_calibration      # the table of the doc (~1 min, 1 process)
"""
from __future__ import annotations

import dataclasses

import numpy as np

from cp_estimator.crossing import calibration as cal
from cp_estimator.signal.derivatives import DerivativeConfig, band_limited_derivatives, low_pass
from cp_sim.model.road import RoadParams
from cp_sim.model.vbi import Crossing, Scenario, simulate
from cp_sim.model.vehicle import HalfCar

#: the study's vehicle: the default half car with a coupled body (dynamic index 0.8)
BASE = HalfCar(dynamic_index=0.8)


def true_coefficients(v: HalfCar) -> np.ndarray:
    return cal.coefficients_from_parameters((v.axle_mass_kg,) * 2, v.tyre_stiffnesses_n_per_m,
                                            v.body_mass_matrix())


def with_payload(v: HalfCar, factor: float) -> HalfCar:
    """Body mass × factor; J follows (same dynamic index, or explicit J × factor)."""
    j = None if v.pitch_inertia_kg_m2 is None else v.pitch_inertia_kg_m2 * factor
    return dataclasses.replace(v, body_mass_kg=v.body_mass_kg * factor, pitch_inertia_kg_m2=j)


def drive(vehicle: HalfCar, speed_mps: float, road_m: float, noise: float = 0.0, seed: int = 0,
          skip_s: float = 10.0, road_seed: int = 0) -> Crossing:
    """A crossing whose front axle first drives skip + road_m (+ wheelbase) of approach."""
    approach = speed_mps * skip_s + road_m + vehicle.wheelbase_m + 1.0
    sc = Scenario(speed_mps=speed_mps, vehicle=vehicle, approach_m=approach, noise_ratio=noise,
                  noise_seed=seed, road=RoadParams(seed=road_seed))
    return simulate(sc)


def road_mask(c: Crossing, skip_s: float = 10.0) -> np.ndarray:
    """Both axles on the approach road (rear contact ≥ 1 m before the bridge), after skip_s."""
    return (c.rear_x_m < -1.0) & (c.t_s > c.t_s[0] + skip_s)


def measured(c: Crossing, m=slice(None)):
    return (c.axle_acc_meas_mps2[m], c.body_acc_meas_mps2[m], c.rear_axle_acc_meas_mps2[m],
            c.rear_body_acc_meas_mps2[m])


def stretch(c: Crossing, skip_s: float = 10.0, tau_from: str = "speed",
            config: cal.CalibrationConfig = cal.CalibrationConfig()) -> cal.Stretch:
    m = road_mask(c, skip_s)
    kw = dict(speed_mps=c.speed_mps) if tau_from == "speed" else {}
    return cal.stretch_statistics(c.t_s[m], *measured(c, m), c.fs_hz, wheelbase_m=c.wheelbase_m,
                                  config=config, **kw)


def cp_errors(c: Crossing, theta, edge_s: float = 1.0,
              deriv: DerivativeConfig = DerivativeConfig()) -> tuple:
    """Relative RMS of (CP with θ − true CP) per axle, both band-limited by ``deriv``."""
    sig = [band_limited_derivatives(a, c.fs_hz, deriv) for a in measured(c)]
    wF, yF, wR, yR = sig
    k = (c.t_s > c.t_s[0] + edge_s) & (c.t_s < c.t_s[-1] - edge_s)
    out = []
    for j, (w, true) in enumerate(((wF, c.cp_acc_mps2), (wR, c.rear_cp_acc_mps2))):
        est = cal.calibrated_cp(theta, j, w[0], w[2], yF[2], yR[2])
        ref = low_pass(true - np.mean(true), c.fs_hz, deriv)
        e = (est - ref)[k]
        e = e - e.mean()   # the estimate is offset-free (detrended), the truth's mean is not
        out.append(float(np.sqrt(np.mean(e * e)) / np.std(ref[k])))
    return tuple(out)


def nominal(v: HalfCar) -> HalfCar:
    """What the operator assumes: +50 % body mass (J with it), −14 % tyre stiffness."""
    return dataclasses.replace(with_payload(v, 1.5), tyre_stiffness_n_per_m=v.tyre_stiffness_n_per_m * 0.86)


def row(vehicle, speed, road_m, noise, seed=0, tau_from="speed"):
    c = drive(vehicle, speed, road_m, noise, seed)
    res = cal.combine([stretch(c, tau_from=tau_from)])
    th = true_coefficients(vehicle)
    return c, res, th


def main() -> None:
    print("| case | v m/s | road m | noise | coefficient | true | recovered ± σ | z |")
    print("|---|---|---|---|---|---|---|---|")
    cases = [("base", BASE, 10.0, 200.0, 0.0), ("base", BASE, 10.0, 200.0, 0.02),
             ("base", BASE, 10.0, 400.0, 0.02), ("base", BASE, 5.0, 200.0, 0.02),
             ("base", BASE, 2.0, 100.0, 0.0), ("base", BASE, 2.0, 100.0, 0.02),
             ("payload -50 %", with_payload(BASE, 0.5), 10.0, 400.0, 0.02),
             ("payload +50 %", with_payload(BASE, 1.5), 10.0, 400.0, 0.02),
             ("CG 1.6 m, J 0.7Mab", HalfCar(dynamic_index=0.7, front_axle_to_cg_m=1.6), 10.0, 400.0, 0.02),
             ("dynamic index 1", HalfCar(), 10.0, 400.0, 0.02)]
    summary = []
    for name, v, speed, road_m, noise in cases:
        c, res, th = row(v, speed, road_m, noise)
        for k in (0, 1, 2, 5):
            z = (res.coefficients[k] - th[k]) / res.sigma[k]
            print(f"| {name} | {speed:g} | {road_m:g} | {100 * noise:g} % | {cal.COEFFICIENTS[k]} | {th[k]:.4e} | "
                  f"{res.coefficients[k]:.4e} ± {res.sigma[k]:.1e} | {z:+.1f} |")
        e_cal = cp_errors(c, res.coefficients)
        # the operator's nominal is the same whatever the payload
        e_nom = cp_errors(c, true_coefficients(nominal(BASE if name.startswith("payload") else v)))
        e_true = cp_errors(c, th)
        summary.append((name, speed, road_m, noise, res, e_cal, e_nom, e_true))
    print("\n| case | v | road m | noise | identified | weakest sens. | CP rel RMS F/R: calibrated | nominal | true θ |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name, speed, road_m, noise, res, e_cal, e_nom, e_true in summary:
        print(f"| {name} | {speed:g} | {road_m:g} | {100 * noise:g} % | {res.identified} {res.reason[:60]} | "
              f"{res.sensitivities[0]:.3g} | {e_cal[0]:.3f}/{e_cal[1]:.3f} | {e_nom[0]:.3f}/{e_nom[1]:.3f} | "
              f"{e_true[0]:.3f}/{e_true[1]:.3f} |")


def road_needed(speeds=(5.0, 10.0, 20.0), roads=(50.0, 100.0, 200.0, 400.0), noise=0.02) -> None:
    """σ(α)/α and σ(β_FF)/β_FF with 2 % noise against road length and speed (one seed)."""
    print("\n| v m/s | road m | road s | σ(α_F)/α_F | σ(β_FF)/β_FF | weakest sens. | identified |")
    print("|---|---|---|---|---|---|---|")
    for v in speeds:
        for r in roads:
            c = drive(BASE, v, r, noise)
            res = cal.combine([stretch(c)])
            th = true_coefficients(BASE)
            print(f"| {v:g} | {r:g} | {r / v:.0f} | {res.sigma[0] / th[0]:.3f} | {res.sigma[1] / th[1]:.4f} | "
                  f"{res.sensitivities[0]:.3g} | {res.identified} |")


def tau_sensitivity(speeds=(2.0, 10.0), rel=(1e-4, 1e-3)) -> None:
    """What a τ off by rel·τ does to α (noise-free, 200 m at 10 m/s, 100 m at 2 m/s): held
    (fit_tau False: the speed must be that good) and with the τ correction fitted."""
    print("\n| v m/s | δτ/τ | δτ ms | α/α_true, τ held | α/α_true, τ fitted | fitted τ − true, ms (σ) |")
    print("|---|---|---|---|---|---|")
    th = true_coefficients(BASE)
    held = cal.CalibrationConfig(fit_tau=False)
    for v in speeds:
        c = drive(BASE, v, 200.0 if v > 5 else 100.0)
        m = road_mask(c)
        for e in rel:
            tau = c.wheelbase_m / v * (1 + e)
            args = (c.t_s[m], *measured(c, m), c.fs_hz)
            r0 = cal.combine([cal.stretch_statistics(*args, tau_s=tau, config=held)], held)
            st = cal.stretch_statistics(*args, tau_s=tau)
            r1 = cal.combine([st])
            print(f"| {v:g} | {e:g} | {1e3 * tau * e / (1 + e):.3f} | {r0.coefficients[0] / th[0]:.3f} | "
                  f"{r1.coefficients[0] / th[0]:.3f} | {1e3 * (st.tau_s - c.wheelbase_m / v):+.4f} "
                  f"({1e3 * r1.tau_sigma_s[0]:.4f}) |")


def coverage(cases=((10.0, 200.0, "speed"), (10.0, 200.0, "xcorr"), (5.0, 200.0, "speed"),
                    (20.0, 400.0, "speed")), n_seeds: int = 12, noise: float = 0.02) -> None:
    """Is σ honest? z = (est − true)/σ over independent roads and noise draws."""
    print("\n| v m/s | road m | τ | seeds | RMS z α_F / β_FF / β_FR / β_RR | share |z| < 2 (all six) |")
    print("|---|---|---|---|---|---|")
    th = true_coefficients(BASE)
    for v, r, tau_from in cases:
        z = []
        for k in range(n_seeds):
            c = drive(BASE, v, r, noise, seed=100 + k, road_seed=k)
            res = cal.combine([stretch(c, tau_from=tau_from)])
            z.append((res.coefficients - th) / res.sigma)
        z = np.array(z)
        rms = np.sqrt(np.mean(z * z, axis=0))
        print(f"| {v:g} | {r:g} | {tau_from} | {n_seeds} | {rms[0]:.2f} / {rms[1]:.2f} / {rms[2]:.2f} / {rms[5]:.2f} | "
              f"{np.mean(np.abs(z) < 2):.2f} |")


def crossings_needed(speed_mps: float = 10.0, n_crossings: int = 8, margin_s: float = 5.0,
                     noise: float = 0.02, payload: float = 1.0) -> None:
    """Only what the segmenter keeps: the last ``margin_s`` before each crossing's entry
    (different roads), accumulated by one DriveCalibration."""
    v = with_payload(BASE, payload)
    th = true_coefficients(v)
    drive_cal = cal.DriveCalibration()
    print(f"\n| crossings ({speed_mps:g} m/s, payload ×{payload:g}) | road s | σ(α_F)/α_F | σ(β_FF)/β_FF | "
          "max |z| | enough_road |")
    print("|---|---|---|---|---|---|")
    for k in range(n_crossings):
        c = drive(v, speed_mps, margin_s * speed_mps, noise, seed=200 + k, road_seed=50 + k)
        t_entry = c.t_s[np.argmax(c.x_m >= 0.0)]
        m = (c.t_s >= t_entry - margin_s) & (c.t_s < t_entry)
        drive_cal.add(cal.stretch_statistics(c.t_s[m], *measured(c, m), c.fs_hz, wheelbase_m=c.wheelbase_m,
                                             speed_mps=speed_mps))
        res = drive_cal.coefficients()
        z = np.max(np.abs((res.coefficients - th) / res.sigma))
        print(f"| {k + 1} | {drive_cal.road_s:.1f} | {res.sigma[0] / th[0]:.3f} | {res.sigma[1] / th[1]:.4f} | "
              f"{z:.1f} | {drive_cal.enough_road} |")


if __name__ == "__main__":
    main()
    road_needed()
    tau_sensitivity()
    coverage()
    crossings_needed()
