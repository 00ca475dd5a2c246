"""Reference solutions of the paper's Eq. 2 for tests that must not depend on cp_sim.

The contact-point displacement u_cp(t) is prescribed as a sum of sines, so its
acceleration is known exactly; the quarter car (or the sprung mass) is
integrated with scipy.signal.lsim (exact for a linearly interpolated input).
"""
import numpy as np
from scipy import signal

from cp_estimator.crossing.cp_response import QuarterCar


def sines(t, freqs_hz, acc_amp_mps2, seed=0):
    """u(t) = Σ a_i/ω_i² sin(ω_i t + φ_i) and its exact second derivative."""
    rng = np.random.default_rng(seed)
    freqs_hz = np.asarray(freqs_hz, float)
    w = 2 * np.pi * freqs_hz
    amp = np.broadcast_to(np.asarray(acc_amp_mps2, float), w.shape) / w**2
    ph = rng.uniform(0, 2 * np.pi, w.size)
    arg = np.outer(t, w) + ph
    return (np.sin(arg) * amp).sum(1), (-np.sin(arg) * amp * w**2).sum(1)


def detrend(x):
    """Least-squares line removed (the pipeline removes one from every input)."""
    return signal.detrend(np.asarray(x, float), type="linear")


def quarter_car_response(t, u_cp, vehicle=QuarterCar(), x0=None):
    """Body and axle accelerations (m/s², no gravity) of Eq. 2 driven by u_cp.

    x0 = [yV, yW, ẏV, ẏW] at t[0]; None starts at rest. Eq. 5 is an identity of
    the ODE, so it must hold for any x0 (free vibration included).
    """
    mv, mw = vehicle.body_mass_kg, vehicle.axle_mass_kg
    kv, cv = vehicle.suspension_stiffness_n_per_m, vehicle.suspension_damping_n_s_per_m
    kt = vehicle.tyre_stiffness_n_per_m
    m = np.diag([mv, mw])
    c = np.array([[cv, -cv], [-cv, cv]])
    k = np.array([[kv, -kv], [-kv, kv + kt]])
    mi = np.linalg.inv(m)
    b_force = np.array([[0.0], [kt]])
    a = np.block([[np.zeros((2, 2)), np.eye(2)], [-mi @ k, -mi @ c]])
    b = np.vstack([np.zeros((2, 1)), mi @ b_force])
    # outputs: accelerations = rows 3-4 of the state derivative
    cc = a[2:, :]
    dd = b[2:, :]
    _, y, _ = signal.lsim((a, b, cc, dd), u_cp, t, X0=x0)
    return y[:, 0], y[:, 1]


def quarter_car_steady_x0(freqs_hz, acc_amp_mps2, seed, vehicle=QuarterCar()):
    """State at t = 0 of the steady-state response to ``sines(...)`` (same seed),
    so a record does not begin with a start-from-rest jump."""
    rng = np.random.default_rng(seed)
    freqs_hz = np.asarray(freqs_hz, float)
    w = 2 * np.pi * freqs_hz
    amp = np.broadcast_to(np.asarray(acc_amp_mps2, float), w.shape) / w**2
    ph = rng.uniform(0, 2 * np.pi, w.size)
    mv, mw = vehicle.body_mass_kg, vehicle.axle_mass_kg
    kv, cv = vehicle.suspension_stiffness_n_per_m, vehicle.suspension_damping_n_s_per_m
    kt = vehicle.tyre_stiffness_n_per_m
    x0 = np.zeros(4)
    for wi, ai, pi in zip(w, amp, ph):
        z = np.array([[kv - wi**2 * mv + 1j * wi * cv, -kv - 1j * wi * cv],
                      [-kv - 1j * wi * cv, kv + kt - wi**2 * mw + 1j * wi * cv]])
        y = np.linalg.solve(z, np.array([0.0, kt]))  # complex amplitude per unit u
        # u = ai sin(wi t + pi) = Im(ai e^{i(wi t + pi)})
        ph_c = ai * np.exp(1j * pi)
        x0[:2] += np.imag(y * ph_c)
        x0[2:] += np.imag(1j * wi * y * ph_c)
    return x0


def sprung_mass_response(t, u_cp, mass_kg=1100.0, stiffness_n_per_m=3.5e6):
    """Acceleration of one mass on a spring driven by u_cp (Yang's trailer, Eq. 6)."""
    w2 = stiffness_n_per_m / mass_kg
    sys = ([[0.0, 1.0], [-w2, 0.0]], [[0.0], [w2]], [[-w2, 0.0]], [[w2]])
    _, y, _ = signal.lsim(sys, u_cp, t)
    return y


def measured_crossing(t, f_bridge_hz=5.659, noise_ratio=0.02, seed=0):
    """(body, axle) as measured over a crossing at times t: Eq. 2 driven by a CP of a
    ``f_bridge_hz`` 'bridge' plus 30 weak lines at 1.2-18 Hz, the vehicle starting off
    equilibrium, with +g and noise of ``noise_ratio`` x each signal's std (the pipeline
    bench's crossing, and tests that need the pipeline's own signals)."""
    ub, _ = sines(t, [f_bridge_hz], 0.05, seed=1)
    ur, _ = sines(t, np.linspace(1.2, 18, 30), 0.004, seed=2)
    body, axle = quarter_car_response(t, ub + ur, x0=np.array([2e-3, 1e-4, 0.0, 0.0]))
    rng = np.random.default_rng(seed)
    body = body + 9.81 + noise_ratio * body.std() * rng.standard_normal(t.size)
    axle = axle + 9.81 + noise_ratio * axle.std() * rng.standard_normal(t.size)
    return body, axle
