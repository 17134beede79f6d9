"""The S-SLIP knee-stiffness controller (Sec. III): references, Lie derivatives, the law."""
import copy
import math
import os
import pickle
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from controller.gait_controller import GaitSchedule, StiffnessController
from controller.references import (FAST_GAIT, SLOW_GAIT, NestedLeastSquares, blend,
                                   design_matrix, fit_series_with_impact, impact_saw,
                                   impact_shape, reference_for, sample_step)
from controller.stiffness_law import (REGIME_DOUBLE, REGIME_HEIGHT, REGIME_VELOCITY, LawParams,
                                      damped_solve_2x2, law_inputs_on_reference, lie_terms,
                                      stiffness_control)
from plant import sslip_kernel as k
from plant._jit import COMPILED
from plant.codes import PHASE_DS, PHASE_FLIGHT, PHASE_SS

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def refs(paper_params):
    return {spec.name: reference_for(spec, paper_params) for spec in (SLOW_GAIT, FAST_GAIT)}


@pytest.fixture(scope="module")
def law(paper_params):
    p = paper_params
    return LawParams(p.m, p.g, p.lam1, p.lam2, p.beta0, p.zeta0)


@pytest.mark.parametrize("name", ["slow", "fast"])
def test_reference_fits_its_gait_on_fresh_samples(refs, paper_params, name):
    """Max height error < 1e-4 L0 on samples the fit never saw (other times along the step)."""
    ref = refs[name]
    gait = (SLOW_GAIT if name == "slow" else FAST_GAIT).find()
    (s, y, v), _ = sample_step(gait, paper_params, n=777)
    errors = [abs(ref.evaluate(si)[0] - yi) for si, yi in zip(s, y)]
    assert max(errors) / paper_params.L0 < 1e-4
    assert max(errors) / paper_params.L0 < 10 * ref.y_fit_error + 1e-9
    assert 5 <= ref.harmonics <= 60
    v_err = max(abs(ref.evaluate(si)[3] - vi) for si, vi in zip(s, v))
    assert v_err < 1e-3


def test_reference_derivatives_are_analytic(refs):
    ref, s, d = refs["slow"], 0.031, 1e-6
    y, dy, ddy, v, dv = ref.evaluate(s)
    yp, dyp, _, vp, _ = ref.evaluate(s + d)
    ym, dym, _, vm, _ = ref.evaluate(s - d)
    assert dy == pytest.approx((yp - ym) / (2 * d), rel=1e-6)
    assert ddy == pytest.approx((dyp - dym) / (2 * d), rel=1e-5)
    assert dv == pytest.approx((vp - vm) / (2 * d), rel=1e-6)


def test_reference_is_its_fourier_series(refs):
    """evaluate() is y* = a0 + Σ a_k cos 2πkθ + b_k sin 2πkθ (and ẋ* alike), θ = (s − s_td)/L_g,
    also outside one step (unclamped: periodic); plain floats."""
    ref = refs["slow"]
    s = ref.s_td + ref.step_length * np.linspace(-0.3, 1.4, 41)
    X = design_matrix((s - ref.s_td) / ref.step_length, ref.harmonics)
    values = np.array([ref.evaluate(si) for si in s])
    assert np.max(np.abs(values[:, 0] - X @ ref.y_coef)) < 1e-14
    assert np.max(np.abs(values[:, 3] - X @ ref.v_coef)) < 1e-14
    assert all(type(v) is float for v in ref.evaluate(0.1))


def test_blend_is_linear_in_coefficients_with_its_endpoints(refs):
    slow, fast = refs["slow"], refs["fast"]
    mid = blend(slow, fast, 0.5)
    assert mid.step_length == pytest.approx(0.5 * (slow.step_length + fast.step_length))
    assert mid.alpha0 == pytest.approx(math.radians(67.5))
    assert blend(slow, fast, 0.0) is slow and blend(slow, fast, 1.0) is fast
    # on a common step (same L_g, α0) the blend of the series is the blend of the values,
    # across different harmonic counts (31 and 25: the shorter one padded)
    assert slow.harmonics != fast.harmonics
    same_step = replace(fast, step_length=slow.step_length, alpha0=slow.alpha0)
    for w in (1e-9, 0.3, 1 - 1e-9):
        b = blend(slow, same_step, w)
        for s in (-0.2, 0.0, 0.17):
            expect = (1 - w) * np.array(slow.evaluate(s)) + w * np.array(same_step.evaluate(s))
            assert np.allclose(b.evaluate(s), expect, rtol=1e-12, atol=1e-12)


def field(state, feet, zetas, p, grounds=(0.0, 0.0)):
    """The plant's own vector field (plant.sslip_kernel.rhs), in (x, y, ẋ, ẏ)."""
    P = p.kernel_array(1e-10, 1e-12)
    out = np.empty(4)
    phase = k.PHASE_DS if len(feet) == 2 else k.PHASE_SS
    c2, z2 = (feet[1], zetas[1]) if len(feet) == 2 else (math.nan, 0.0)
    k.rhs(phase, np.array(state, float), P, feet[0], grounds[0], c2, grounds[1], zetas[0], z2,
          out)
    return out


def loaded_lie_terms(state, feet, ref_values, law, grounds=(0.0, 0.0), angle_scale=0.0):
    """:func:`lie_terms` of the legs loaded at ``feet`` ([c1] or [c1, c2]) on ground heights
    ``grounds``: (h1, L_f h1, L_f² h1, [L_gi L_f h1], h2, L_f h2, [L_gi h2])."""
    double_support = len(feet) == 2
    h1, lf_h1, lf2_h1, g11, g12, h2, lf_h2, g21, g22 = lie_terms(
        *state, feet[0], grounds[0], feet[-1] if double_support else math.nan, grounds[1],
        double_support, *ref_values, law.kernel_data, angle_scale)
    return h1, lf_h1, lf2_h1, [g11, g12][:len(feet)], h2, lf_h2, [g21, g22][:len(feet)]


STATES = {"SS": ((0.03, 0.955, 0.82, -0.05), [0.0], (0.0, 0.0)),
          "DS": ((0.25, 0.905, 0.78, 0.02), [0.0, 0.44], (0.0, 0.0)),
          # a step down of 4 cm: the stance foot high, the leading foot low
          "SS raised": ((0.03, 0.995, 0.82, -0.05), [0.0], (0.04, 0.0)),
          "DS step down": ((0.25, 0.905, 0.78, 0.02), [0.0, 0.44], (0.0, -0.04))}


@pytest.mark.parametrize("angle_scale", [0.0, 0.936], ids=["forward", "stance angle"])
@pytest.mark.parametrize("phase", list(STATES))
def test_lie_derivatives_match_finite_differences_of_the_plant_field(refs, law, paper_params, phase,
                                                                      angle_scale):
    """L_f h, L_f² h, L_g L_f h1 and L_g h2 (signs included) against the plant's field, on
    flat ground and with the feet on grounds of different heights (h1 measured above the
    ground of the last footfall), for the forward-position phase s = x − c_last and the
    stance-leg-angle phase s = Y (x − c_last)/(y − g_last)."""
    state, feet, grounds = STATES[phase]
    ref = refs["slow"]
    c_last = feet[-1]
    g_last = grounds[len(feet) - 1]
    z0 = [law.zeta0] * len(feet)

    def phase_of(s):
        if angle_scale == 0.0:
            return s[0] - c_last
        return angle_scale * (s[0] - c_last) / (s[1] - g_last)

    def h1(s):
        return s[1] - g_last - ref.evaluate(phase_of(s))[0]

    def h2(s):
        return s[2] - ref.evaluate(phase_of(s))[3]

    def grad(fn, s, d=1e-7):
        s = np.array(s, float)
        return np.array([(fn(s + e) - fn(s - e)) / (2 * d) for e in np.eye(4) * d])

    f0 = field(state, feet, z0, paper_params, grounds)
    lf_h1_fd = lambda s: grad(h1, s) @ field(s, feet, z0, paper_params, grounds)  # noqa: E731
    terms = loaded_lie_terms(state, feet, ref.evaluate(phase_of(state)), law, grounds,
                             angle_scale)
    h1v, lf_h1, lf2_h1, lg_lf_h1, h2v, lf_h2, lg_h2 = terms
    assert h1v == pytest.approx(h1(state), abs=1e-15)
    assert lf_h1 == pytest.approx(lf_h1_fd(state), rel=1e-6, abs=1e-9)
    assert lf2_h1 == pytest.approx(grad(lf_h1_fd, state, 1e-5) @ f0, rel=1e-3, abs=1e-6)
    assert lf_h2 == pytest.approx(grad(h2, state) @ f0, rel=1e-6, abs=1e-9)
    for i in range(len(feet)):
        dz = list(z0)
        dz[i] += 1.0
        g_i = field(state, feet, dz, paper_params, grounds) - f0   # ∂F/∂u_i (affine in u)
        assert lg_lf_h1[i] == pytest.approx(grad(lf_h1_fd, state, 1e-5) @ g_i, rel=1e-4)
        assert lg_h2[i] == pytest.approx(grad(h2, state) @ g_i, rel=1e-6)


def test_height_law_places_the_closed_loop_poles(refs, law, paper_params):
    """With u from (17): ḧ1 + κd ḣ1 + κp h1 = 0 but for the Tikhonov damping, which leaves
    exactly −r μ²/(L² + μ²) with r the right-hand side of (17) and L = L_g1 L_f h1."""
    state, feet, _ = STATES["SS"]
    ref = refs["slow"]
    out = stiffness_control(state, feet, ref.evaluate(state[0]), law)
    assert out.regime == REGIME_HEIGHT
    h1, lf_h1, lf2_h1, lg_lf_h1, *_ = loaded_lie_terms(state, feet, ref.evaluate(state[0]), law)
    L = lg_lf_h1[0]
    r = -lf2_h1 - law.kd * lf_h1 - law.kp * h1
    ddh1 = lf2_h1 + L * out.u1
    assert law.u_min < out.u1 < law.u_max
    assert ddh1 + law.kd * lf_h1 + law.kp * h1 == pytest.approx(
        -r * law.mu ** 2 / (L * L + law.mu ** 2), rel=1e-9, abs=1e-12)
    assert abs(ddh1 + law.kd * lf_h1 + law.kp * h1) < 1e-3 * abs(r)


def test_velocity_and_double_support_laws_zero_the_error_dynamics(refs, law):
    """(18): ḣ2 + κv h2 = 0 and (19): ḧ1 + κd ḣ1 + κp h1 = 0 = ḣ2 + κv h2 with u from the law,
    but for the Tikhonov damping, which leaves exactly −μ² r/(L² + μ²), resp.
    A u − r = −μ² (AAᵀ + μ²I)⁻¹ r (A, r of eq. 20)."""
    ref = refs["fast"]
    state = (0.12, 0.91, 1.4, -0.2)
    values = ref.evaluate(0.12)
    out = stiffness_control(state, [0.0], values, law)
    h1, lf_h1, lf2_h1, lg_lf_h1, h2, lf_h2, lg_h2 = loaded_lie_terms(state, [0.0], values, law)
    assert out.regime == REGIME_VELOCITY and law.u_min < out.u1 < law.u_max
    L, r = lg_h2[0], -lf_h2 - law.kv * h2
    assert lf_h2 + L * out.u1 + law.kv * h2 == pytest.approx(
        -r * law.mu ** 2 / (L * L + law.mu ** 2), rel=1e-9, abs=1e-12)
    state, feet = (0.12, 0.925, 0.84, -0.35), [0.0, 0.4383]     # just after a slow touch-down
    values = refs["slow"].evaluate(state[0] - feet[-1])
    out = stiffness_control(state, feet, values, law)
    h1, lf_h1, lf2_h1, lg_lf_h1, h2, lf_h2, lg_h2 = loaded_lie_terms(state, feet, values, law)
    assert out.regime == REGIME_DOUBLE
    assert law.u_min < min(out.u1, out.u2) and max(out.u1, out.u2) < law.u_max
    A = np.array([lg_lf_h1, lg_h2])
    r = np.array([-lf2_h1 - law.kd * lf_h1 - law.kp * h1, -lf_h2 - law.kv * h2])
    closed_loop = A @ [out.u1, out.u2] - r     # (ḧ1 + κd ḣ1 + κp h1, ḣ2 + κv h2)
    damping = -law.mu ** 2 * np.linalg.solve(A @ A.T + law.mu ** 2 * np.eye(2), r)
    assert np.allclose(closed_loop, damping, rtol=1e-8, atol=1e-12 * np.max(np.abs(r)))
    assert np.max(np.abs(closed_loop)) < 1e-2 * np.max(np.abs(r))


def test_damped_solve_2x2_is_the_tikhonov_inverse():
    """Aᵀ(AAᵀ + μ²I)⁻¹ r in closed form: random, near-singular and singular A; μ = 0 is the
    exact inverse."""
    rng = np.random.default_rng(7)
    cases = [rng.normal(size=(2, 2)) * 0.04 for _ in range(20)]
    cases += [np.array([[0.03, 0.03 + 1e-9], [0.01, 0.01]]), np.array([[0.036, 0.0], [0.02, 0.0]])]
    for A in cases:
        r = rng.normal(size=2) * 50
        for mu in (1e-3, 3e-3):
            expect = A.T @ np.linalg.solve(A @ A.T + mu * mu * np.eye(2), r)
            got = damped_solve_2x2(*A.ravel(), *r, mu)
            assert np.allclose(got, expect, rtol=1e-10, atol=1e-12 * np.abs(expect).max())
    A, r = cases[0], np.array([1.0, -2.0])
    assert np.allclose(damped_solve_2x2(*A.ravel(), *r, 0.0), np.linalg.solve(A, r), rtol=1e-12)


def test_regimes_and_bounds(refs, law):
    ref = refs["fast"]
    inside = stiffness_control((0.05, 0.92, 1.4, 0.0), [0.0], ref.evaluate(0.05), law)
    outside = stiffness_control((0.12, 0.91, 1.4, -0.2), [0.0], ref.evaluate(0.12), law)
    double = stiffness_control((0.3, 0.9, 1.4, 0.1), [0.0, 0.55], ref.evaluate(-0.25), law)
    assert (inside.regime, outside.regime, double.regime) == \
        (REGIME_HEIGHT, REGIME_VELOCITY, REGIME_DOUBLE)
    assert inside.u2 == outside.u2 == 0.0
    narrow = LawParams(law.m, law.g, law.lam1, law.lam2, law.beta0, law.zeta0,
                       zeta_min=law.zeta0 - 5.0, zeta_max=law.zeta0 + 5.0)
    far = stiffness_control((0.05, 0.80, 1.4, 0.0), [0.0], ref.evaluate(0.05), narrow)
    assert far.u1 == 5.0  # unclipped the law asks for about 51 N m/rad here


def test_singular_touchdown_gives_bounded_finite_input(refs, law, paper_params):
    """At touch-down the leading leg is at rest length: its L_g terms vanish exactly."""
    L0 = paper_params.L0
    y = L0 * math.sin(math.radians(70))
    c2 = 0.0976 + L0 * math.cos(math.radians(70))
    with np.errstate(all="raise"):
        out = stiffness_control((0.0976, y, 0.85, -0.42), [0.0, c2], refs["slow"].evaluate(
            0.0976 - c2), law)
    assert math.isfinite(out.u1) and math.isfinite(out.u2)
    assert law.u_min <= out.u1 <= law.u_max and law.u_min <= out.u2 <= law.u_max


def test_bad_law_parameters_are_named():
    with pytest.raises(ValueError, match="kp"):
        LawParams(80, 9.81, 0.5, 0.5, 2.9, 175, kp=-1)
    with pytest.raises(ValueError, match="zeta_min"):
        LawParams(80, 9.81, 0.5, 0.5, 2.9, 175, zeta_min=200)


def test_schedule_blends_over_three_footfalls_past_the_switch(refs, law):
    ctrl = StiffnessController(law, GaitSchedule([refs["slow"], refs["fast"]], [1.0],
                                                 blend_steps=3, curve="linear"))
    ctrl.on_footfall(0.0)
    weights = []
    for c in (0.44, 0.88, 1.3, 1.8, 2.3, 2.9):
        ctrl.on_footfall(c)
        weights.append((ctrl.segment, round(ctrl.weight(), 3)))
    assert weights == [(0, 0.0), (0, 0.0), (0, 0.333), (0, 0.667), (1, 0.0), (1, 0.0)]
    with pytest.raises(ValueError, match="switch_x"):
        GaitSchedule([refs["slow"], refs["fast"]], [])
    smooth = StiffnessController(law, GaitSchedule([refs["slow"], refs["fast"]], [1.0]))
    assert [round(smooth.weight(k), 3) for k in range(6)] == [0, 0.104, 0.352, 0.648, 0.896, 1]
    # during the blend the reference is the blend of the two at the current weight
    for blend_k in (1, 2):
        ctrl.segment, ctrl.blend_k = 0, blend_k
        expect = blend(refs["slow"], refs["fast"], ctrl.weight())
        assert ctrl.reference().evaluate(0.05) == expect.evaluate(0.05)
    ctrl.segment, ctrl.blend_k = 1, 0
    assert ctrl.reference() is refs["fast"]


def _sslip_inputs(x, feet, phase=1):
    return (x, 0.95, 0.8, 0.0, phase, 0, list(feet))


def test_copies_are_complete_and_independent(refs, law):
    """The component updates a copy at every sample and keeps committed controllers for
    rollback: a copy's updates leave the original alone, so a kept controller restores the
    state any number of times."""
    ctrl = StiffnessController(law, GaitSchedule([refs["slow"], refs["fast"]], [0.5]))
    ctrl.update(*_sslip_inputs(0.0, [0.0]))
    kept = copy.copy(ctrl)
    twin = copy.copy(ctrl)
    outs = [twin.update(*_sslip_inputs(c + 0.01, [c])) for c in (0.44, 0.88, 1.32)]
    assert (twin.footfalls, twin.blend_k) == (3, 2)
    assert (ctrl.footfalls, ctrl.blend_k, ctrl.last_footfall) == (0, 0, 0.0)
    assert vars(copy.deepcopy(twin)) == vars(twin)
    for _ in range(2):
        twin = copy.copy(kept)
        assert vars(twin) == vars(kept)
        assert [twin.update(*_sslip_inputs(c + 0.01, [c])) for c in (0.44, 0.88, 1.32)] == outs
    # shared parts are immutable, also in a pickled FMU state
    for c in (ctrl, pickle.loads(pickle.dumps(ctrl))):
        with pytest.raises(ValueError):
            c.reference().y_coef[0] = 0.0
        with pytest.raises(AttributeError):
            c.schedule.switch_x = (2.0,)
    back = pickle.loads(pickle.dumps(twin))
    assert back.update(*_sslip_inputs(1.8, [1.76])) == copy.copy(twin).update(
        *_sslip_inputs(1.8, [1.76]))


def test_reference_store_round_trip_and_fallback(tmp_path, paper_params, refs):
    from controller.references import GaitSpec, load_or_fit, write_store
    store = tmp_path / "references.json"
    write_store(store, [(SLOW_GAIT, paper_params)])
    loaded = load_or_fit(SLOW_GAIT, paper_params, store)
    assert np.array_equal(loaded.y_coef, refs["slow"].y_coef)
    assert loaded.step_length == refs["slow"].step_length
    other = GaitSpec(math.radians(68), 0.224, math.radians(170), 0.3, 0.95, "other")
    fitted = load_or_fit(other, paper_params, store)       # not stored: found and fitted
    assert fitted.alpha0 == pytest.approx(math.radians(68)) and fitted.y_fit_error < 1e-6


# --- the impact term of a reference taken from one measured step (biped) -------------------
def _measured_step_reference(refs, v_jump=0.25, phase=0.02, width=0.01):
    return replace(refs["slow"], v_jump=v_jump, v_jump_phase=phase, v_jump_width=width,
                   clamp_phase=True)


@pytest.mark.parametrize("width", [0.0, 0.01])
def test_impact_saw_drops_by_one_and_is_periodic(width):
    g = lambda phi: impact_saw(phi, 0.05, width)   # noqa: E731
    assert g(0.0)[0] == pytest.approx(g(1.0)[0], abs=1e-15)
    before, after = g(0.05 - width / 2 - 1e-9)[0], g(0.05 + width / 2 + 1e-9)[0]
    assert before - after == pytest.approx(1.0 - width, abs=1e-8)
    for phi in (0.01, 0.3, 0.9):            # slope 1 away from the drop ...
        assert g(phi)[1] == 1.0
        assert (g(phi + 1e-7)[0] - g(phi - 1e-7)[0]) / 2e-7 == pytest.approx(1.0, abs=1e-6)
    if width:                                # ... and 1 − 1/width inside it
        assert g(0.05)[1] == pytest.approx(1.0 - 1.0 / width)
    assert g(-0.1) == (g(0.0)[0], 0.0) and g(1.2) == (g(1.0)[0], 0.0)   # held outside
    phis = np.linspace(0.0, 1.0, 201)           # the per-sample g is the fit's column
    assert np.array_equal([g(phi)[0] for phi in phis], impact_shape(phis, 0.05, width))


def test_impact_term_follows_the_footfall_and_has_analytic_slopes(refs):
    base = refs["slow"]
    ref = _measured_step_reference(refs)
    L, s_td = ref.step_length, ref.s_td
    s = s_td + 0.3 * L
    dv_fd = (ref.evaluate(s + 1e-7)[3] - ref.evaluate(s - 1e-7)[3]) / 2e-7
    assert ref.evaluate(s)[4] == pytest.approx(dv_fd, rel=1e-6)
    # the height series is untouched; ẋ* differs from the plain series by J·g
    assert ref.evaluate(s)[:3] == base.evaluate(s)[:3]
    # the drop (width 0.01 around φ_j = 0.02) happens after the footfall, wherever it is:
    # from φ = 0.014 to 0.026 the term changes by J (0.012 − 1) on top of the series
    for s_ff in (s_td, s_td + 0.03):
        a, b = s_ff + 0.014 * L, s_ff + 0.026 * L
        drop = ref.evaluate(a, s_ff)[3] - ref.evaluate(b, s_ff)[3]
        series = base.evaluate(a)[3] - base.evaluate(b)[3]
        assert drop - series == pytest.approx(0.25 * (1 - 0.012), abs=1e-12)


def test_clamped_reference_holds_the_step_end_values(refs):
    ref = _measured_step_reference(refs)
    L, s_td = ref.step_length, ref.s_td
    end, late = ref.evaluate(s_td + L), ref.evaluate(s_td + 1.05 * L)
    assert late[0] == end[0] and late[3] == pytest.approx(end[3], abs=1e-12)
    assert late[1] == late[2] == late[4] == 0.0
    # unclamped (the S-SLIP references) the series wraps
    assert refs["slow"].evaluate(s_td + 1.05 * L)[0] == pytest.approx(
        refs["slow"].evaluate(s_td + 0.05 * L)[0], abs=1e-12)


def test_reference_record_round_trip_keeps_the_impact_term(refs):
    from controller.references import reference_from_record, reference_record
    ref = _measured_step_reference(refs)
    back = reference_from_record(reference_record(ref))
    for s in np.linspace(ref.s_td - 0.05, ref.s_td + ref.step_length + 0.05, 23):
        assert back.evaluate(s, ref.s_td + 0.01) == ref.evaluate(s, ref.s_td + 0.01)
    old = reference_record(refs["slow"])
    for key in ("v_jump", "v_jump_phase", "v_jump_width", "clamp_phase"):
        old.pop(key)                      # records written before the impact term
    assert reference_from_record(old).evaluate(0.1) == refs["slow"].evaluate(0.1)


def test_step_fit_recovers_a_known_impact(refs):
    """Synthetic step: a smooth series plus J·g(θ; θ_j, w) with θ_j on the sample grid."""
    from controller.biped_reference import StepData, fit_step_reference
    L, s_td, n = 0.5, -0.25, 600
    theta = np.arange(n) / n
    rng = np.random.default_rng(3)
    coef = np.concatenate([[0.8], rng.normal(0, 0.05, 10) / np.repeat(np.arange(1, 6), 2)])
    true_j, true_phase, true_width = 0.3, theta[12], 0.01
    vx = design_matrix(theta, 5) @ coef + true_j * np.array(
        [impact_saw(t, true_phase, true_width)[0] for t in theta])
    y = 0.98 + 0.01 * np.cos(2 * np.pi * theta)
    alpha = math.acos(-s_td / 1.0)
    ref, rep = fit_step_reference(StepData(s_td + theta * L, y, vx, s_td, L, alpha), 10)
    assert ref.v_jump == pytest.approx(true_j, abs=1e-9)
    assert ref.v_jump_phase == pytest.approx(true_phase, abs=1e-12)
    assert ref.v_jump_width == true_width
    assert rep["vx_fit_error_max"] < 1e-9
    assert rep["y_fit_error_max"] < 1e-6      # the closing extrapolates the last sample


def test_blend_refuses_references_with_different_impact_terms(refs):
    with pytest.raises(ValueError, match="impact term"):
        blend(refs["slow"], _measured_step_reference(refs), 0.5)


def test_nested_least_squares_is_least_squares_for_every_column_count():
    """One QR factorisation, the fits of all leading column counts (non-uniform θ grid)."""
    rng = np.random.default_rng(5)
    theta = np.sort(rng.uniform(0.0, 1.0, 300))
    f = np.exp(np.sin(2 * np.pi * theta)) + 0.3 * theta
    X = design_matrix(theta, 12)
    fits = NestedLeastSquares(X)
    errors = fits.max_errors(f)
    for p in (1, 2, 5, 13, 25):
        c = np.linalg.lstsq(X[:, :p], f, rcond=None)[0]
        assert np.allclose(fits.coefficients(f, p), c, rtol=1e-12, atol=1e-13)
        assert errors[p - 1] == pytest.approx(np.max(np.abs(X[:, :p] @ c - f)), rel=1e-9)
    assert np.allclose(fits.residual(f), f - X @ c, atol=1e-13)


def test_series_with_impact_recovers_a_known_drop_and_is_the_joint_least_squares():
    rng = np.random.default_rng(11)
    theta = np.sort(rng.uniform(0.0, 1.0, 500))
    X = design_matrix(theta, 6)
    coef = rng.normal(0.0, 0.05, X.shape[1])
    phases, widths = theta[theta < 0.1], (0.0, 0.01, 0.02)
    f = X @ coef + 0.3 * impact_shape(theta, phases[9], 0.01)
    c, jump, phase, width = fit_series_with_impact(X, theta, f, phases, widths)
    assert (phase, width) == (phases[9], 0.01) and jump == pytest.approx(0.3, abs=1e-12)
    assert np.allclose(c, coef, atol=1e-12)
    # on noisy data: the chosen pair has the least joint least-squares residual
    noisy = f + rng.normal(0.0, 0.01, len(f))
    c, jump, phase, width = fit_series_with_impact(X, theta, noisy, phases, widths)

    def joint(phase, width):
        A = np.column_stack([X, impact_shape(theta, phase, width)])
        sol = np.linalg.lstsq(A, noisy, rcond=None)[0]
        return sol, float(np.sum((A @ sol - noisy) ** 2))

    sol, best = joint(phase, width)
    assert np.allclose(c, sol[:-1], atol=1e-12) and jump == pytest.approx(sol[-1], abs=1e-12)
    assert all(joint(p, w)[1] >= best * (1 - 1e-12) for w in widths for p in phases[::7])


# --- compiled kernels = plain Python kernels, to the bit ----------------------------------
def outputs_without_numba(function, case, tmp_path):
    """``function(case)`` computed in a subprocess with VSKWALK_NO_NUMBA=1, where the kernels
    run as plain Python (as inside an FMU); ``function`` a module-level function of a test
    module, ``case`` and the result pickled."""
    case_file, result_file = tmp_path / "case.pkl", tmp_path / "result.pkl"
    case_file.write_bytes(pickle.dumps(case))
    script = ("import pickle, sys\n"
              "sys.path[:0] = [sys.argv[1], sys.argv[2]]\n"
              "from plant._jit import COMPILED\n"
              "assert not COMPILED, 'numba still on'\n"
              f"from {function.__module__} import {function.__name__} as function\n"
              "result = function(pickle.loads(open(sys.argv[3], 'rb').read()))\n"
              "open(sys.argv[4], 'wb').write(pickle.dumps(result))\n")
    module_dir = Path(sys.modules[function.__module__].__file__).parent
    run = subprocess.run([sys.executable, "-c", script, str(ROOT), str(module_dir),
                          str(case_file), str(result_file)], check=False, cwd=ROOT,
                         capture_output=True, text=True, timeout=600,
                         env=dict(os.environ, VSKWALK_NO_NUMBA="1"))
    assert run.returncode == 0, run.stderr[-3000:]
    return pickle.loads(result_file.read_bytes())


def kernel_outputs(case):
    """What the per-sample kernels compute on ``case``: every reference's values and every
    law's inputs at every sample (references with and without impact term and clamping,
    blended ones), then a StiffnessController walking ``sslip_inputs`` through a blend."""
    references, laws, samples, controller, sslip_inputs = case
    out = []
    for ref in references:
        for x, y, vx, vy, c1, c2, double_support, s_footfall in samples:
            s = x - (c2 if double_support else c1)
            out.append(ref.evaluate(s, s_footfall))
            out.extend(law_inputs_on_reference(x, y, vx, vy, c1, 0.0, c2, 0.0, double_support,
                                               s, s_footfall, ref.kernel_data,
                                               law.kernel_data)
                       for law in laws)
    for inputs in sslip_inputs:
        controller = copy.copy(controller)
        out.append(vars(controller.update(*inputs)))
    return out


def _walk_inputs(step=0.44, steps=8, per_step=25):
    """StiffnessController inputs of a synthetic walk: SS over each foot, then 3 samples of
    DS onto the next one, a flight sample at the end."""
    inputs = []
    for j in range(steps):
        c = j * step
        for i in range(per_step):
            x = c - 0.15 + 0.4 * i / per_step
            phase, feet = (PHASE_DS, [c, c + step]) if i >= per_step - 3 else (PHASE_SS, [c])
            inputs.append((x, 0.93 + 0.02 * math.cos(7.0 * x), 0.9 + 0.1 * math.sin(3.0 * x),
                           -0.3 * math.sin(7.0 * x), phase, j % 2, feet))
    return inputs + [(inputs[-1][0] + 0.01, 0.96, 0.9, 0.1, PHASE_FLIGHT, 0, [steps * step])]


def test_compiled_kernels_equal_plain_python_to_the_bit(refs, law, paper_params, tmp_path):
    """The monolithic run compiles the kernels, the FMUs run them as plain Python (tests,
    default hosts), and their results are compared to the bit: the same samples give the
    same bits both ways (scalar libm functions, fixed summation order, no fastmath)."""
    if not COMPILED:
        pytest.skip("numba is off in this process")
    assert hasattr(law_inputs_on_reference, "py_func")       # a numba dispatcher here
    rng = np.random.default_rng(17)
    L0 = paper_params.L0
    samples = []
    for _ in range(40):
        x = rng.uniform(-0.25, 0.3)
        samples.append((x, rng.uniform(0.86, 0.97), rng.uniform(0.5, 1.6), rng.uniform(-0.6, 0.6),
                        0.0, math.nan, False, math.nan))
        samples.append((x, rng.uniform(0.86, 0.94), rng.uniform(0.5, 1.6), rng.uniform(-0.6, 0.6),
                        x - rng.uniform(0.05, 0.3), x + rng.uniform(0.1, 0.3), True,
                        rng.uniform(-0.3, 0.1)))
    y_td = L0 * math.sin(math.radians(70))        # touch-down: the leading leg unloaded
    samples.append((0.0976, y_td, 0.85, -0.42, 0.0, 0.0976 + L0 * math.cos(math.radians(70)),
                    True, math.nan))
    samples.append((0.1, 0.93, 1.0, 0.0, 0.0, math.nan, False, math.nan))    # x − c1 = ε
    references = [refs["slow"], refs["fast"], blend(refs["slow"], refs["fast"], 0.35),
                  _measured_step_reference(refs), _measured_step_reference(refs, width=0.0)]
    narrow = replace(law, zeta_min=law.zeta0 - 5.0, zeta_max=law.zeta0 + 5.0, mu=3e-3)
    controller = StiffnessController(law, GaitSchedule(
        [refs["slow"], refs["fast"], refs["slow"]], [0.5, 2.0], blend_steps=3))
    case = (references, [law, narrow], samples, controller, _walk_inputs())
    compiled = kernel_outputs(case)
    plain = outputs_without_numba(kernel_outputs, case, tmp_path)
    assert len(plain) == len(compiled) == 5 * 82 * 3 + 201
    assert plain == compiled
    regimes = {out[2] for out in compiled[:-201] if isinstance(out[2], int)}
    assert regimes == {REGIME_HEIGHT, REGIME_VELOCITY, REGIME_DOUBLE}
    assert {out["segment"] for out in compiled[-201:]} == {0, 1, 2}      # segments walked


def test_the_reference_phase_from_the_start_ignores_later_footfalls():
    """phase_origin "start": s = x − (first footfall), so after a footfall at c the height
    error is y − y*(x − c_first), not y − y*(x − c)."""
    from controller.gait_controller import GaitSchedule, StiffnessController
    from controller.references import SLOW_GAIT, reference_for
    from controller.stiffness_law import LawParams
    from plant.codes import LEFT, PHASE_SS
    from plant.params import PAPER_SSLIP as p
    ref = reference_for(SLOW_GAIT, p)
    law = LawParams(p.m, p.g, p.lam1, p.lam2, p.beta0, p.zeta0)
    for origin, expected_origin in (("footfall", 0.45), ("start", 0.0)):
        controller = StiffnessController(law, GaitSchedule([ref], []), phase_origin=origin)
        controller.update(0.0, 0.96, 0.8, 0.0, PHASE_SS, LEFT, [0.0])
        out = controller.update(0.5, 0.95, 0.8, 0.0, PHASE_SS, LEFT, [0.45])
        y_ref = ref.evaluate(0.5 - expected_origin)[0]
        assert out.h1 == pytest.approx(0.95 - y_ref, abs=1e-15)


@pytest.mark.parametrize("name", ["slow", "fast"])
def test_a_stance_angle_reference_is_its_gait_along_the_leg_angle(paper_params, name):
    """The reference fitted on s = L0 sin α0 tan φ (Sec. VIII's suggestion): on fresh samples
    of the natural gait, y*(s(q)) and ẋ*(s(q)) are the gait's height and speed; the phase
    equals x − c_last at touch-down height, so it has the forward phase's origin and period.
    Its fit is worse than the forward one's (the phase's rate jumps at the touch-down, where
    the leg it measures changes: a kink in y*(s) the series smooths)."""
    spec = SLOW_GAIT if name == "slow" else FAST_GAIT
    ref = reference_for(spec, paper_params, angle_phase=True)
    (s, y, v), _ = sample_step(spec.find(), paper_params, n=777, angle_phase=True)
    assert max(abs(ref.evaluate(si)[0] - yi) for si, yi in zip(s, y)) / paper_params.L0 < 1e-4
    assert max(abs(ref.evaluate(si)[3] - vi) for si, vi in zip(s, v)) < 1e-3
    y_td = paper_params.L0 * math.sin(spec.alpha0)
    assert ref.phase(0.3, y_td, 0.5) == pytest.approx(0.3 - 0.5, abs=1e-15)
    assert ref.phase(0.3, 0.9, 0.5, g_last=-0.1) == pytest.approx(-0.2 * y_td / 1.0)
    assert ref.angle_scale == pytest.approx(y_td)


def test_the_controller_refuses_a_reference_of_another_phase(paper_params):
    from controller.gait_controller import GaitSchedule, StiffnessController
    p = paper_params
    law = LawParams(p.m, p.g, p.lam1, p.lam2, p.beta0, p.zeta0)
    forward = reference_for(SLOW_GAIT, p)
    angle = reference_for(SLOW_GAIT, p, angle_phase=True)
    with pytest.raises(ValueError, match="stance-leg angle"):
        StiffnessController(law, GaitSchedule([angle], []))
    with pytest.raises(ValueError, match="forward position"):
        StiffnessController(law, GaitSchedule([forward], []), phase_origin="stance_angle")
    with pytest.raises(ValueError, match="blend"):
        blend(forward, angle, 0.5)
    # a hip at or below its foot (an unconnected FMU's zero inputs) has no leg angle: u = 0
    controller = StiffnessController(law, GaitSchedule([angle], []), phase_origin="stance_angle")
    out = controller.update(0.0, 0.0, 0.0, 0.0, 1, 0, [0.0])
    assert (out.u_left, out.u_right, out.regime) == (0.0, 0.0, 0)


def test_a_gaits_reference_does_not_depend_on_the_s_slip_it_is_fitted_on():
    """A controller fits its gait 2 on the S-SLIP of its gait 1 (SslipParams from gait 1's
    ζ̃): the fit must simulate gait 2 with its own knees, so that the reference (and the
    per-process cache, whose key has no ζ0) is the same whichever gait 1 came first."""
    from plant.params import SslipParams
    own = SslipParams.from_normalised(FAST_GAIT.zeta_n, FAST_GAIT.beta0)
    other = SslipParams.from_normalised(0.20, FAST_GAIT.beta0)
    a, b = reference_for(FAST_GAIT, own), reference_for(FAST_GAIT, other)
    assert np.array_equal(a.y_coef, b.y_coef) and np.array_equal(a.v_coef, b.v_coef)
