"""The README's examples run (examples/ are smoke tests)."""

import subprocess
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def test_quickstart_runs_and_places_the_cup_on_the_box():
    # a deprecated name in the example would be an error
    out = subprocess.run([sys.executable, "-W", "error::DeprecationWarning",
                          str(EXAMPLES / "quickstart.py")], check=True,
                         capture_output=True, text=True, timeout=600).stdout
    assert "place-on     frame C1" in out
    assert "recognised as 'place-on' with reference 'box'" in out
    assert "via frame 30 at [200. 120.]" in out
