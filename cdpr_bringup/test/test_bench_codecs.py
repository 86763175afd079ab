"""The codec benchmark times every hand-written codec and the library path it replaces."""

from cdpr_bringup import bench_codecs


def test_codec_benchmark_returns_a_codec_and_a_library_figure_per_case():
    figures = bench_codecs.run(iterations=5, messages=20, repeats=1)
    cases = {name[:-len('_codec_us')] for name in figures if name.endswith('_codec_us')}
    assert {'joint_state_decode', 'pose_encode', 'residuals_decode',
            'management_encode_repeat'} <= cases
    assert all(f'{case}_rclpy_us' in figures for case in cases)
    for topic in ('joint_state', 'pose'):
        assert {f'bag_{topic}_arrays_us', f'bag_{topic}_typestore_us'} <= set(figures)
    assert all(value > 0 for value in figures.values())
