"""Seeded mutation fuzzing of ``ptmc.load`` (the generator is tests/fuzzing.py).

A fixed seed and a few hundred mutated models per run, in worker processes with a time limit
per case: every outcome must be a success, a :class:`ptmc.ModelError` whose diagnostics are
all located, or a :class:`ptmc.UsageError`. A traceback, an unlocated error or a case over
the limit fails the test, printing the mutated model. ``bench/fuzz_models.py`` runs the same
generator for many more cases.
"""

from __future__ import annotations

import fuzzing

SEED = 20_240_611
CASES = 300
CASE_TIMEOUT = 5.0  # [s]
WORKERS = 2


def test_mutated_models_give_a_result_or_a_located_error():
    outcomes = fuzzing.run_cases(fuzzing.generate(SEED, CASES), workers=WORKERS,
                                 timeout=CASE_TIMEOUT)
    assert len(outcomes) == CASES
    failures = [o for o in outcomes if o.kind not in fuzzing.GOOD]
    assert not failures, f"{len(failures)} of {CASES} cases failed:\n\n" + "\n\n".join(
        fuzzing.describe(o) for o in failures[:10])


def test_generator_is_deterministic():
    assert fuzzing.generate(SEED, 50) == fuzzing.generate(SEED, 50)
    assert fuzzing.generate(SEED, 50) != fuzzing.generate(SEED + 1, 50)
