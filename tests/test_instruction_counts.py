"""benchmarks/instructions.py reads callgrind's profile as callgrind writes it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def instructions(monkeypatch: pytest.MonkeyPatch):
    """benchmarks/instructions.py as ``python benchmarks/instructions.py`` loads it: its
    folder first on the path, where its sibling ``worktrees`` lies."""
    monkeypatch.syspath_prepend(str(ROOT / "benchmarks"))
    spec = importlib.util.spec_from_file_location(
        "instructions", ROOT / "benchmarks" / "instructions.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# callgrind's format with --dump-instr=yes: "address line cost" lines, addresses absolute or
# relative to the line before ("+3", "-2", "*" the same), function names given once by id, and
# after a "calls=" line the cost of the call itself (inclusive: not the caller's own).
PROFILE = """\
# callgrind format
positions: instr line
events: Ir
ob=(1) ???
fn=(1) 0x0000000000001000
0x1000 0 5
+4 0 7
calls=2 0x9000 0
* 0 1000
+2 0 3
fn=(2) __pyx_f_5numpy_6random_6_pcg64_pcg64_double
0x9000 0 11
+1 0 13
fn=(1)
0x1010 0 17
-16 0 19
fn=(3) elsewhere
0x5000 0 23
"""


@pytest.fixture
def profile(tmp_path: Path) -> Path:
    written = tmp_path / "callgrind.out"
    written.write_text(PROFILE)
    return written


def test_the_compiled_range_and_the_bit_generator_are_counted_apart(instructions, profile) -> None:
    compiled, bits = instructions.counted(profile, 0x1000, 0x2000)
    # 0x1000: 5 + 19, 0x1004: 7, 0x1006: 3, 0x1010: 17; the call's 1000 is the callee's
    assert compiled == 5 + 7 + 3 + 17 + 19
    assert bits == 11 + 13


def test_an_address_outside_the_range_is_not_the_compiled_code(instructions, profile) -> None:
    compiled, _ = instructions.counted(profile, 0x1001, 0x1010)
    assert compiled == 7 + 3
