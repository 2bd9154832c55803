"""Tests of prototype.motion.laws: Poly5, Dwell, breakpoint splines, dictionaries.

Tolerances: the laws are closed-form polynomials or B-splines obtained from
one well-conditioned linear solve, so identities hold to rounding. Checks of
"exact" properties use 1e-12 relative to the peak magnitude of the quantity
(a few hundred ulps); continuity at knots uses 1e-9 relative as the brief
asks (the piecewise polynomial's coefficients carry the rounding of the
conversion B-spline -> power basis, with T = 0.12 s raising derivative scales
by up to 1/T^3).
"""

import json
import math

import numpy as np
import pytest

from prototype.errors import LawError, PrototypeError
from prototype.motion.laws import (
    BreakpointSpline,
    Dwell,
    Law,
    Poly5,
    law_from_dict,
    spline_degree,
    spline_name,
)

H = math.radians(100.0)  # reference stroke [rad]
T = 0.12  # reference rise time [s]


def _peak(x):
    return float(np.max(np.abs(x)))


# ---------------------------------------------------------------------------
# Poly5
# ---------------------------------------------------------------------------

def test_poly5_end_values_and_derivatives():
    law = Poly5(0.2, 0.2 + H, T)
    q, v, a, j = law.evaluate(np.array([0.0, T]))
    assert q[0] == pytest.approx(0.2, abs=1e-15)
    assert q[1] == pytest.approx(0.2 + H, abs=1e-15)
    np.testing.assert_allclose(v, 0.0, atol=1e-12)
    np.testing.assert_allclose(a, 0.0, atol=1e-9)
    # jerk at both ends: 60 h / T^3 (one-sided, from inside the segment)
    np.testing.assert_allclose(j, 60.0 * H / T**3, rtol=1e-12)
    assert (law.q_start, law.q_end, law.duration) == (0.2, 0.2 + H, T)


def test_poly5_known_peaks():
    law = Poly5(0.0, H, T)
    t = np.linspace(0.0, T, 200001)
    q, v, a, j = law.evaluate(t)
    # analytic peak locations: v at T/2, a at s = (3 - sqrt 3)/6
    _, v_mid, _, _ = law.evaluate(T / 2)
    _, _, a_peak, _ = law.evaluate(T * (3.0 - math.sqrt(3.0)) / 6.0)
    assert float(v_mid) == pytest.approx(15.0 / 8.0 * H / T, rel=1e-13)
    assert float(a_peak) == pytest.approx(10.0 / math.sqrt(3.0) * H / T**2, rel=1e-13)
    # and they are the maxima over a dense grid (grid spacing 6e-7 s: relative
    # deviation at the flat maximum below 1e-9)
    assert _peak(v) == pytest.approx(15.0 / 8.0 * H / T, rel=1e-9)
    assert _peak(a) == pytest.approx(10.0 / math.sqrt(3.0) * H / T**2, rel=1e-9)
    assert _peak(j) == pytest.approx(60.0 * H / T**3, rel=1e-12)
    assert np.all(np.diff(q) >= 0.0)


def test_poly5_derivatives_are_consistent():
    law = Poly5(-0.3, 1.1, 0.05)
    t = np.linspace(0.0, 0.05, 4001)
    q, v, a, j = law.evaluate(t)
    dt = t[1] - t[0]
    # central differences: O(dt^2) error, relative ~1e-6 here
    for f, df in ((q, v), (v, a), (a, j)):
        fd = (f[2:] - f[:-2]) / (2 * dt)
        np.testing.assert_allclose(fd, df[1:-1], atol=1e-5 * _peak(df))


def test_poly5_clamps_outside_segment():
    law = Poly5(0.0, H, T)
    q, v, a, j = law.evaluate(np.array([-1.0, -1e-9, T + 1e-9, 5.0]))
    np.testing.assert_array_equal(q, [0.0, 0.0, H, H])
    for d in (v, a, j):
        np.testing.assert_array_equal(d, 0.0)


def test_poly5_preserves_shape_and_scalars():
    law = Poly5(0.0, 1.0, 1.0)
    q, v, a, j = law.evaluate(0.5)
    assert np.shape(q) == () and float(q) == pytest.approx(0.5)
    q, _, _, _ = law.evaluate(np.zeros((3, 4)))
    assert q.shape == (3, 4)


def test_dwell():
    law = Dwell(1.5, 0.01)
    q, v, a, j = law.evaluate(np.linspace(-0.01, 0.02, 7))
    np.testing.assert_array_equal(q, 1.5)
    for d in (v, a, j):
        np.testing.assert_array_equal(d, 0.0)
    assert (law.q_start, law.q_end, law.duration) == (1.5, 1.5, 0.01)


# ---------------------------------------------------------------------------
# breakpoint splines
# ---------------------------------------------------------------------------

def _random_spline(degree, n, seed=0, q0=0.1, qn=0.1 + H, duration=T):
    rng = np.random.default_rng(seed)
    base = BreakpointSpline.from_poly5(q0, qn, duration, n, degree)
    return base.with_q_red(base.q_red + 0.05 * rng.standard_normal(n - 3))


@pytest.mark.parametrize("degree", [3, 5])
@pytest.mark.parametrize("n", [4, 5, 10, 25])
def test_spline_end_conditions(degree, n):
    law = _random_spline(degree, n, seed=n)
    q, v, a, j = law.evaluate(np.array([0.0, law.duration]))
    assert q[0] == pytest.approx(law.q_start, abs=1e-15)
    assert q[1] == pytest.approx(law.q_end, abs=1e-14)
    np.testing.assert_array_equal(v, 0.0)  # exact: end coefficients are set equal
    np.testing.assert_array_equal(a, 0.0)
    if degree == 5:
        np.testing.assert_array_equal(j, 0.0)
    else:
        assert np.all(np.abs(j) > 0.0)  # a cubic cannot also have zero end jerk


def _one_sided(pp, order):
    """Left and right limits of the ``order``-th derivative at the interior breakpoints of a PPoly."""
    x = pp.x
    pieces = [i for i in range(len(x) - 1) if x[i + 1] > x[i]]
    left, right = [], []
    for i, k in zip(pieces[:-1], pieces[1:]):
        left.append(np.polyval(np.polyder(pp.c[:, i], order), x[i + 1] - x[i]))
        right.append(np.polyval(np.polyder(pp.c[:, k], order), 0.0))
    return np.array(left), np.array(right), len(pieces)


@pytest.mark.parametrize("degree", [3, 5])
def test_spline_continuity_at_interior_breakpoints(degree):
    n = 10
    law = _random_spline(degree, n, seed=3)
    pp = law.to_ppoly()
    t = np.linspace(0.0, law.duration, 1001)
    np.testing.assert_allclose(pp(t), law.evaluate(t)[0], rtol=0, atol=1e-13)
    for order in range(degree):  # C2 for cubic, C4 for quintic
        left, right, n_pieces = _one_sided(pp, order)
        assert n_pieces == n
        scale = max(_peak(left), _peak(right))
        np.testing.assert_allclose(left, right, rtol=0, atol=1e-9 * scale)
    # the next derivative does jump (otherwise the spline would be a single polynomial)
    left, right, _ = _one_sided(pp, degree)
    assert _peak(left - right) > 1e-3 * _peak(left)


@pytest.mark.parametrize("degree", ["cubic", "quintic"])
def test_spline_interpolates_breakpoint_values(degree):
    n = 12
    law = _random_spline(degree, n, seed=5)
    values = law.breakpoint_values()
    assert values.shape == (n + 1,)
    assert values[0] == law.q_start and values[-1] == law.q_end
    np.testing.assert_array_equal(values[2:n - 1], law.q_red)
    q = law.evaluate(law.breakpoints())[0]
    np.testing.assert_allclose(q, values, rtol=0, atol=1e-14)


@pytest.mark.parametrize("n", [4, 7, 20])
def test_spline_free_parameter_count(n):
    for degree in (3, 5):
        law = BreakpointSpline.from_poly5(0.0, 1.0, 1.0, n, degree)
        assert law.n_free == n - 3 == law.q_red.size
        assert law.n == n and law.degree == degree


# Poly5 reproduction by splines through its breakpoint values, n = 10, measured
# max position error relative to the stroke: cubic 5.16e-4, quintic 2.15e-3.
# The quintic is worse: its zero end jerk cannot follow Poly5's end jerk
# 60 h/T^3, so the error converges only like (1/n)^3 (cubic: (1/n)^4).
POLY5_REPRODUCTION_BOUND = {3: 6e-4, 5: 2.5e-3}


@pytest.mark.parametrize("degree", [3, 5])
def test_spline_from_poly5_reproduces_poly5(degree):
    t = np.linspace(0.0, T, 20001)
    ref = Poly5(0.0, H, T).evaluate(t)[0]
    errors = {}
    for n in (10, 20):
        law = BreakpointSpline.from_poly5(0.0, H, T, n, degree)
        errors[n] = _peak(law.evaluate(t)[0] - ref) / H
        # breakpoints are sampled from Poly5
        np.testing.assert_allclose(law.q_red, Poly5(0.0, H, T).evaluate(law.breakpoints()[2:n - 1])[0],
                                   rtol=1e-15)
    assert errors[10] < POLY5_REPRODUCTION_BOUND[degree]
    assert errors[20] < errors[10] / 6.0  # converges at least like (1/n)^2.6


@pytest.mark.parametrize("degree", [3, 5])
def test_constant_segment_is_exact(degree):
    q = 0.7
    law = BreakpointSpline.from_poly5(q, q, 0.03, 9, degree)
    np.testing.assert_array_equal(law.q_red, q)
    t = np.linspace(0.0, 0.03, 501)
    qq, v, a, j = law.evaluate(t)
    np.testing.assert_allclose(qq, q, rtol=1e-14)
    for d, scale in ((v, 1 / 0.03), (a, 1 / 0.03**2), (j, 1 / 0.03**3)):
        np.testing.assert_allclose(d, 0.0, atol=1e-12 * scale)


@pytest.mark.parametrize("degree", [3, 5])
def test_spline_reproduces_itself_from_its_breakpoint_values(degree):
    """Any spline of the space is reproduced exactly: interpolation there is unique."""
    law = _random_spline(degree, 11, seed=7)
    again = BreakpointSpline(law.q_start, law.q_end, law.duration, 11, degree, law.breakpoint_values()[2:-2])
    t = np.linspace(0.0, law.duration, 777)
    for x, y in zip(law.evaluate(t), again.evaluate(t)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("degree", [3, 5])
@pytest.mark.parametrize("derivative", [0, 1, 2, 3])
def test_basis_matrix_is_exactly_linear(degree, derivative):
    law = _random_spline(degree, 10, seed=11)
    t = np.concatenate([[-0.01], np.linspace(0.0, law.duration, 333), [law.duration + 0.01]])
    B, b0 = law.basis_matrix(t, derivative=derivative)
    assert B.shape == (t.size, 7) and b0.shape == (t.size,)
    value = law.evaluate(t)[derivative]
    np.testing.assert_allclose(b0 + B @ law.q_red, value, rtol=0, atol=1e-12 * _peak(value))
    # B does not depend on q_red: another spline of the same family shares it
    other = law.with_q_red(np.zeros(7))
    B2, b02 = other.basis_matrix(t, derivative=derivative)
    np.testing.assert_array_equal(B, B2)
    np.testing.assert_array_equal(b0, b02)
    np.testing.assert_allclose(b02, other.evaluate(t)[derivative], rtol=0, atol=1e-12 * _peak(value))


def test_spline_is_immutable_and_with_q_red_copies():
    law = BreakpointSpline.from_poly5(0.0, H, T, 8, "cubic")
    with pytest.raises(ValueError):
        law.q_red[0] = 1.0
    with pytest.raises(AttributeError):
        law.n = 5
    new = law.with_q_red(np.arange(5.0))
    np.testing.assert_array_equal(new.q_red, np.arange(5.0))
    assert not np.array_equal(law.q_red, new.q_red)
    assert (new.q_start, new.q_end, new.duration, new.n, new.degree) == (0.0, H, T, 8, 3)


def test_spline_clamps_outside_segment():
    law = _random_spline(5, 6)
    q, v, a, j = law.evaluate(np.array([-1.0, 2.0]))
    np.testing.assert_array_equal(q, [law.q_start, law.q_end])
    for d in (v, a, j):
        np.testing.assert_array_equal(d, 0.0)


def test_spline_degree_names():
    assert spline_degree("cubic") == 3 and spline_degree("Quintic") == 5
    assert spline_degree(3) == 3 and spline_degree(np.int64(5)) == 5
    assert spline_name(3) == "cubic" and spline_name("quintic") == "quintic"
    law = BreakpointSpline.from_poly5(0.0, 1.0, 1.0, 6, "quintic")
    assert law.degree == 5 and law.kind == "quintic"


# ---------------------------------------------------------------------------
# bad input
# ---------------------------------------------------------------------------

@pytest.mark.parametrize(
    "build, fragment",
    [
        (lambda: BreakpointSpline(0, 1, 1, 3, 3, []), "n=3: need n > 3"),
        (lambda: BreakpointSpline(0, 1, 1, 2, 3, []), "n=2"),
        (lambda: BreakpointSpline(0, 1, 1, 6.5, 3, [0, 0, 0]), "n=6.5"),
        (lambda: BreakpointSpline(0, 1, 1, 6, "quartic", [0, 0, 0]),
         "spline 'quartic' unknown; allowed: cubic, quintic"),
        (lambda: BreakpointSpline(0, 1, 1, 6, 4, [0, 0, 0]), "spline degree 4 unknown"),
        (lambda: BreakpointSpline(0, 1, 1, 6, 3, [0, 0]), "q_red has 2 values"),
        (lambda: BreakpointSpline(0, 1, 1, 6, 3, [0, np.nan, 0]), "nan"),
        (lambda: BreakpointSpline(0, 1, 0.0, 6, 3, [0, 0, 0]), "duration=0.0"),
        (lambda: BreakpointSpline(0, np.inf, 1.0, 6, 3, [0, 0, 0]), "qn=inf"),
        (lambda: BreakpointSpline.from_poly5(0, 1, 1, 3, 5), "n=3"),
        (lambda: Poly5(0.0, 1.0, -0.1), "duration=-0.1"),
        (lambda: Poly5(float("nan"), 1.0, 0.1), "q0=nan"),
        (lambda: Poly5("a", 1.0, 0.1), "q0='a'"),
        (lambda: Dwell(0.0, 0.0), "duration=0.0"),
        (lambda: spline_degree(True), "True"),
        (lambda: Poly5(0, 1, 1).evaluate([0.0, np.nan]), "finite"),
        (lambda: BreakpointSpline.from_poly5(0, 1, 1, 6, 3).basis_matrix([0.0], derivative=4), "derivative=4"),
    ],
)
def test_bad_input_raises_law_error(build, fragment):
    with pytest.raises(LawError) as info:
        build()
    message = str(info.value)
    assert fragment in message
    assert "\n" not in message
    assert isinstance(info.value, PrototypeError)


# ---------------------------------------------------------------------------
# dictionaries / JSON
# ---------------------------------------------------------------------------

@pytest.mark.parametrize(
    "law",
    [
        Poly5(0.1, -0.4, 0.07),
        Dwell(0.3, 0.01),
        _random_spline(3, 9, seed=1),
        _random_spline(5, 14, seed=2),
    ],
    ids=["poly5", "dwell", "cubic", "quintic"],
)
def test_json_round_trip_gives_identical_samples(law):
    d = law.to_dict()
    assert d["type"] in ("poly5", "dwell", "spline")
    again = law_from_dict(json.loads(json.dumps(d)))
    assert type(again) is type(law) and again == law and hash(again) == hash(law)
    t = np.linspace(-0.01, law.duration + 0.01, 1001)
    for x, y in zip(law.evaluate(t), again.evaluate(t)):
        np.testing.assert_array_equal(x, y)


def test_spline_dict_contents_and_degree_names():
    law = _random_spline(5, 7)
    d = law.to_dict()
    assert set(d) == {"type", "degree", "n", "q_red", "q0", "qn", "duration"}
    assert d["degree"] == 5 and d["n"] == 7 and len(d["q_red"]) == 4
    d["degree"] = "quintic"
    assert law_from_dict(d) == law


@pytest.mark.parametrize(
    "d, fragment",
    [
        ({"type": "poly7", "q0": 0, "qn": 1, "duration": 1}, "law type 'poly7' unknown; allowed: dwell, poly5, spline"),
        ({"q0": 0, "qn": 1, "duration": 1}, "no 'type' key"),
        ({"type": "poly5", "q0": 0, "qn": 1}, "missing key(s) duration"),
        ({"type": "poly5", "q0": 0, "qn": 1, "duration": 1, "T": 1}, "unknown key(s) T"),
        ({"type": "dwell", "q": "x", "duration": 1}, "q='x'"),
        ({"type": "spline", "degree": "quartic", "n": 6, "q0": 0, "qn": 1, "duration": 1, "q_red": [0, 0, 0]},
         "spline 'quartic' unknown"),
        ({"type": "spline", "degree": 3, "n": 6, "q0": 0, "qn": 1, "duration": 1, "q_red": "abc"},
         "q_red='abc'"),
        ({"type": "spline", "degree": 3, "n": 6, "q0": 0, "qn": 1, "duration": 1, "q_red": [0, None, 0]},
         "q_red[1]=None"),
        ([1, 2], "mapping"),
    ],
)
def test_law_from_dict_rejects_bad_dicts(d, fragment):
    with pytest.raises(LawError, match=None) as info:
        law_from_dict(d)
    assert fragment in str(info.value)


def test_all_laws_are_laws():
    for law in (Poly5(0, 1, 1), Dwell(0, 1), BreakpointSpline.from_poly5(0, 1, 1, 5, 3)):
        assert isinstance(law, Law)


def test_laws_pickle_and_copy():
    import copy
    import pickle

    for law in (Poly5(0, 1, 1), Dwell(0.5, 1), _random_spline(5, 8)):
        assert pickle.loads(pickle.dumps(law)) == law
        assert copy.deepcopy(law) == law
