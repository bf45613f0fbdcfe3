"""examples/rank_from_numpy.py runs and says what a handover of a hot mug should: hold it by
the base, leave the handle to the receiver."""
import subprocess
import sys

from conftest import SOURCE_DIR


def test_rank_from_numpy_example():
    out = subprocess.run([sys.executable, str(SOURCE_DIR / "examples" / "rank_from_numpy.py")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0].endswith("best base"), out.stdout
    assert lines[1].split()[:2] == ["1.", "base"]
    assert lines[-1].startswith("why: support (ceramic) on a hot mug for handover")
