"""Golden files: the canonically printed reduced M, C, K of every stdlib model and state.

Regenerate with ``pytest --update-golden`` and review the diff; never edit them by hand.
"""

from __future__ import annotations

import pytest

import ptmc
from ptmc.compiler.printing import golden_text

from support import GOLDEN, STDLIB

CASES = [(path, state) for path in sorted(STDLIB.glob("*.ptm"))
         for state in ptmc.load(str(path)).states]


@pytest.mark.parametrize(("path", "state"), CASES,
                         ids=[f"{p.stem}-{s}" for p, s in CASES])
def test_golden_matrices(path, state, update_golden):
    model = ptmc.load(str(path))
    text = golden_text(model.system, model.reduced(state))
    golden = GOLDEN / f"{path.stem}__{state}.txt"
    if update_golden:
        golden.write_text(text)
        return
    assert golden.exists(), f"no golden file {golden.name}: run pytest --update-golden"
    assert text == golden.read_text()


def test_every_golden_file_has_a_model():
    expected = {f"{p.stem}__{s}.txt" for p, s in CASES}
    assert {g.name for g in GOLDEN.glob("*.txt")} == expected
