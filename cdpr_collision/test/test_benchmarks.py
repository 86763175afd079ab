import math

from cdpr_collision import benchmarks


def test_run_returns_finite_figures():
    figures = benchmarks.run()
    for key in ('collision_step_us_p50', 'collision_step_us_p99',
                'synthetic_identification_composite_abs_noise_0n',
                'synthetic_identification_max_dtau_noise_0n'):
        assert math.isfinite(figures[key]) and figures[key] > 0.0
    assert figures['collision_step_us_p99'] >= figures['collision_step_us_p50']


def test_one_simulated_contact_is_detected_after_it_starts():
    result = benchmarks._simulated_contact(0, 0, (0.0, 0.05))
    assert 1 <= result['cable'] <= 8
    at_detection, windowed = result['identified']
    for event in (at_detection, windowed):
        assert event is not None and event['t'] > result['start']
        for rule in ('abs', 'signed', 'max_dtau'):
            assert 1 <= benchmarks._answer(event, rule) <= 8
    assert windowed['t'] >= at_detection['t'] + 0.05 - 1e-9
