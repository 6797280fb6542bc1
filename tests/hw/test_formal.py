"""Formal proofs (famnn.hw.formal, famnn.hw.proofs): each proved, and each made to fail by a mutation.

Small configurations (n = 4, M = 2, 8 categories) and the shipped famnn_nav's stream contracts;
the shipped widths and classifiers are proved by ``make formal`` (docs/formal.md).
"""

from pathlib import Path

import pytest
from amaranth import Module, Signal
from amaranth.hdl import Assert
from amaranth.lib import wiring
from amaranth.lib.wiring import In

from famnn.hw import formal, proofs, proofs_ports
from famnn.hw.learner import SFAMLearner
from famnn.hw.sfam import FAMNNClassifier
from famnn.hw.top import FamnnNav
from famnn.model.core.fixedpoint import FixedSpec

SPEC = FixedSpec(n=4, m=2)
N_CLASSES = 6


@pytest.fixture(scope="module")
def net():
    return proofs.random_net(SPEC, n_categories=8, n_classes=N_CLASSES, seed=1)


def only(results, prop):
    (r,) = [r for r in results if r.prop == prop]
    return r


def assert_fails_with_trace(r: formal.ProofResult):
    """A failed proof with a counterexample that starts from reset, as a readable VCD."""
    assert r.status == "FAIL", r
    assert r.cex_depth is not None and not r.induction_only
    text = Path(r.vcd).read_text()
    assert "$enddefinitions" in text and "$var" in text


class _Bad(wiring.Component):
    """A toy spec with one true and one false property."""

    def __init__(self):
        super().__init__({"a": In(4)})

    def elaborate(self, platform):
        m = Module()
        b = Signal(5)
        m.d.comb += b.eq(self.a + 1)
        m.d.comb += [Assert(b > self.a, "holds"), Assert(b < 16, "breaks")]
        return m


# -- the runner --------------------------------------------------------------------------------


def test_runner_reports_each_property_and_a_trace(tmp_path):
    res = formal.prove(_Bad(), name="bad", workdir=tmp_path, mode="bmc", depth=1)
    assert [r.prop for r in res] == ["holds", "breaks"]
    assert only(res, "holds").status == "PASS"
    assert_fails_with_trace(only(res, "breaks"))


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"mode": "cover"}, "prove mode must be one of ('prove', 'bmc'), not 'cover'"),
        ({"solver": "yices"}, "prove solver must be one of ('boolector', 'z3'), not 'yices'"),
        ({"depth": 0}, "prove depth must be a positive integer, not 0"),
        ({"props": ["nope"]}, "prove bad: no assert named ['nope'] in the spec (asserts: ['holds', 'breaks'])"),
    ],
    ids=["mode", "solver", "depth", "props"],
)
def test_runner_rejects_bad_arguments(tmp_path, kw, message):
    spec = _Bad()
    spec._MustUse__silence = True  # rejected before it is elaborated
    with pytest.raises(ValueError) as e:
        formal.prove(spec, name="bad", workdir=tmp_path, **kw)
    assert str(e.value) == message


def test_name_checks_renames_asserts_to_their_messages():
    from amaranth.back import rtlil

    il = formal.name_checks(rtlil.convert(_Bad()))
    assert formal.check_names(il) == ["holds", "breaks"]


# -- 1. against a naive reference: every input ---------------------------------------------------

REFERENCES = {
    "complement_coder": (lambda mu: proofs.complement_coder_spec(SPEC, mutation=mu), "off_by_one"),
    "min_sum": (lambda mu: proofs.min_sum_spec(SPEC, mutation=mu), "flipped_compare"),
    "choice_expanded": (lambda mu: proofs.choice_spec(SPEC, form="expanded", mutation=mu), "tie_wins"),
    "choice_direct_n2": (lambda mu: proofs.choice_spec(FixedSpec(n=2, m=2), form="direct", mutation=mu), "tie_wins"),
    "vigilance_rho0.7": (lambda mu: proofs.vigilance_spec(SPEC, rho=0.7, mutation=mu), "off_by_one"),
    "vigilance_rho0.5": (lambda mu: proofs.vigilance_spec(SPEC, rho=0.5, mutation=mu), "off_by_one"),
}


@pytest.mark.parametrize("case", REFERENCES)
def test_component_equals_reference(tmp_path, case):
    (r,) = formal.prove(REFERENCES[case][0](None), name=case, workdir=tmp_path, mode="bmc", depth=1)
    assert r.status == "PASS", r


@pytest.mark.parametrize("case", REFERENCES)
def test_mutated_component_fails_reference(tmp_path, case):
    build, mutation = REFERENCES[case]
    (r,) = formal.prove(build(mutation), name=case, workdir=tmp_path, mode="bmc", depth=1)
    assert_fails_with_trace(r)


def test_choice_spec_rejects_a_bad_form():
    with pytest.raises(ValueError) as e:
        proofs.choice_spec(SPEC, form="naive")
    assert str(e.value) == "choice_spec form must be one of ('direct', 'expanded'), not 'naive'"


def test_specs_reject_an_unknown_mutation():
    with pytest.raises(ValueError) as e:
        proofs.min_sum_spec(SPEC, mutation="off_by_one")
    assert str(e.value) == "min_sum_spec mutation must be None or one of ('flipped_compare',), not 'off_by_one'"


# -- 2. equivalence across P --------------------------------------------------------------------


@pytest.mark.parametrize(
    "parallel", [2, pytest.param(4, marks=pytest.mark.slow), pytest.param(8, marks=pytest.mark.slow)]
)
def test_classifier_at_p_equals_p1(tmp_path, net, parallel):
    h = proofs.p_equivalence_spec(SPEC, net, n_classes=N_CLASSES, parallel=parallel)
    res = formal.prove(h, name=f"p{parallel}", workdir=tmp_path, mode="prove", depth=h.latency + 2)
    assert {r.prop: r.status for r in res} == {
        p: "PASS" for p in ("eq_valid", *(f"eq_{f}" for f in proofs.RESULT_FIELDS))
    }


def test_tie_break_mutation_breaks_p_equivalence(tmp_path, net):
    h = proofs.p_equivalence_spec(SPEC, net, n_classes=N_CLASSES, parallel=4, mutation="tie_wins")
    (r,) = formal.prove(h, name="p4_mut", workdir=tmp_path, mode="prove", depth=h.latency + 2, props=["eq_category"])
    assert_fails_with_trace(r)


# -- 3. stream contracts ----------------------------------------------------------------------------

# Proved by k-induction; no_duplicate (two counters) does not close by induction, so it is checked
# by BMC, as are the mutations (a wrong result needs the latency to reach the output register).
INDUCTIVE = ("valid_held", "payload_stable")
# famnn_nav is the shipped model's (n = 10, 6 + 31 categories): its proofs take minutes, so slow.
DESIGNS = ["classifier", pytest.param("famnn_nav", marks=pytest.mark.slow)]


@pytest.fixture(scope="module")
def duts(net, fixed):
    return {
        "classifier": lambda: FAMNNClassifier(spec=SPEC, net=net, n_classes=N_CLASSES, parallel=2),
        "famnn_nav": lambda: FamnnNav(fixed=fixed, parallel="all"),
    }


def bmc_depth(make_dut) -> int:
    """Enough cycles for two inputs to come out back to back, and one more: latency + 2 interval + 2."""
    dut = make_dut()
    for obj in (dut, *vars(dut).values()):  # only asked for its latency: not elaborated
        if isinstance(obj, wiring.Component):
            obj._MustUse__silence = True
    return dut.latency + 2 * dut.interval + 2


@pytest.mark.parametrize("design", DESIGNS)
def test_stream_contracts_hold(tmp_path, duts, design):
    h = proofs.stream_contract_spec(duts[design])
    res = formal.prove(h, name=design, workdir=tmp_path, mode="prove", depth=3, props=INDUCTIVE)
    assert {r.prop: r.status for r in res} == dict.fromkeys(INDUCTIVE, "PASS")


@pytest.mark.parametrize("design", DESIGNS)
def test_nothing_duplicated_within_bound(tmp_path, duts, design):
    h = proofs.stream_contract_spec(duts[design])
    depth = bmc_depth(duts[design])
    (r,) = formal.prove(h, name=design, workdir=tmp_path, mode="bmc", depth=depth, props=["no_duplicate"])
    assert r.status == "PASS", r


@pytest.mark.parametrize("mutation", proofs.STREAM_MUTATIONS)
@pytest.mark.parametrize("design", DESIGNS)
def test_stream_mutation_breaks_its_contract(tmp_path, duts, design, mutation):
    prop = proofs.STREAM_MUTATIONS[mutation][1]
    h = proofs.stream_contract_spec(duts[design], mutation=mutation)
    depth = bmc_depth(duts[design])
    (r,) = formal.prove(h, name=f"{design}_{mutation}", workdir=tmp_path, mode="bmc", depth=depth, props=[prop])
    assert_fails_with_trace(r)


@pytest.mark.parametrize("design", [pytest.param("famnn_nav", marks=pytest.mark.slow)])
def test_no_transfer_accepted_during_reset(tmp_path, duts, design):
    """famnn_nav's input is its skid buffer's registered ready, gated by reset (issue 14)."""
    h = proofs.stream_contract_spec(duts[design])
    (r,) = formal.prove(h, name=f"{design}_rst", workdir=tmp_path, mode="prove", depth=3, props=["no_accept_in_reset"])
    assert r.status == "PASS", r


def test_no_accept_in_reset_fails_today_with_a_trace(tmp_path, duts):
    """The classifier alone still takes an input in reset (famnn_nav gates it with its skid
    buffer): the counterexample is recorded, not hidden."""
    h = proofs.stream_contract_spec(duts["classifier"])
    (r,) = formal.prove(h, name="rst_cex", workdir=tmp_path, mode="prove", depth=3, props=["no_accept_in_reset"])
    assert_fails_with_trace(r)


def test_no_accept_in_reset_holds_once_ready_is_gated(tmp_path, duts):
    """The property can pass: with ready gated by reset (the fix of issue 14) it is proved."""
    h = proofs.stream_contract_spec(duts["classifier"], reset_gated=True)
    (r,) = formal.prove(h, name="rst_gated", workdir=tmp_path, mode="prove", depth=3, props=["no_accept_in_reset"])
    assert r.status == "PASS", r


# -- the skid buffer of famnn_nav's input (issue 14) ------------------------------------------------

SKID_INDUCTIVE = ("valid_held", "payload_stable", "no_accept_in_reset")


def test_skid_buffer_keeps_the_stream_contracts(tmp_path):
    res = formal.prove(proofs.skid_buffer_spec(), name="skid", workdir=tmp_path, mode="prove", depth=3,
                       props=SKID_INDUCTIVE)  # fmt: skip
    assert {r.prop: r.status for r in res} == dict.fromkeys(SKID_INDUCTIVE, "PASS")


def test_skid_buffer_delivers_every_item_once_in_order(tmp_path):
    props = ["no_duplicate", "in_order"]
    res = formal.prove(proofs.skid_buffer_spec(), name="skid_bmc", workdir=tmp_path, mode="bmc", depth=10, props=props)
    assert {r.prop: r.status for r in res} == dict.fromkeys(props, "PASS")


@pytest.mark.parametrize("mutation", proofs.SKID_MUTATIONS)
def test_skid_buffer_mutation_breaks_its_contract(tmp_path, mutation):
    prop = proofs.SKID_MUTATIONS[mutation][1]
    h = proofs.skid_buffer_spec(mutation=mutation)
    (r,) = formal.prove(h, name=f"skid_{mutation}", workdir=tmp_path, mode="bmc", depth=12, props=[prop])
    assert_fails_with_trace(r)


def test_skid_buffer_spec_refuses_an_unknown_mutation():
    with pytest.raises(ValueError) as e:
        proofs.skid_buffer_spec(mutation="nope")
    assert str(e.value) == (
        "skid_buffer_spec mutation must be None or one of ('no_skid', 'ready_in_reset', 'loses_skid'), not 'nope'"
    )


# -- famnn_axi's AXI4-Stream ports (issue 14's IP core) ----------------------------------------------


@pytest.fixture(scope="module")
def axi_view(fixed):
    return lambda mutation=None: proofs.AxiStreamView(fixed=fixed, parallel="all", mutation=mutation)


def test_famnn_axi_keeps_the_stream_contracts(tmp_path, axi_view):
    """s_axis and m_axis, with aresetn free: a held beat stays, nothing is taken in reset."""
    h = proofs.stream_contract_spec(axi_view)
    props = ["valid_held", "payload_stable", "no_accept_in_reset"]
    res = formal.prove(h, name="famnn_axi", workdir=tmp_path, mode="prove", depth=3, props=props)
    assert {r.prop: r.status for r in res} == dict.fromkeys(props, "PASS")


def test_famnn_axi_without_its_reset_gate_takes_a_beat_in_reset(tmp_path, fixed):
    """The mutation is of FamnnAxi's gate, not of the core inside it: at P = 1 its BMC fails at the
    same property in 5 s; at P = all (the full set of famnn formal) it took 44 s of a serial run."""
    prop = proofs.AXI_MUTATIONS["ungated_reset"][3]
    h = proofs.stream_contract_spec(lambda: proofs.AxiStreamView(fixed=fixed, parallel=1, mutation="ungated_reset"))
    (r,) = formal.prove(h, name="famnn_axi_ungated", workdir=tmp_path, mode="bmc", depth=8, props=[prop])
    assert_fails_with_trace(r)


def axi_bound(axi_view) -> int:
    """famnn_nav's bound and the two reset flip-flops of famnn_axi, with two cycles of margin."""
    return bmc_depth(lambda: axi_view().nav) + 4


@pytest.mark.slow
def test_famnn_axi_gated_by_the_port_alone_withdraws_a_stale_beat(tmp_path, axi_view):
    """After a one-cycle aresetn pulse the core's reset arrives two cycles late: a result held
    from before it would rise and fall without a handshake."""
    prop = proofs.AXI_MUTATIONS["port_gate_only"][3]
    h = proofs.stream_contract_spec(lambda: axi_view("port_gate_only"))
    (r,) = formal.prove(h, name="famnn_axi_port_gate", workdir=tmp_path, mode="bmc", depth=axi_bound(axi_view),
                        props=[prop])  # fmt: skip
    assert_fails_with_trace(r)


@pytest.mark.slow
@pytest.mark.parametrize("mutation", ["dropped_stall", "valid_drop"])
def test_famnn_axi_output_register_mutation_breaks_its_contract(tmp_path, axi_view, mutation):
    prop = proofs.STREAM_MUTATIONS[mutation][1]
    h = proofs.stream_contract_spec(axi_view, mutation=mutation)
    (r,) = formal.prove(h, name=f"famnn_axi_{mutation}", workdir=tmp_path, mode="bmc", depth=axi_bound(axi_view),
                        props=[prop])  # fmt: skip
    assert_fails_with_trace(r)


def test_axi_stream_view_refuses_an_unknown_mutation(fixed):
    with pytest.raises(ValueError, match=r"AxiStreamView mutation must be None or one of"):
        proofs.AxiStreamView(fixed=fixed, mutation="nope")


def test_a_famnn_axi_mutation_whose_anchor_is_gone_is_an_error(fixed, monkeypatch):
    monkeypatch.setitem(proofs.AXI_MUTATIONS, "ungated_reset", ("replace", "live = nothing", "x", "no_accept_in_reset"))
    with pytest.raises(proofs.MutationAnchorError) as e:
        proofs.AxiStreamView(fixed=fixed, mutation="ungated_reset")
    assert str(e.value) == (
        "famnn_axi mutation 'ungated_reset': 'live = nothing' occurs 0 times in FamnnAxi.elaborate, not once"
    )


# -- the host port of the memories (issue 13): rdata held, no request in reset, one read out -------

HOST_SMALL = FixedSpec(n=2, m=2)


@pytest.fixture(scope="module")
def host_duts(net, fixed):
    return {
        "classifier": lambda: FAMNNClassifier(spec=SPEC, net=net, n_classes=N_CLASSES, parallel=2, host=True),
        "learner": lambda: SFAMLearner(spec=HOST_SMALL, capacity=4, n_classes=3, parallel=2,
                                       theta=HOST_SMALL.vigilance_threshold(0.5), step=HOST_SMALL.tracking_step(0.01)),
        "famnn_nav": lambda: FamnnNav(fixed=fixed, parallel="all"),
    }  # fmt: skip


HOST_DESIGNS = ["classifier", "learner", pytest.param("famnn_nav", marks=pytest.mark.slow)]


@pytest.mark.parametrize("design", HOST_DESIGNS)
def test_host_port_contracts_hold(tmp_path, host_duts, design):
    h = proofs_ports.host_port_spec(host_duts[design])
    props = list(proofs_ports.HOST_NAV_INDUCTIVE if design == "famnn_nav" else proofs_ports.HOST_INDUCTIVE)
    res = formal.prove(h, name=f"host_{design}", workdir=tmp_path, mode="prove", depth=proofs_ports.HOST_PROVE_DEPTH,
                       props=props)  # fmt: skip
    assert {r.prop: r.status for r in res} == dict.fromkeys(props, "PASS")


@pytest.mark.parametrize("design", ["classifier", "learner"])
def test_host_port_answers_one_read_at_a_time(tmp_path, host_duts, design):
    h = proofs_ports.host_port_spec(host_duts[design])
    (r,) = formal.prove(h, name=f"host1_{design}", workdir=tmp_path, mode="bmc", depth=12,
                        props=["one_read_outstanding"])  # fmt: skip
    assert r.status == "PASS", r


@pytest.mark.parametrize(
    ("design", "mutation"),
    [
        ("classifier", "accept_in_reset"),
        ("classifier", "read_over_held_word"),
        ("classifier", "rdata_drop"),
        ("learner", "learner_accept_in_reset"),
        pytest.param("famnn_nav", "second_read", marks=pytest.mark.slow),
        pytest.param("famnn_nav", "tables_rdata_drop", marks=pytest.mark.slow),
    ],
)
def test_host_mutation_breaks_its_contract(tmp_path, host_duts, design, mutation):
    prop = proofs_ports.HOST_MUTATIONS[mutation][-1]
    h = proofs_ports.host_port_spec(host_duts[design], mutation=mutation)
    depth = 12 if design != "famnn_nav" else bmc_depth(host_duts[design])
    (r,) = formal.prove(h, name=f"host_{mutation}", workdir=tmp_path, mode="bmc", depth=depth, props=[prop])
    assert_fails_with_trace(r)


def test_host_port_spec_refuses_an_unknown_mutation(host_duts):
    with pytest.raises(ValueError) as e:
        proofs_ports.host_port_spec(host_duts["classifier"], mutation="nope")
    assert str(e.value) == (
        "host_port_spec mutation must be None or one of ('accept_in_reset', 'read_over_held_word', 'rdata_drop', "
        "'learner_accept_in_reset', 'second_read', 'tables_rdata_drop'), not 'nope'"
    )


def test_a_host_mutation_of_another_design_is_an_error(host_duts):
    with pytest.raises(TypeError) as e:
        proofs_ports.host_port_spec(host_duts["learner"], mutation="second_read")
    assert str(e.value) == (
        "host_port_spec mutation 'second_read' edits FamnnNav._host, which SFAMLearner does not hold"
    )


def test_learner_command_and_result_streams_keep_the_contracts(tmp_path, host_duts):
    """The learner takes no command in reset (the gate issue 17's host proof brought) and holds
    a result until it is taken."""
    h = proofs.stream_contract_spec(host_duts["learner"])
    props = ["valid_held", "payload_stable", "no_accept_in_reset"]
    res = formal.prove(h, name="learner_streams", workdir=tmp_path, mode="prove", depth=3, props=props)
    assert {r.prop: r.status for r in res} == dict.fromkeys(props, "PASS")
    h = proofs.stream_contract_spec(host_duts["learner"])  # a spec elaborates once
    (r,) = formal.prove(h, name="learner_streams_dup", workdir=tmp_path, mode="bmc", depth=16, props=["no_duplicate"])
    assert r.status == "PASS", r


def test_learner_without_its_reset_gate_takes_a_command_in_reset(tmp_path, host_duts):
    h = proofs.stream_contract_spec(lambda: proofs_ports.host_mutant(host_duts["learner"](), "learner_accept_in_reset"))
    (r,) = formal.prove(h, name="learner_ungated", workdir=tmp_path, mode="bmc", depth=8, props=["no_accept_in_reset"])
    assert_fails_with_trace(r)


# -- famnn_axi's AXI4-Lite channels (issue 14's register block) -------------------------------------


@pytest.fixture(scope="module")
def lite_axi(fixed):
    from famnn.hw import regmap as hw_regmap
    from famnn.hw.axi import FamnnAxi, regmap_parameters

    rm = hw_regmap.load(parameters=regmap_parameters(0xACE1))
    return lambda: FamnnAxi(fixed=fixed, regmap=rm, parallel="all")


def test_famnn_axi_lite_channels_keep_their_contracts(tmp_path, lite_axi):
    """No transfer on any channel in reset; B and R held and stable until taken (with the read
    stages' lemma), every input port free."""
    props = list(proofs_ports.LITE_INDUCTIVE)
    res = formal.prove(proofs_ports.axi_lite_spec(lite_axi), name="lite", workdir=tmp_path, mode="prove", depth=3,
                       props=props)  # fmt: skip
    assert {r.prop: r.status for r in res} == dict.fromkeys(props, "PASS")


@pytest.mark.slow
def test_famnn_axi_lite_answers_only_what_was_asked(tmp_path, lite_axi):
    (r,) = formal.prove(proofs_ports.axi_lite_spec(lite_axi), name="lite_bmc", workdir=tmp_path, mode="bmc", depth=12,
                        props=["lite_no_response_unasked"])  # fmt: skip
    assert r.status == "PASS", r


@pytest.mark.slow
@pytest.mark.parametrize("mutation", proofs_ports.LITE_MUTATIONS)
def test_famnn_axi_lite_mutation_breaks_its_contract(tmp_path, lite_axi, mutation):
    prop = proofs_ports.LITE_MUTATIONS[mutation][-1]
    h = proofs_ports.axi_lite_spec(lite_axi, mutation=mutation)
    (r,) = formal.prove(h, name=f"lite_{mutation}", workdir=tmp_path, mode="bmc", depth=12, props=[prop])
    assert_fails_with_trace(r)


def test_axi_lite_spec_refuses_an_unknown_mutation(lite_axi):
    with pytest.raises(ValueError) as e:
        proofs_ports.axi_lite_spec(lite_axi, mutation="nope")
    assert str(e.value) == (
        "axi_lite_spec mutation must be None or one of ('bvalid_drop', 'read_over_held_data', 'lite_ungated', "
        "'lite_port_gate_only'), not 'nope'"
    )


def test_a_probe_reports_the_timeout_of_its_joint_run_and_stops(tmp_path):
    """The joint run of the properties times out (BMC to 60 cycles in 20 s: a 10-bit classifier at
    P = 6 against P = 1). A probe (``split_after_timeout=False``) reports that timeout for each and
    runs nothing more; without it each property would be tried on its own, at one timeout each."""
    big = FixedSpec(n=10, m=5)
    h = proofs.p_equivalence_spec(big, proofs.random_net(big, n_categories=6, n_classes=6, seed=1), n_classes=6,
                                  parallel=6)  # fmt: skip
    res = formal.prove(h, name="slow", workdir=tmp_path, mode="bmc", depth=60, timeout=20, split_after_timeout=False)
    assert len(res) >= 3 and {r.status for r in res} == {"TIMEOUT"} and all(r.shared for r in res)
    assert sorted(p.name for p in tmp_path.iterdir() if p.is_dir() and p.name.startswith("slow_")) == ["slow_all"]
