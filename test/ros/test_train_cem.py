"""examples/train_cem.py, run as a user runs it: it learns, and ROS scores it the same."""

import os
import re
import subprocess
import sys

SOURCE = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def test_the_example_trains_on_the_vector_env_and_scores_the_same_over_ros(tmp_path):
    done = subprocess.run(
        [sys.executable, os.path.join(SOURCE, 'examples', 'train_cem.py'), '--generations',
         '3', '--population', '12', '--output', str(tmp_path)],
        capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    bests = [float(v) for v in re.findall(r'best so far (\S+),', done.stdout)]
    assert len(bests) == 3 and bests == sorted(bests) and bests[-1] > 0.0
    local = re.search(r'in process: RealAIGym v2 score (\S+)', done.stdout).group(1)
    assert f'over ROS: RealAIGym v2 score {local} (the same)' in done.stdout
    # The policy's own arithmetic runs on (12, 4) and (1, 4) arrays: equal to round-off.
    assert abs(float(local) - bests[-1]) < 1e-6, 'the best candidate, as the vector env scored'
    assert (tmp_path / 'cem.png').stat().st_size > 10_000
