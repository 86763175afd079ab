"""Our MCAP bags pass rerun's structural and timeline check (`rerun mcap check`)."""

from pathlib import Path
import subprocess
import sys

from cdpr_bringup.bench_analysis import synthesize_bag

RERUN = str(Path(sys.executable).parent / 'rerun')


def test_written_bag_passes_rerun_mcap_check(tmp_path):
    synthesize_bag(tmp_path / 'bag', duration_s=1.0, extras=True)
    (mcap,) = (tmp_path / 'bag').glob('*.mcap')
    result = subprocess.run([RERUN, 'mcap', 'check', str(mcap)], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = [line for line in result.stdout.splitlines() if '/cdpr/' in line]
    assert rows and all(line.split()[0] == 'ok' for line in rows), result.stdout
