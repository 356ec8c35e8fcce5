import numpy as np
import pytest

from fourwia_model.tire import TireModel, load_tire_model

FZ = 1913.0


@pytest.fixture(scope='module')
def tire():
    return load_tire_model()


def test_yaml_loads_defaults(tire):
    ref = TireModel()
    assert tire.slip_stiffness_per_fz == pytest.approx(ref.slip_stiffness_per_fz)
    assert tire.cornering_stiffness_per_fz == pytest.approx(ref.cornering_stiffness_per_fz)


def test_fig2_peak_rises_with_mu_and_curves_merge_at_small_slip(tire):
    s = np.linspace(0.0, 0.5, 2001)
    mus = [0.2, 0.4, 0.6, 0.8, 1.0]
    curves = [tire.fx_pure(s, FZ, mu) / FZ for mu in mus]
    peaks = [c.max() for c in curves]
    assert all(b > a for a, b in zip(peaks, peaks[1:]))
    for mu, pk in zip(mus, peaks):
        assert pk == pytest.approx(mu, rel=1e-3)  # D = mu * Fz
    # at small slip the normalised curves nearly coincide (within 3 % between mu 0.4 and 1.0)
    small = tire.fx_pure(np.array([0.002, 0.004]), FZ, np.array([[0.4], [1.0]])) / FZ
    assert np.all(np.abs(small[0] - small[1]) / small[1] < 0.03)
    # ... while at 10 % slip they are far apart
    big = [tire.fx_pure(0.1, FZ, mu) / FZ for mu in (0.4, 1.0)]
    assert big[1] - big[0] > 0.4


def test_initial_slope_independent_of_mu(tire):
    h = 1e-6
    slopes = [tire.fx_pure(h, FZ, mu) / h for mu in (0.3, 0.5, 0.8, 1.0)]
    assert np.allclose(slopes, tire.slip_stiffness_n(FZ), rtol=1e-4)
    c_alpha = [-tire.fy_pure(h, FZ, mu) / h for mu in (0.3, 0.8)]
    assert np.allclose(c_alpha, tire.cornering_stiffness_n_per_rad(FZ), rtol=1e-4)


def test_signs_and_symmetry(tire):
    assert tire.fx_pure(0.05, FZ, 0.8) > 0.0
    assert tire.fx_pure(-0.05, FZ, 0.8) == pytest.approx(-tire.fx_pure(0.05, FZ, 0.8))
    assert tire.fy_pure(0.05, FZ, 0.8) < 0.0  # ISO: the force opposes the slip angle
    assert tire.fy_pure(-0.05, FZ, 0.8) == pytest.approx(-tire.fy_pure(0.05, FZ, 0.8))
    assert tire.forces(0.0, 0.0, FZ, 0.8) == (0.0, 0.0)
    assert tire.forces(0.1, 0.1, 0.0, 0.8) == (0.0, 0.0)


def test_friction_ellipse_never_exceeded(tire):
    rng = np.random.default_rng(3)
    n = 20000
    s = rng.uniform(-1.0, 1.0, n) * rng.choice([0.01, 0.1, 1.0], n)
    a = rng.uniform(-0.6, 0.6, n) * rng.choice([0.01, 0.1, 1.0], n)
    fz = rng.uniform(0.0, 5000.0, n)
    mu = rng.uniform(0.0, 1.2, n)
    fx, fy = tire.forces(s, a, fz, mu)
    lim = np.maximum(mu * fz, 1e-12)
    assert np.all((fx / lim) ** 2 + (fy / lim) ** 2 <= 1.0 + 1e-9)
    # combined slip reduces each component against pure slip
    fx0 = tire.fx_pure(s, fz, mu)
    assert np.all(np.abs(fx) <= np.abs(fx0) + 1e-9)


def test_scalar_path_matches_vector_path(tire):
    rng = np.random.default_rng(5)
    for _ in range(200):
        s, a = rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3)
        fz, mu = rng.uniform(100, 4000), rng.uniform(0.0, 1.1)
        fx, fy = tire.forces(s, a, fz, mu)
        fxs, fys = tire.forces_scalar(s, a, fz, mu)
        assert fxs == pytest.approx(fx, rel=1e-12, abs=1e-9)
        assert fys == pytest.approx(fy, rel=1e-12, abs=1e-9)


def test_dfx_dmu_positive_and_correct(tire):
    s = np.array([0.001, 0.01, 0.05, 0.1, 0.3, 1.0])
    for alpha in (0.0, 0.05):
        for mu in (0.0, 0.1, 0.4, 0.8, 1.0):
            d = tire.dfx_dmu(s, alpha, FZ, mu)
            assert np.all(d > 0.0), (alpha, mu, d)
    h = 1e-3
    fd = (tire.forces(0.05, 0.02, FZ, 0.6 + h)[0]
          - tire.forces(0.05, 0.02, FZ, 0.6 - h)[0]) / (2 * h)
    assert tire.dfx_dmu(0.05, 0.02, FZ, 0.6) == pytest.approx(fd, rel=1e-4)
    assert tire.dfx_dmu(-0.05, 0.0, FZ, 0.6) < 0.0


def test_array_shapes(tire):
    fx, fy = tire.forces(np.full(4, 0.02), np.zeros(4), np.full(4, FZ), 0.8)
    assert fx.shape == (4,) and fy.shape == (4,)
    assert isinstance(tire.fx_pure(0.02, FZ, 0.8), float)


@pytest.mark.parametrize('args', [(np.nan, 0.0, FZ, 0.8), (0.1, 0.0, FZ, -0.1),
                                  (0.1, np.inf, FZ, 0.8), (np.zeros(3), 0.0, np.zeros(4), 0.8)])
def test_bad_input_raises(tire, args):
    with pytest.raises(ValueError):
        tire.forces(*args)


@pytest.mark.parametrize('kw', [{'c_long': 2.5}, {'b_lat': -1.0}, {'e_long': 1.5},
                                {'mu_ref': float('nan')}])
def test_bad_coefficients_raise(kw):
    with pytest.raises(ValueError):
        TireModel(**kw)
