"""Test helpers that stand for peers we did not write (tests/peers) are importable from
every test module."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).with_name("peers")))
