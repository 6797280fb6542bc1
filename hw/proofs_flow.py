"""Exact conservation on a pipeline's streams: accepted = delivered + in flight (docs/formal.md).

:func:`conservation_spec` takes a design with one stream ``i`` in and ``o`` out (famnn_nav, a
classifier), free input valid and payload, output ready and reset, and proves by k-induction

    accepted - delivered == in flight,

where ``accepted - delivered`` is counted by the spec at the two ports (transfers since the last
reset) and *in flight* is the design's occupancy, read white-box: one for each stage register
that holds an input (see :func:`occupancy`). Every stage has a bounded number of registers, so
the law says at once that nothing is dropped, duplicated or made up, and that an input is
delivered once the pipeline has drained it (the occupancy is at most the number of stages).

The occupancy of a classifier (:class:`famnn.hw.sfam.FAMNNClassifier`): its block-issue stage
while it holds an input (``issue.valid``: until the cycle of its last block), each pipeline stage
holding the input's last block (``X__ctl__valid & X__ctl__last``; after the fold, a stage of
``ctl.valid`` alone holds a whole input), and its output register (``result.o.valid``). Of
famnn_nav (:class:`famnn.hw.top.FamnnNav`): its input skid buffer's two registers, the later
classifier's (the join fires on its result; the earlier one's result waits in a register without
a valid bit), the stages after the join (``j0`` to ``j3``), the FIFO's level and the output
register. The lemmas add the credit counter's account (``in_flight`` equals what the stages past
the skid buffer hold, at most the credits, below them while ``credit_q`` admits an input), which
the induction needs to rule out a full FIFO taking one more.

The spec finds those registers by name in the design, elaborated beforehand
(:func:`amaranth.hdl.Fragment.get`), and uses that elaborated design; a register it does not
find is an error, so a renamed stage cannot leave the occupancy short (a short occupancy fails
the proof anyway).
"""

from __future__ import annotations

from amaranth import Module, Signal
from amaranth.hdl import Assert, Fragment

from famnn.hw import proofs
from famnn.hw import sfam as hw_sfam
from famnn.hw import top as hw_top
from famnn.hw.proofs import Harness, _all

FLOW_PROPERTIES = ("conserved", "issue_block_in_range")
FLOW_MUTATIONS = tuple(proofs.STREAM_MUTATIONS)  # each breaks the law: see conservation_spec


class OccupancyError(RuntimeError):
    """A stage register the occupancy needs is not in the elaborated design."""


def _assigned(fragment) -> dict:
    """The signals that ``fragment`` itself assigns, by name (its subfragments left out).

    ``Statement._lhs_signals`` is Amaranth's own (0.5) helper, the one its back-ends use."""
    out = {}
    for stmts in fragment.statements.values():
        for s in stmts:
            for sig in s._lhs_signals():
                out.setdefault(sig.name, sig)
    return out


def _sub(fragment, name):
    for sub, n, _ in fragment.subfragments:
        if n == name:
            return sub
    names = [n for _, n, _ in fragment.subfragments]
    raise OccupancyError(f"occupancy: no submodule {name!r} in the design (submodules: {names})")


def _need(signals: dict, name: str, where: str):
    if name not in signals:
        raise OccupancyError(f"occupancy: no register {name!r} in {where}")
    return signals[name]


def classifier_occupancy(fragment, blocks: int) -> tuple[list, list]:
    """The 1-bit terms whose sum is the inputs a classifier's elaborated ``fragment`` holds, and
    the lemma the induction needs: its issue stage's block index is below ``blocks``.

    With one block per input (``blocks == 1``) a stage holds an input when valid (the result is
    emitted from ``valid`` alone); with more, when it holds the input's last block."""
    own = _assigned(fragment)
    issue = _assigned(_sub(fragment, "issue"))
    terms = [_need(issue, "valid", "issue")]
    lemmas = [_need(issue, "block", "issue") < blocks]
    stages = sorted(n[: -len("__ctl__valid")] for n in own if n.endswith("__ctl__valid"))
    if not stages:
        raise OccupancyError("occupancy: no pipeline stage (X__ctl__valid) in the classifier")
    for st in stages:
        v = own[f"{st}__ctl__valid"]
        last = own.get(f"{st}__ctl__last")
        terms.append(v if last is None or blocks == 1 else v & last)
    terms.append(_need(_assigned(_sub(fragment, "result")), "o__valid", "result"))
    return terms, lemmas


def occupancy(dut, fragment) -> tuple[list[list], list]:
    """For each path from ``i`` to ``o`` (one for a classifier, one through each classifier for
    famnn_nav), the 1-bit terms whose sum is the inputs ``dut`` holds (see the module's text);
    and the lemmas (true in every reachable state) that the induction needs."""
    if isinstance(dut, hw_sfam.FAMNNClassifier):
        terms, lemmas = classifier_occupancy(fragment, dut.blocks)
        return [terms], lemmas
    if isinstance(dut, hw_top.FamnnNav):
        own = _assigned(fragment)
        skid = _assigned(_sub(fragment, "skid"))
        held_in_skid = [_need(skid, "o__valid", "skid"), _need(skid, "skid_valid", "skid")]
        after = [_need(own, f"j{k}__valid", "famnn_nav") for k in range(dut.nn3.latency + 1)]
        after.append(_need(_assigned(_sub(fragment, "queue")), "level", "queue"))
        after.append(_need(_assigned(_sub(fragment, "result")), "o__valid", "result"))
        # The join fires on the later classifier's result (the earlier one's waits in a register
        # with no valid bit), so an input is counted through the later classifier.
        late, name = (dut.c1, "famnn1") if dut.c1.latency > dut.c2.latency else (dut.c2, "famnn2")
        terms, lemmas = classifier_occupancy(_sub(fragment, name), late.blocks)
        # The credit counter's own account, which keeps the FIFO from overflowing: the count of
        # decisions past the skid buffer is what the stages and the FIFO hold, at most the
        # credits, and below them while the credit flag admits an input.
        count, credit = _need(own, "in_flight", "famnn_nav"), _need(own, "credit_q", "famnn_nav")
        inner = 0
        for t in terms + after:
            inner = inner + t
        lemmas += [count == inner, count <= dut.credits, ~credit | (count < dut.credits)]
        return [held_in_skid + terms + after], lemmas
    raise TypeError(f"occupancy is defined for FAMNNClassifier and FamnnNav, not {type(dut).__name__}")


def conservation_spec(make_dut, *, count_width: int = 8, mutation: str | None = None) -> Harness:
    """``conserved``: accepted - delivered == in flight, in every cycle (k-induction).

    ``mutation`` (one of :data:`FLOW_MUTATIONS`) replaces the design's last output register, as
    in :func:`famnn.hw.proofs.stream_contract_spec`: ``dropped_stall`` overwrites a held result
    (one input lost), ``valid_drop`` withdraws one (lost), ``repeat`` delivers one twice; each
    breaks the law. The counts are modulo ``2 ** count_width``, above any occupancy.
    """
    proofs._check_mutation(mutation, FLOW_MUTATIONS, "conservation_spec")
    dut = make_dut()
    if mutation is not None:
        reg = proofs.STREAM_MUTATIONS[mutation][0]
        dut = proofs._mutated(dut, [(hw_top if isinstance(dut, hw_top.FamnnNav) else hw_sfam, "OutputRegister", reg)])
    fragment = Fragment.get(dut, None)
    paths, lemmas = occupancy(dut, fragment)
    width = len(dut.i.payload.as_value())

    def build(m: Module, h):
        m.submodules.dut = fragment
        m.d.comb += [dut.i.valid.eq(h.i_valid), dut.i.payload.eq(h.i_payload), dut.o.ready.eq(h.o_ready)]
        in_flight = Signal(count_width, name="in_flight")  # accepted - delivered since the last reset
        took, gave = dut.i.valid & dut.i.ready, dut.o.valid & dut.o.ready
        m.d.sync += in_flight.eq(in_flight + took - gave)
        held = []
        for k, terms in enumerate(paths):
            occ = Signal(count_width, name=f"occupancy{k}")
            total = 0
            for t in terms:
                total = total + t
            m.d.comb += occ.eq(total)
            held.append(occ == in_flight)
        ok = held[0]
        for t in held[1:]:
            ok = ok & t
        m.d.comb += Assert(ok, "conserved")
        # proved too (an assert, not an assumption): the induction needs it
        m.d.comb += Assert(_all(lemmas), "issue_block_in_range")

    return Harness({"i_valid": 1, "i_payload": width, "o_ready": 1}, build)
