"""Input derivatives of orders 2 and 3: inputs polynomial over the step (the "polynomial step" of each block).

models/: the column's and the ECU's polynomial steps are exact (against scipy's DOP853 of the same cubic inputs),
the tire's midpoint step has a local error O(h^3); the output derivatives at the end of a step are the time
derivatives of the exact trajectory. The coupled step map of column + ECU with every coupling signal the cubic
Hermite interpolant of its source's values and derivatives at both ends of the step (iterated until the ends
agree) has the exact system's spectral radius. Native FMI 2: each FMU driven through fmpy's raw calls matches
models/; bad orders, clearing and noise are checked.
"""
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm

sys.path.insert(0, str(Path(__file__).parent / "native"))
import native_support as ns  # noqa: E402
from models import column, control, ecu, tire  # noqa: E402
from models.polynomial import taylor_at  # noqa: E402

END_OF_STEP = ecu.SAMPLING.index("end_of_step") + 1   # the ECU's sampling item these tests drive it in

P = column.ColumnParams()
COL_IN = ("tau_driver", "tau_load", "tau_motor")
COL_STATE = ("theta_sw", "theta_s", "omega_sw", "omega_s")
TIRE_IN = ("delta", "delta_dot", "v")
TIRE_OUT = ("tau_load", "M_sa", "M_st", "beta")
ECU_IN = ("omega_sw_meas", "omega_s_meas", "torsion_meas", "tau_torsion_meas", "tau_driver_known", "tau_load_known")
ECU_OUT = ("tau_motor", "omega_sw_hat", "omega_s_hat", "torsion_hat", "tau_driver_hat", "tau_load_hat")


def cubic(rng, n, scale, h):
    """Random derivatives of orders 1..3 whose terms over a step h are of the size `scale`."""
    return [rng.uniform(-1, 1, n) * scale / h ** k for k in (1, 2, 3)]


def exact(rhs, y0, h):
    return solve_ivp(rhs, (0.0, h), y0, method="DOP853", rtol=1e-12, atol=1e-14 * np.max(np.abs(y0))).y[:, -1]


def rel(a, b):
    return np.max(np.abs(np.asarray(a) - b)) / np.max(np.abs(b))


# ---- models/ ------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("order", [2, 3])
def test_column_polynomial_step_is_exact(order):
    rng = np.random.default_rng(order)
    stepper = column.ColumnStepper(P)
    for h in (0.001, 0.01):
        s0 = np.array([0.02, 0.01, -0.3, 0.2])
        w = np.array([0.8, -1.5, 0.05])
        d = cubic(rng, 3, 0.5, h)[:order]
        s1 = stepper.step(s0, *w, h, derivatives=d)

        def rhs(t, s):
            return column.rhs(P, s, *taylor_at(w, d, t)[0])
        want = exact(rhs, s0, h)
        assert rel(s1, want) <= 1e-9
        assert rel(stepper.step(s0, *w, h, slopes=d[0]), want) > 1e-6   # the higher orders made a difference


def ecu_rhs(stepper, mode, z0, w0, d):
    """The continuous observers with the command law at every instant, inputs polynomial (POLY_INPUTS order)."""
    def rhs(t, X):
        w = taylor_at(w0, d, t)[0]
        z = z0.copy()
        z[:ecu.N_OBSERVER] = X
        stepper.part(z, "x_meas")[:] = w[4:7]
        u = stepper.command(mode, z, (w[0], w[1]))
        out = np.zeros(ecu.N_OBSERVER)
        for name, key in ecu.OBSERVER_STATE.items():
            first, n = ecu.LAYOUT[key]
            out[first:first + n] = stepper.derivatives(name, z, w[2:4], (w[0], w[1]), u)
        return out
    return rhs


def ecu_start(stepper, mode, rng):
    z = stepper.initial(mode, np.array([0.1, 0.5]), np.array([0.2, 0.1, 0.005]), (0.3, 0.2))
    z[:ecu.N_OBSERVER] += rng.normal(size=ecu.N_OBSERVER) * 0.05
    return z


def split(w):
    """POLY_INPUTS order -> (sensors, measured, known torques) as EcuStepper.step takes them."""
    return w[2:4], w[4:7], w[0:2]


def ecu_case(mode, seed, h=0.002):
    """(mode, stepper, z0, w0, d): a perturbed start and cubic inputs (POLY_INPUTS order) for one ECU step."""
    rng = np.random.default_rng(seed)
    m = ecu.mode_by_name(mode)
    stepper = ecu.EcuStepper(P, control.design_ecu(P))
    z0 = ecu_start(stepper, m, rng)
    return m, stepper, z0, np.array([0.3, -0.2, 0.12, 0.4, 0.25, 0.12, 0.004]), cubic(rng, 7, 0.05, h)


def ecu_poly_step(stepper, m, z0, w0, d, t):
    return stepper.step(m, z0, *split(w0)[:2], tuple(split(w0)[2]), t, derivatives=[split(dk) for dk in d])


@pytest.mark.parametrize("mode", ecu.MODE_NAMES)
def test_ecu_polynomial_step_is_the_continuous_controller(mode):
    h = 0.002
    m, stepper, z0, w0, d = ecu_case(mode, 7, h)
    z1 = ecu_poly_step(stepper, m, z0, w0, d, h)
    want = exact(ecu_rhs(stepper, m, z0, w0, d), z0[:ecu.N_OBSERVER], h)
    assert rel(z1[:ecu.N_OBSERVER], want) <= 1e-9
    # sampled at the end: the sensors, the measured state, the command of the end state
    w1, r1 = taylor_at(w0, d, h)
    assert np.array_equal(stepper.part(z1, "y_prev"), w1[2:4]) and np.array_equal(stepper.part(z1, "x_meas"), w1[4:7])
    assert np.array_equal(stepper.part(z1, "x_meas_rate"), r1[4:7])
    assert stepper.part(z1, "u")[0] == stepper.command(m, z1, tuple(w1[0:2]))


def test_ecu_noise_needs_held_or_order_1_inputs():
    m = ecu.mode_by_name("extended_observer")
    stepper = ecu.EcuStepper(P, control.design_ecu(P), noise_rms=(0.0, 0.01))
    z = stepper.initial(m, np.zeros(2), np.zeros(3), (0.0, 0.0))
    zero = (np.zeros(2), np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="noise_tau_torsion = 0.01: .*held or order-1 inputs"):
        stepper.step(m, z, np.zeros(2), np.zeros(3), (0.0, 0.0), 0.001, derivatives=[zero, zero])
    stepper.step(m, z, np.zeros(2), np.zeros(3), (0.0, 0.0), 0.001, derivatives=[zero])   # order 1 runs


def test_tire_polynomial_step_local_error_is_third_order():
    model = tire.TireModel(tire.TireParams())
    z0 = np.array([1e-4, 5e-5, 1e-3])
    u0 = np.array([0.02, 0.3, 2.0])
    d = [np.array([0.3, -40.0, 5.0]), np.array([-60.0, 4e3, 50.0]), np.array([2e3, -3e5, 1e3])]
    steps = (1e-3, 5e-4, 2.5e-4)
    errors = []
    for h in steps:
        def rhs(t, z):
            return model.derivatives(z, *taylor_at(u0, d, t)[0])
        want = solve_ivp(rhs, (0.0, h), z0, method="DOP853", rtol=1e-13, atol=1e-18).y[:, -1]
        errors.append(np.max(np.abs(model.step(z0, *u0, h, derivatives=d) - want) / np.abs(want)))
    slopes = np.log2(np.array(errors[:-1]) / errors[1:])
    assert np.all(slopes >= 2.8), (errors, slopes)


def central(f, t, dt):
    """Fourth-order central difference of f at t."""
    a, b, c, d = (np.asarray(f(t + k * dt)) for k in (-2, -1, 1, 2))
    return (a - 8 * b + 8 * c - d) / (12 * dt)


def test_column_output_derivatives_at_the_end_are_the_trajectory_s():
    rng = np.random.default_rng(3)
    h = 0.004
    stepper = column.ColumnStepper(P)
    s0, w = np.array([0.02, 0.01, -0.3, 0.2]), np.array([0.8, -1.5, 0.05])
    d = cubic(rng, 3, 0.5, h)
    names = list(column.outputs(P, s0, 0.0))

    def outputs_at(t):   # the exact step to t (same polynomial), outputs with the inputs at t
        s = column.ColumnStepper(P).step(s0, *w, t, derivatives=d)
        return [column.outputs(P, s, taylor_at(w, d, t)[0][0])[n] for n in names]
    s1 = stepper.step(s0, *w, h, derivatives=d)
    w1, r1 = taylor_at(w, d, h)
    got = column.output_derivatives(P, s1, *w1, tau_v_rate=r1[0])
    fd = central(outputs_at, h, 1e-5)
    assert rel([got[n] for n in names], fd) <= 1e-10   # measured 8e-13


@pytest.mark.parametrize("mode", ["state_feedback", "observer_known_inputs", "assist_preserving"])
def test_ecu_output_derivatives_at_the_end_are_the_trajectory_s(mode):
    h = 0.002
    m, stepper, z0, w0, d = ecu_case(mode, 5, h)

    def outputs_at(t):
        out = stepper.outputs(m, ecu_poly_step(stepper, m, z0, w0, d, t), tuple(taylor_at(w0, d, t)[0][0:2]))
        return [out[n] for n in ECU_OUT]
    got = stepper.output_rates(m, ecu_poly_step(stepper, m, z0, w0, d, h), tuple(taylor_at(w0, d, h)[0][0:2]))
    fd = central(outputs_at, h, 2e-6)
    assert rel([got[n] for n in ECU_OUT], fd) <= 1e-9   # measured 8e-13 to 4e-11


# ---- the coupled step map ------------------------------------------------------------------------------------

def hermite(v0, d0, v1, d1, h, degree=3):
    """Derivatives of orders 1..3 at the start of the interpolant over h: degree 3 the cubic through (v0, d0) and
    (v1, d1), degree 2 the quadratic through (v0, d0) and v1, degree 1 the line through v0 and v1."""
    a, b = v1 - v0 - h * d0, d1 - d0
    if degree == 1:
        return [(v1 - v0) / h, 0.0 * a, 0.0 * a]
    if degree == 2:
        return [d0, 2 * a / h ** 2, 0.0 * a]
    return [d0, 6 * a / h ** 2 - 2 * b / h, -12 * a / h ** 3 + 6 * b / h ** 2]


SENSED = ("omega_s", "tau_torsion", "omega_sw", "omega_s", "torsion")   # what the ECU reads: sensors, measured


def coupled(mode_name, design):
    mode = ecu.mode_by_name(mode_name)
    return mode, ecu.EcuStepper(P, design), column.ColumnStepper(P)


def hermite_step_map_radius(mode_name, design, h, degree=3):
    """Spectral radius of one macro step of column + ECU (tau_load, tau_driver = 0) with every coupling the cubic
    Hermite interpolant of its source at both ends (or the interpolant of ``hermite``'s degree), the step
    iterated to its fixed point (the map is linear: one solve); eigenvalues 1 (angle integrator, sample counter)
    left out. The ECU's command runs continuously (its polynomial step) whatever the degree."""
    mode, stepper, col = coupled(mode_name, design)
    none = (0.0, 0.0)

    def macro_step(state):
        s, z = state[:4], state[4:]
        u0, ud0 = z[ecu.LAYOUT["u"][0]], stepper.output_rates(mode, z, none)["tau_motor"]
        y0 = np.array([column.outputs(P, s, 0.0)[n] for n in SENSED])
        yd0 = np.array([column.output_derivatives(P, s, 0.0, 0.0, u0)[n] for n in SENSED])

        def run(end):
            u1, ud1 = end
            du = hermite(u0, ud0, u1, ud1, h, degree)
            s1 = col.step(s, 0.0, 0.0, u0, h, derivatives=[np.array([0.0, 0.0, dk]) for dk in du])
            y1 = np.array([column.outputs(P, s1, 0.0)[n] for n in SENSED])
            yd1 = np.array([column.output_derivatives(P, s1, 0.0, 0.0, u1)[n] for n in SENSED])
            dy = hermite(y0, yd0, y1, yd1, h, degree)
            z1 = stepper.step(mode, z, y0[:2], y0[2:], none, h, derivatives=[(dk[:2], dk[2:], none) for dk in dy])
            return np.concatenate([s1, z1]), np.array([z1[ecu.LAYOUT["u"][0]],
                                                       stepper.output_rates(mode, z1, none)["tau_motor"]])
        g0 = run(np.zeros(2))[1]
        J = np.column_stack([run(e)[1] - g0 for e in np.eye(2)])
        return run(np.linalg.solve(np.eye(2) - J, g0))[0]
    n = 4 + ecu.N_INTERNAL
    base = macro_step(np.zeros(n))
    M = np.column_stack([macro_step(e) - base for e in np.eye(n)])
    return radius(M)


def radius(M):
    ev = np.linalg.eigvals(M)
    return float(np.max(np.abs(ev[np.abs(ev - 1.0) > 1e-9])))


def exact_radius(mode_name, design, h):
    """The same for the exact continuous loop: column and observers with u = -K x_hat at every instant."""
    mode, stepper, _ = coupled(mode_name, design)
    Ac, Bc = column.absolute_matrices(P)
    A, B = stepper.closed_loop(mode)
    sensed = np.array([[column.outputs(P, e, 0.0)[n] for n in SENSED] for e in np.eye(4)]).T   # 5 x 4
    cx = -stepper.K @ np.eye(ecu.N_OBSERVER)[ecu.ESTIMATE_OFFSET[mode.estimate]:][:3]
    full = np.block([[Ac, np.outer(Bc[:, 2], cx)], [B[:, 2:] @ sensed, A]])
    return radius(expm(full * h)), float(np.max(np.linalg.eigvals(full).real[np.abs(np.linalg.eigvals(full)) > 1e-6]))


LOOPS = {"observer_known_inputs": control.design_ecu(P, 3.0, 12.0, 1.0, (-300.0, -330.0, -360.0)),
         "extended_observer": control.design_ecu(P, 3.0, 12.0, 1.0,
                                                 extended_poles=(-200.0, -220.0, -240.0, -260.0, -280.0))}


@pytest.mark.parametrize("mode", sorted(LOOPS))
def test_cubic_hermite_coupling_has_the_exact_spectral_radius(mode):
    for h in (0.001, 0.002, 0.004):
        want, slowest = exact_radius(mode, LOOPS[mode], h)
        assert want == pytest.approx(np.exp(slowest * h), abs=1e-10)
        assert hermite_step_map_radius(mode, LOOPS[mode], h) == pytest.approx(want, abs=1e-4)


@pytest.mark.parametrize("degree", [1, 2])
def test_lower_degree_interpolation_is_unstable_at_2ms(degree):
    """The continuous command alone is not enough: a line or a quadratic between the ends leaves the loop
    unstable at 2 ms."""
    assert hermite_step_map_radius("observer_known_inputs", LOOPS["observer_known_inputs"], 0.002, degree) > 1.0


def test_the_order_1_ramp_diverges_at_2ms():
    from test_cosim_input_derivatives import step_map_radius
    assert step_map_radius(0.002, ramp=True) > 3.0


# ---- native FMI 2 -------------------------------------------------------------------------------------------

N_STEPS = 200


def drive(t, base, amplitude, rng, h):
    """Values moving along a few sines and derivatives of orders 1..3 at random (order cycles 1, 2, 3)."""
    n = len(base)
    values = base + amplitude * np.sin(3.0 * t + np.arange(n))
    return values, cubic(rng, n, 0.1 * amplitude, h)


def polynomial_step(f, names, i, h, base, amplitude, rng):
    """Step i of the FMU f: its inputs `names` from drive(), with derivatives of orders 1 .. 1 + i % 3;
    returns the values and derivatives set."""
    values, d = drive(i * h, base, amplitude, rng, h)
    d = d[:1 + i % 3]
    f.set(**dict(zip(names, values)))
    f.set_input_derivatives(names, d)
    f.step(i * h, h)
    return values, d


def test_native_column_matches_models_over_polynomial_steps():
    rng = np.random.default_rng(11)
    h = 1e-3
    f = ns.Fmu(ns.native_fmus()["SteeringColumn", 2])
    f.init(theta_sw_0=0.01, omega_sw_0=-0.3, omega_s_0=0.2)
    stepper = column.ColumnStepper(P)
    s = f.get(COL_STATE)
    names = list(column.outputs(P, s, 0.0))
    worst = 0.0
    for i in range(N_STEPS):
        w, d = polynomial_step(f, COL_IN, i, h, np.array([0.8, -1.5, 0.05]), np.array([0.5, 1.0, 0.1]), rng)
        s = stepper.step(s, *w, h, derivatives=d)
        w1, r1 = taylor_at(w, d, h)
        want = column.outputs(P, s, w1[0])
        want_rate = column.output_derivatives(P, s, *w1, tau_v_rate=r1[0])
        worst = max(worst, rel(f.get(COL_STATE), s), rel(f.get(names), [want[n] for n in names]),
                    rel(f.output_derivatives(names), [want_rate[n] for n in names]), rel(f.get(COL_IN), w1))
    assert worst <= 1e-10
    f.free()


def test_native_tire_matches_models_over_polynomial_steps():
    rng = np.random.default_rng(12)
    h = 1e-3
    f = ns.Fmu(ns.native_fmus()["LuGreTire", 2])
    f.init()
    model = tire.TireModel(tire.TireParams())
    z = np.zeros(3)
    worst = 0.0
    for i in range(N_STEPS):
        u, d = polynomial_step(f, TIRE_IN, i, h, np.array([0.0, 0.0, 3.0]), np.array([0.03, 0.06, 1.0]), rng)
        z = model.step(z, *u, h, derivatives=d)
        end, end_rate = taylor_at(u, d, h)
        want, want_rate = model.outputs(z, *end), model.output_rates(z, *end, end_rate)
        worst = max(worst, rel(f.get(TIRE_OUT), [want[n] for n in TIRE_OUT]),
                    rel(f.output_derivatives(TIRE_OUT), [want_rate[n] for n in TIRE_OUT]))
    assert worst <= 1e-10
    f.free()


# the ECU's inputs (ECU_IN order) as models.ecu POLY_INPUTS: known torques, sensors, measured state
POLY_OF_ECU_IN = [4, 5, 1, 3, 0, 1, 2]
# Measured over these 200 steps, where the order-1 steps (unchanged code) show the same: assist_preserving 1.4e-10
# (1.2e-10 on its order-1 steps: the output derivatives are differences of large gain terms), decoupled_observer
# 1.2e-7 (its badly scaled exponential, docs/native.md); the other modes 1.5e-12 to 2.6e-11.
ECU_RTOL = {"assist_preserving": 1e-9, "decoupled_observer": 1e-6}


@pytest.mark.parametrize("mode", ecu.MODE_NAMES)
def test_native_ecu_matches_models_over_polynomial_steps(mode):
    rng = np.random.default_rng(13)
    h = 1e-3
    m = ecu.mode_by_name(mode)
    start = np.array([0.2, 0.1, 0.005, 0.5, 0.3, 0.2])
    f = ns.Fmu(ns.native_fmus()["EpsEcu", 2])
    f.set(**dict(zip(ECU_IN, start)))
    f.init(mode=ecu.MODE_NAMES.index(mode) + 1, sampling=END_OF_STEP)
    stepper = ecu.EcuStepper(P, control.design_ecu(P))
    w = start[POLY_OF_ECU_IN]
    z = stepper.initial(m, *split(w)[:2], tuple(split(w)[2]))
    worst = 0.0
    for i in range(N_STEPS):
        v, d = polynomial_step(f, ECU_IN, i, h, start, np.full(6, 0.1), rng)
        w, dw = v[POLY_OF_ECU_IN], [dk[POLY_OF_ECU_IN] for dk in d]
        z = stepper.step(m, z, *split(w)[:2], tuple(split(w)[2]), h, derivatives=[split(dk) for dk in dw])
        known_end = tuple(taylor_at(w, dw, h)[0][0:2])
        want, want_rate = stepper.outputs(m, z, known_end), stepper.output_rates(m, z, known_end)
        worst = max(worst, rel(f.get(ECU_OUT), [want[n] for n in ECU_OUT]),
                    rel(f.output_derivatives(ECU_OUT), [want_rate[n] for n in ECU_OUT]))
    assert worst <= ECU_RTOL.get(mode, 1e-10), worst
    f.free()


def test_native_derivatives_are_cleared_after_the_step():
    """Orders 1..3 set for one step; the next step without any is the held step from the polynomials' ends."""
    h = 1e-3
    rng = np.random.default_rng(14)
    f = ns.Fmu(ns.native_fmus()["SteeringColumn", 2])
    f.init(omega_sw_0=-0.3)
    stepper = column.ColumnStepper(P)
    s = f.get(COL_STATE)
    w = np.array([0.8, -1.5, 0.05])
    d = cubic(rng, 3, 0.5, h)
    f.set(**dict(zip(COL_IN, w)))
    f.set_input_derivatives(COL_IN, d)
    f.step(0.0, h)
    s = stepper.step(s, *w, h, derivatives=d)
    w1 = taylor_at(w, d, h)[0]
    f.step(h, h)
    s = stepper.step(s, *w1, h)
    assert rel(f.get(COL_STATE), s) <= 1e-12
    assert rel(f.get(COL_IN), w1) == 0.0
    assert f.output_derivatives(["alpha_sw"])[0] == pytest.approx(column.output_derivatives(P, s, *w1)["alpha_sw"],
                                                                 rel=1e-12)   # tau_driver held: rate 0
    f.free()


@pytest.mark.parametrize("block,name", [("SteeringColumn", "tau_motor"), ("LuGreTire", "delta_dot"),
                                        ("EpsEcu", "omega_s_meas")])
@pytest.mark.parametrize("order", [0, 4])
def test_native_orders_outside_1_to_3_are_refused(block, name, order):
    f = ns.Fmu(ns.native_fmus()[block, 2])
    f.init()
    with pytest.raises(Exception):
        f.fmu.setRealInputDerivatives([f.vr(name)], [order], [1.0])
    assert any(f"{name}: derivative order {order}: orders 1 to 3 are accepted" in msg for msg in f.messages)
    f.fmu.freeInstance()


def test_native_ecu_noise_needs_held_or_order_1_inputs():
    f = ns.Fmu(ns.native_fmus()["EpsEcu", 2])
    f.init(noise_omega_s=0.01, sampling=END_OF_STEP)
    f.fmu.setRealInputDerivatives([f.vr("omega_s_meas")], [1], [0.5])
    f.step(0.0, 1e-3)   # order 1: the sampled-sensor model still applies
    f.fmu.setRealInputDerivatives([f.vr("omega_s_meas")], [2], [0.5])
    with pytest.raises(Exception):
        f.step(1e-3, 1e-3)
    assert any("noise_omega_s = 0.01: sensor noise models sampled sensors and needs held or order-1 inputs"
               in msg for msg in f.messages)
    f.fmu.freeInstance()
