"""Exact conservation (famnn.hw.proofs_flow): accepted - delivered == the design's occupancy, proved
by 2-induction, and broken, from reset, by each output-register mutation (docs/formal.md)."""

from pathlib import Path

import pytest
from amaranth.hdl import Fragment
from amaranth.lib import wiring

from famnn.hw import formal, proofs, proofs_flow
from famnn.hw.sfam import FAMNNClassifier
from famnn.hw.top import FamnnNav
from famnn.model.core.fixedpoint import FixedSpec

SPEC = FixedSpec(n=4, m=2)
N_CLASSES = 6
DEPTH = 2


@pytest.fixture(scope="module")
def net():
    return proofs.random_net(SPEC, n_categories=8, n_classes=N_CLASSES, seed=1)


def classifier(net, parallel):
    return lambda: FAMNNClassifier(spec=SPEC, net=net, n_classes=N_CLASSES, parallel=parallel)


def silenced(dut):
    for obj in (dut, *vars(dut).values()):  # only asked for its timing: not elaborated
        if isinstance(obj, wiring.Component):
            obj._MustUse__silence = True
    return dut


# P = 1 (8 blocks per input, the fold), P = 2 (4 blocks) and P = 8 (one block: no fold)
@pytest.mark.parametrize("parallel", [1, 2, 8])
def test_classifier_conserves_every_input(tmp_path, net, parallel):
    h = proofs_flow.conservation_spec(classifier(net, parallel))
    res = formal.prove(h, name=f"flow{parallel}", workdir=tmp_path, depth=DEPTH)
    assert {r.prop: r.status for r in res} == dict.fromkeys(proofs_flow.FLOW_PROPERTIES, "PASS")


@pytest.mark.parametrize("mutation", proofs_flow.FLOW_MUTATIONS)
def test_output_register_mutation_breaks_conservation(tmp_path, net, mutation):
    dut = silenced(classifier(net, 2)())
    bound = dut.latency + 2 * dut.interval + 2
    h = proofs_flow.conservation_spec(classifier(net, 2), mutation=mutation)
    (r,) = formal.prove(h, name=mutation, workdir=tmp_path, mode="bmc", depth=bound, props=["conserved"])
    assert r.status == "FAIL", r
    assert r.cex_depth is not None and not r.induction_only
    text = Path(r.vcd).read_text()
    assert "$enddefinitions" in text and "in_flight" in text and "occupancy0" in text


@pytest.mark.slow
@pytest.mark.parametrize("parallel", ["all", 1])
def test_famnn_nav_conserves_every_input(tmp_path, fixed, parallel):
    h = proofs_flow.conservation_spec(lambda: FamnnNav(fixed=fixed, parallel=parallel))
    res = formal.prove(h, name=f"nav{parallel}", workdir=tmp_path, depth=DEPTH)
    assert {r.prop: r.status for r in res} == dict.fromkeys(proofs_flow.FLOW_PROPERTIES, "PASS")


def test_occupancy_counts_each_stage_of_the_classifier(net):
    dut = classifier(net, 2)()
    (terms,), lemmas = proofs_flow.occupancy(dut, Fragment.get(dut, None))
    # issue, sel, word, min, part, sum, the tree (prep, hold, cmp, level), fin, fprod, fchoice, combine,
    # cprod, chold, cchoice, the output register
    assert len(terms) == 18 and len(lemmas) == 1


@pytest.mark.parametrize("parallel", [1, "all"])
def test_occupancy_of_famnn_nav_counts_through_the_later_classifier(fixed, parallel):
    dut = FamnnNav(fixed=fixed, parallel=parallel)
    fragment = Fragment.get(dut, None)  # once: a memory takes its ports in its one elaboration
    (terms,), lemmas = proofs_flow.occupancy(dut, fragment)
    late = dut.c1 if dut.c1.latency > dut.c2.latency else dut.c2
    late_terms, _ = proofs_flow.classifier_occupancy(
        proofs_flow._sub(fragment, "famnn1" if late is dut.c1 else "famnn2"), late.blocks
    )
    # the skid buffer's two registers, the later classifier's, j0..j4, the FIFO level, the output register
    assert len(terms) == 2 + len(late_terms) + dut.nn3.latency + 1 + 2
    # the issue block's range, then the credit counter's three
    assert len(lemmas) == 4


def test_occupancy_of_another_design_is_an_error():
    with pytest.raises(TypeError) as e:
        proofs_flow.occupancy(object(), None)
    assert str(e.value) == "occupancy is defined for FAMNNClassifier and FamnnNav, not object"


def test_conservation_spec_rejects_an_unknown_mutation(net):
    with pytest.raises(ValueError) as e:
        proofs_flow.conservation_spec(classifier(net, 2), mutation="tie_wins")
    assert str(e.value) == (
        "conservation_spec mutation must be None or one of ('dropped_stall', 'valid_drop', 'repeat'), not 'tie_wins'"
    )


def test_a_missing_stage_register_is_an_error():
    from amaranth import Module

    with pytest.raises(proofs_flow.OccupancyError) as e:
        proofs_flow.classifier_occupancy(Fragment.get(Module(), None), 1)
    assert str(e.value) == "occupancy: no submodule 'issue' in the design (submodules: [])"
