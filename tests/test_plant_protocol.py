"""The plant protocol: closed-loop stability check, disturbance entries, the test stage, builders."""
import numpy as np
import pytest

from benchmark.algorithms.base import Algorithm
from benchmark.errors import ConfigError, ModelError, UnknownNameError
from benchmark.lti import DiscreteTF
from benchmark.plant import Plant, WhiteNoise, closed_loop_poles
from benchmark.plants.rigid_body import lead_controller_tf, rigid_body_tf
from benchmark.registry import load_plant, plant_builder_names, plant_names
from benchmark.simulate import LoopInputs, loop_inputs, open_loop, simulate

FS = 2500.0


def double_integrator(delay=0):
    return rigid_body_tf(1.0, 0.0, [], FS, delay, "G")


def stage(controller=None, **kw) -> Plant:
    g = double_integrator()
    c = lead_controller_tf(1.0, 30.0, 6.0, FS) if controller is None else controller
    kw.setdefault("disturbance_entry", "input")
    kw.setdefault("band_hz", (20.0, 90.0))
    return Plant("stage", FS, g, None, g, c, WhiteNoise(0.0), **kw)


def test_zoh_double_integrator_is_exact():
    g = double_integrator()
    t = 1 / FS
    # G(z) = T^2/2 z^-1 (1 + z^-1) / (1 - z^-1)^2
    # (scipy.signal.cont2discrete: a matrix exponential, accurate to about 1e-9 relative here)
    np.testing.assert_allclose(g.b, [0.0, t * t / 2, t * t / 2], rtol=1e-8, atol=1e-20)
    np.testing.assert_allclose(g.a, [1.0, -2.0, 1.0], rtol=1e-12)
    np.testing.assert_allclose(np.abs(g.poles), [1.0, 1.0], atol=1e-6)


def test_closed_loop_poles_match_the_loop():
    # G = 0.5 z^-1 / (1 - z^-1) (integrator), C = 1: y = 0.5 z^-1 /(1 - 0.5 z^-1): pole 0.5
    g = DiscreteTF([0.0, 0.5], [1.0, -1.0], FS)
    c = DiscreteTF([1.0], [1.0], FS)
    np.testing.assert_allclose(closed_loop_poles(g, c), [0.5], atol=1e-12)
    zero = DiscreteTF([0.0], [1.0], FS)
    np.testing.assert_allclose(np.sort(np.abs(closed_loop_poles(g, zero))), [1.0], atol=1e-12)


def test_integrating_plant_accepted_when_the_loop_is_stable():
    p = stage()
    assert np.max(np.abs(closed_loop_poles(p.secondary, p.controller))) < 0.99
    assert p.search_band_hz == (20.0, 90.0)   # defaults to the band


def test_unstable_closed_loop_names_plant_and_poles():
    zero = DiscreteTF([0.0], [1.0], FS)
    with pytest.raises(ModelError, match=r"plant stage: the closed loop .* unstable \(2 pole\(s\) with "
                                         r"\|z\| >= 1: 1\.000000 at 0 Hz, 1\.000000 at 0 Hz\)"):
        stage(controller=zero)


def test_plant_rejects_bad_declarations():
    with pytest.raises(ModelError, match="primary path W is needed"):
        stage(disturbance_entry="primary")
    with pytest.raises(ModelError, match="disturbance_entry must be one of primary, input, output"):
        stage(disturbance_entry="side")
    with pytest.raises(ModelError, match="band_hz must satisfy"):
        stage(band_hz=(20.0, 2000.0))


def test_input_disturbance_is_applied_inside_the_loop():
    """y = G sat(u + d): with the loop closed, y = G/(1 + G C) d exactly (no saturation)."""
    p = stage()
    n = 5000
    k = np.arange(n)
    d = np.where(k >= 500, np.sin(2 * np.pi * 40.0 * k / FS), 0.0)
    inputs = loop_inputs(p, d, np.zeros(n))
    assert inputs.d_in is not None and not np.any(inputs.y_ext)
    y = open_loop(p, inputs)
    # reference: the closed-loop transfer function G/(1 + GC) filtered directly
    g, c = p.secondary, p.controller
    num = np.convolve(g.b, c.a)
    den = np.polyadd(np.convolve(g.a, c.a)[::-1], np.convolve(g.b, c.b)[::-1])[::-1]
    ref = DiscreteTF(num, den, FS).filter(d)
    np.testing.assert_allclose(y, ref, rtol=1e-9, atol=1e-12 * np.max(np.abs(ref)))
    # in steady state the 40 Hz amplitude is |G/(1+GC)| at 40 Hz
    h = abs(g.freq_response([40.0])[0] / (1 + g.freq_response([40.0])[0] * c.freq_response([40.0])[0]))
    assert np.max(np.abs(y[-1250:])) == pytest.approx(h, rel=2e-3)


def test_input_saturation_acts_on_u_plus_d():
    p = stage(input_limit=0.5)
    n = 3000
    d = np.full(n, 2.0)   # a constant force beyond the limit: the plant input is clipped to 0.5
    y = simulate(p, _Zero(), LoopInputs(np.zeros(n), d), raise_on_divergence=False)
    assert np.all(np.abs(y.u) <= 0.5)


class _Zero(Algorithm):
    name = "zero-test"
    summary = "tests"
    defaults = {}

    def reset(self, context):
        self.context = context

    def step(self, k, y, u_prev):
        return 0.0


class _NeedsModel(_Zero):
    name = "needs-model-test"
    requires_nominal = True


def test_algorithm_needing_a_model_on_a_plant_without_one():
    p = Plant("blind", FS, double_integrator(), None, None,
                                                 lead_controller_tf(1.0, 30.0, 6.0, FS), WhiteNoise(0.0),
                                                 disturbance_entry="output", band_hz=(20.0, 90.0))
    with pytest.raises(ConfigError, match="nominal model of the control path, which plant blind does not give"):
        simulate(p, _NeedsModel(), np.zeros(100))
    simulate(p, _Zero(), np.zeros(100))   # an algorithm that needs none runs


def test_loop_context_carries_the_declared_bands():
    p = load_plant("test-stage")
    ctx = p.loop_context(1000, 3, log_interval=7)
    assert ctx.band_hz == (20.0, 90.0) and ctx.search_band_hz == (15.0, 110.0)
    assert ctx.log_interval == 7 and ctx.n_log == 143 and ctx.dt == 1 / 2500 and ctx.plant == "test-stage"


def test_registered_builders_and_plants():
    assert {"gipsa", "rigid_body"} <= set(plant_builder_names())
    assert {"gipsa-active-suspension", "test-stage"} <= set(plant_names())
    with pytest.raises(UnknownNameError, match="unknown plant 'nope'; known: .*test-stage"):
        load_plant("nope")


def test_test_stage_plant_file():
    p = load_plant("test-stage")
    assert p.fs == 2500.0 and p.disturbance_entry == "input" and p.primary is None
    assert p.output_unit == "m" and p.table_unit == "nm" and p.output_scale == 1e9
    assert p.nominal is p.secondary and not p.controller.is_zero
    assert abs(p.secondary.freq_response([0.0])[0]) > 1e6   # integrating: huge DC gain
    lp = p.secondary.freq_response([30.0]) * p.controller.freq_response([30.0])
    assert abs(lp[0]) == pytest.approx(1.0, rel=0.02)          # crossover where the file says
