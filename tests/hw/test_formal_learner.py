"""Formal proofs of the learner's invariants (famnn.hw.proofs_learner): each proved by k-induction
on small configurations, and each made to fail, from reset, by its mutation (docs/formal.md).

The shipped widths (n = 10, M = 5, capacity 16 and 64) run under ``make formal``.
"""

from pathlib import Path

import pytest

from famnn.hw import formal, proofs_learner
from famnn.model.core.fixedpoint import FixedSpec

# (n, M, capacity, P, epsilon): P = 1 and 2, a P that does not divide the capacity (an unused
# lane), and step 0 (the learner's extra comparator against the last candidate tried)
CONFIGS = {
    "n2_M2_C2_P1": (2, 2, 2, 1, 0.01),
    "n2_M2_C4_P2": (2, 2, 4, 2, 0.01),
    "n4_M2_C3_P2_step0": (4, 2, 3, 2, 0.0),
}
INDUCTION_DEPTH = 2  # one clock of history: the properties close by 2-induction
MUTATION_CONFIG = "n2_M2_C4_P2"


def learner_kw(case: str) -> dict:
    n, m, capacity, parallel, epsilon = CONFIGS[case]
    spec = FixedSpec(n=n, m=m)
    return dict(
        spec=spec,
        capacity=capacity,
        n_classes=3,
        theta=spec.vigilance_threshold(0.5),
        step=spec.tracking_step(epsilon),
        parallel=parallel,
    )


def mutation_depth(kw) -> int:
    return proofs_learner.learner_bmc_depth(capacity=kw["capacity"], parallel=kw["parallel"])


@pytest.mark.parametrize("case", CONFIGS)
def test_learner_invariants_proved(tmp_path, case):
    res = formal.prove(
        proofs_learner.learner_spec(**learner_kw(case)), name=case, workdir=tmp_path, depth=INDUCTION_DEPTH
    )
    assert {r.prop: r.status for r in res} == dict.fromkeys(proofs_learner.LEARNER_PROPERTIES, "PASS")


@pytest.mark.parametrize("mutation", proofs_learner.LEARNER_MUTATIONS)
def test_learner_mutation_breaks_its_invariant(tmp_path, mutation):
    prop = proofs_learner.LEARNER_MUTATIONS[mutation][3]
    kw = learner_kw(MUTATION_CONFIG)
    h = proofs_learner.learner_spec(mutation=mutation, **kw)
    (r,) = formal.prove(h, name=mutation, workdir=tmp_path, mode="bmc", depth=mutation_depth(kw), props=[prop])
    assert r.status == "FAIL", r
    assert r.cex_depth is not None and not r.induction_only
    text = Path(r.vcd).read_text()
    assert "$enddefinitions" in text and "fsm_state" in text  # the learner's state, readable


def test_a_mutation_is_one_edit_of_the_learner_source():
    import inspect

    from famnn.hw.learner import SFAMLearner

    src = inspect.getsource(SFAMLearner.elaborate)
    for mutation in proofs_learner.LEARNER_MUTATIONS:
        cls = proofs_learner.mutant_learner_class(mutation)
        assert issubclass(cls, SFAMLearner) and cls.elaborate is not SFAMLearner.elaborate
        new = proofs_learner._mutated_source(src, mutation)
        assert new != src and len(new.splitlines()) - len(src.splitlines()) in (0, 1, 2)


@pytest.mark.parametrize(
    "mutation, src, message",
    [
        (
            "max_update",
            "pass",
            "learner mutation 'max_update': 'Mux(I[k] < best_word.w[k], I[k], best_word.w[k])' occurs 0 times in "
            "SFAMLearner.elaborate, not once",
        ),
        (
            "refused_writes",
            "with m.If(full):\n    a\nwith m.If(full):\n    b",
            "learner mutation 'refused_writes': the line 'with m.If(full):' occurs 2 times in "
            "SFAMLearner.elaborate, not once",
        ),
    ],
    ids=["replace", "insert"],
)
def test_a_mutation_whose_anchor_is_gone_is_an_error(mutation, src, message):
    with pytest.raises(proofs_learner.LearnerMutationError) as e:
        proofs_learner._mutated_source(src, mutation)
    assert str(e.value) == message


def test_learner_spec_rejects_an_unknown_mutation():
    with pytest.raises(ValueError) as e:
        proofs_learner.learner_spec(mutation="flip", **learner_kw("n2_M2_C2_P1"))
    assert str(e.value) == (
        "learner_spec mutation must be None or one of ('max_update', 'no_capacity_check', 'count_reset', "
        "'relabel_on_mismatch', 'refused_writes'), not 'flip'"
    )
