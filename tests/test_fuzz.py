"""Fuzzing with Hypothesis (issue 12): whatever a user feeds biped_pin, it answers with a valid
result or a named error, never a NaN, another exception type, a traceback or a lost file.

The CI profile ``biped_pin-ci`` (``tests/conftest.py``) runs a few hundred examples in all,
derandomised so that CI is reproducible; ``scripts/fuzz.py`` runs the same cases >= 10,000
times. The strategies and checkers are in ``tests/fuzz_cases.py``.
"""

from __future__ import annotations

import fuzz_cases as cases
from hypothesis import given, settings
from hypothesis import strategies as st

ANGLES = st.floats(-3.0, 3.0)


@settings(max_examples=100)
@given(cases.design_dicts(), ANGLES, st.floats(-2.2, -1.0), st.tuples(st.floats(-8, 8), st.floats(-4, 4)))
def test_random_designs_pass_the_physics_checks_or_name_the_field(data, crank_angle, theta, rates):
    cases.check_design_pipeline(data, crank_angle, theta, rates)


@settings(max_examples=100)
@given(cases.gait_dicts())
def test_random_gaits_are_valid_or_a_named_error(data):
    cases.check_gait(data)


@settings(max_examples=200)
@given(cases.mutations())
def test_mutated_design_gait_and_target_files_are_valid_or_a_named_error(mutation):
    cases.check_file(*mutation)


@settings(max_examples=80)
@given(cases.argvs())
def test_random_command_lines_exit_0_1_or_2_without_traceback_or_leftovers(case):
    command, argv, _ = case
    cases.check_cli(command, argv)


@settings(max_examples=60)
@given(cases.spec_texts())
def test_random_sweep_specs_are_valid_or_one_line_and_write_nothing_outside_out(text):
    cases.check_spec(text)


def test_the_spec_fuzz_cases_reach_both_outcomes():
    before = dict(cases.OUTCOMES.get("sweep spec", {}))

    @settings(max_examples=40)
    @given(cases.spec_texts())
    def sample(text):
        cases.check_spec(text)

    sample()
    counts = {k: v - before.get(k, 0) for k, v in cases.OUTCOMES["sweep spec"].items()}
    assert counts.get("valid", 0) > 0 and counts.get("named error", 0) > 0, counts


def test_the_fuzz_cases_reach_both_outcomes():
    # Each family must produce accepted inputs and errors alike (else it tests one side only).
    before = {family: dict(counts) for family, counts in cases.OUTCOMES.items()}

    @settings(max_examples=40)
    @given(cases.design_dicts(), cases.gait_dicts(), cases.argvs())
    def sample(design, gait, argv):
        cases.check_design_pipeline(design, 2.0, -1.6, (0.0, 0.0))
        cases.check_gait(gait)
        cases.check_cli(argv[0], argv[1])

    sample()
    for family in ("design", "gait", "cli"):
        counts = {k: v - before.get(family, {}).get(k, 0) for k, v in cases.OUTCOMES[family].items()}
        assert counts.get("valid", 0) > 0 and sum(counts.values()) > counts.get("valid", 0), (family, counts)
