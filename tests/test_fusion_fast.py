"""The fast UKF (no filterpy) against the filterpy reference: the stress runs of engine/stress.py with and
without sonar, the fallback square roots, the estimator option, and what the fast path imports."""

import subprocess
import sys

import numpy as np
import pytest

import dnpl.fusion.estimators as estimators
from dnpl.engine.stress import stress
from dnpl.fusion.estimators import FastUkfEstimator, UkfEstimator, make_estimator
from dnpl.fusion.ranges import RangeModel
from dnpl.readings import EncoderReading, ImuReading
from dnpl.rover.robot import EFFECTIVE_TRACK_M
from dnpl.rover.scene import default_scene
from dnpl.rover.sensors import noise_from_table

TOL = 1e-10  # relative: |Δx| / max|x| and |ΔP| / max|P|, after every control cycle


def relative(a, b) -> float:
    """max |a − b| over max |b| (the max-norm relative difference of two vectors or matrices)."""
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def twin_stress(runs: int, seconds: float, seed: int, sonar: bool):
    """engine/stress.py's runs with the reference estimator, and the fast one fed the same readings beside it:
    (stress stats, {worst relative differences of x and P, cycles compared, the fast filters' fallbacks})."""
    worst = {"x": 0.0, "P": 0.0, "jitter": 0, "eigen": 0, "cycles": 0}
    fast_filters = []

    class Twin(UkfEstimator):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            self.fast = FastUkfEstimator(*a, **kw)
            fast_filters.append(self.fast.ukf)

        def process(self, readings):
            readings = list(readings)
            super().process(readings)
            self.fast.process(readings)
            ref, fast = self.ukf, self.fast.ukf
            worst["x"] = max(worst["x"], relative(fast.x, ref.x))
            worst["P"] = max(worst["P"], relative(fast.P, ref.P))
            worst["cycles"] += 1
            assert self.fast.range_counts == self.range_counts and self.fast.time_s == self.time_s

    original = estimators.UkfEstimator
    estimators.UkfEstimator = Twin
    try:
        st = stress(runs, seconds, seed, sonar=sonar)
    finally:
        estimators.UkfEstimator = original
    worst["jitter"] = sum(f.sqrt.jitter_count for f in fast_filters)
    worst["eigen"] = sum(f.sqrt.eigen_count for f in fast_filters)
    return st, worst


@pytest.mark.parametrize("sonar", [False, True], ids=["encoders+imu", "sonar"])
def test_fast_equals_filterpy_on_the_stress_runs(sonar):
    runs = 15 if sonar else 30
    st, worst = twin_stress(runs, 2.0, seed=11, sonar=sonar)
    assert st.failures == 0 and worst["cycles"] == runs * 20  # 2 s of 0.1 s cycles
    assert worst["x"] <= TOL and worst["P"] <= TOL, worst
    assert (worst["jitter"], worst["eigen"]) == (st.jitter, st.eigen)
    if sonar:
        assert st.accepted > 200 and st.rejected > 0


@pytest.mark.slow
def test_fast_equals_filterpy_on_a_thousand_stress_runs():
    for sonar in (False, True):
        st, worst = twin_stress(1000, 2.0, seed=12, sonar=sonar)
        assert st.failures == 0 and worst["x"] <= TOL and worst["P"] <= TOL, worst
        assert (worst["jitter"], worst["eigen"]) == (st.jitter, st.eigen)


def fed_pair(P0):
    """The reference and the fast estimator with the same (near-singular) covariance, fed the same readings."""
    noise = noise_from_table()
    pair = [cls((0.0, 0.0, 0.0), noise, EFFECTIVE_TRACK_M) for cls in (UkfEstimator, FastUkfEstimator)]
    for est in pair:
        est.ukf.P = P0.copy()
        est.ukf._fresh = False
    readings = [ImuReading(0.02, 0.1, 0.05), ImuReading(0.04, 0.1, 0.05), EncoderReading(0.04, 0.02, 0.03)]
    for est in pair:
        for r in readings:
            est.process([r])
    return pair


def test_the_fallback_roots_trigger_on_the_same_inputs():
    g = np.random.default_rng(4)
    v = g.standard_normal(7)
    singular = np.outer(v, v) * 1e-4  # rank 1: Cholesky fails, jitter rescues it
    ref, fast = fed_pair(singular)
    assert ref.ukf.sqrt.jitter_count > 0
    assert (fast.ukf.sqrt.jitter_count, fast.ukf.sqrt.eigen_count) == (
        ref.ukf.sqrt.jitter_count,
        ref.ukf.sqrt.eigen_count,
    )
    assert relative(fast.ukf.x, ref.ukf.x) <= TOL and relative(fast.ukf.P, ref.ukf.P) <= TOL
    indefinite = np.diag([1e-4, 1e-4, 1e-4, -1e-2, 1e-4, 1e-2, 1e-5])  # a negative eigenvalue: the eigen root
    ref, fast = fed_pair(indefinite)
    assert ref.ukf.sqrt.eigen_count > 0 and fast.ukf.sqrt.eigen_count == ref.ukf.sqrt.eigen_count
    assert relative(fast.ukf.x, ref.ukf.x) <= TOL


def test_make_estimator_picks_the_filter():
    noise = noise_from_table()
    assert type(make_estimator((0, 0, 0), noise, EFFECTIVE_TRACK_M)) is FastUkfEstimator
    assert type(make_estimator((0, 0, 0), noise, EFFECTIVE_TRACK_M, filter="filterpy")) is UkfEstimator
    scene = default_scene()
    model = RangeModel(scene.segments(), __import__("dnpl.rover.sonar", fromlist=["P3AT_SONAR"]).P3AT_SONAR)
    est = make_estimator(scene.start, noise, EFFECTIVE_TRACK_M, ranges=model)
    assert est.ranges is model and est.ukf.P[0, 0] == pytest.approx(model.start_sigma_m**2)
    with pytest.raises(ValueError, match="filter must be one of"):
        make_estimator((0, 0, 0), noise, EFFECTIVE_TRACK_M, filter="scipy")


def test_the_fast_filters_import_neither_filterpy_nor_scipy():
    code = (
        "import sys\n"
        "from dnpl.fusion.estimators import make_estimator\n"
        "import dnpl.fusion.batch\n"
        "from dnpl.readings import ImuReading, SensorNoise\n"
        "e = make_estimator((0, 0, 0), SensorNoise(0.04, 0.5, 0.013), 0.588)\n"
        "e.process([ImuReading(0.02, 0.1, 0.01)])\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('filterpy', 'scipy'))\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_wrap_takes_the_fast_path_with_the_remainders_bits():
    """`wrap` skips numpy's remainder when every π − a is in [0, 2π): the same bits as the remainder, at the edges
    of that range and off them, on arrays large enough for the fast path and scalars."""
    from dnpl.fusion.model import _WRAP_FAST_MIN, wrap

    def reference(a):
        return np.pi - np.mod(np.pi - a, 2.0 * np.pi)

    rng = np.random.default_rng(24)
    edges = np.array([np.pi, -np.pi, 0.0, -0.0, np.nextafter(np.pi, 0), np.nextafter(-np.pi, 0)])
    edges = np.concatenate([edges, np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf), [1e-300, -1e-300]])
    for a in (rng.uniform(-np.pi, np.pi, 4000), rng.normal(0, 1e-3, 4000), rng.uniform(-20, 20, 4000), edges):
        a = np.resize(a, max(len(a), _WRAP_FAST_MIN))
        assert wrap(a).tobytes() == reference(a).tobytes()
        for x in a[:50].tolist():
            assert np.float64(wrap(x)).tobytes() == np.float64(reference(x)).tobytes()
    with np.errstate(invalid="ignore"):
        a = np.full(_WRAP_FAST_MIN, np.nan)
        a[0] = 0.5
        assert np.isnan(wrap(a)[1:]).all() and wrap(a)[0] == reference(a)[0]
