"""Formal specs of the learning core :class:`famnn.hw.learner.SFAMLearner` (docs/formal.md).

:func:`learner_spec` wraps one learner with free inputs on every port (commands, results'
ready, host writes and reads, reset) and asserts the invariants of issue 17 on its memories:

* ``weight_never_increases``: every weight of a committed category is at most what it was one
  clock before (``w <- min(I, w)`` is the only write to a committed category);
* ``count_within_capacity``: ``count <= capacity``, in every cycle (host writes included: a
  ``COUNT`` write is clamped);
* ``count_never_decreases``: ``count`` is at least what it was one clock before;
* ``label_never_changes``: the label of a committed category is what it was one clock before;
* ``refused_no_write``: a memory word or ``count`` changes only in a command that then delivers
  ``COMMITTED`` or ``ACCEPTED`` (the change is followed by that result, before any other
  command): so a refused sample changes no memory.

"Committed" is ``j < count`` in the cycle before. The host port is the one way, by design, to
change a committed word, its label or the count downwards: the weight, label and count
properties exclude the clock edges where a host write is taken (``wr.valid & wr.ready``), and
``refused_no_write`` excludes those and the edges of a reset cycle (a reset after the write
edge and before the result leaves the sample learnt unannounced: the learner's documented
reset behaviour). Host writes stay free inputs: the proofs cover every memory image a host can
write, then every learning sequence from it.

Each property is stated for one category ``j``, a free constant (``AnyConst``): the solver
proves it for every ``j`` at once, and the spec keeps the history of one word, not of the whole
memory (what Amaranth's and SymbiYosys's own memory and FIFO proofs do). The spec reads that word
through a comb read port it adds to ``dut.wmem`` and one to ``dut.lmem`` (observation only); the
learner itself is unchanged.

Mutations (:data:`LEARNER_MUTATIONS`) are made in the learner's own source: one textual edit
of ``SFAMLearner.elaborate``, compiled into a subclass (what mutation-testing tools do). An
edit that no longer finds its anchor raises an error, so a change of the learner cannot leave
a mutation silently empty.
"""

from __future__ import annotations

from amaranth import Cat, ResetSignal, Signal
from amaranth.asserts import AnyConst
from amaranth.hdl import Assert, Assume

from famnn.hw.learner import Outcome, SFAMLearner
from famnn.hw.proofs import (
    Harness,
    MutationAnchorError,
    _check_mutation,
    drive_streams,
    edit_source,
    free_stream_inputs,
    mutant_class,
)

LEARNER_PROPERTIES = (
    "weight_never_increases",
    "count_within_capacity",
    "count_never_decreases",
    "label_never_changes",
    "refused_no_write",
)

# mutation: (how, anchor, text, the property it must break). ``replace``: the anchor (found
# exactly once) becomes the text; ``insert``: the text's lines go after the line whose stripped
# content is the anchor, one level deeper.
LEARNER_MUTATIONS = {
    "max_update": (
        "replace",
        "Mux(I[k] < best_word.w[k], I[k], best_word.w[k])",
        "Mux(I[k] > best_word.w[k], I[k], best_word.w[k])",
        "weight_never_increases",
    ),
    "no_capacity_check": ("replace", "full = count == C", "full = Const(0)", "count_within_capacity"),
    "count_reset": (
        "replace",
        "count = Signal(index_width(C + 1), init=self.init_count, reset_less=True)",
        "count = Signal(index_width(C + 1), init=self.init_count)",
        "count_never_decreases",
    ),
    "relabel_on_mismatch": (
        "insert",
        "with m.Else():  # match tracking: the threshold just above this match, and search again",
        "m.d.comb += [wr_l.addr.eq(best.j // P), wr_l.en.eq(Const(1, P) << (best.j % P))]\n"
        "m.d.comb += [wr_l.data[q].eq(label) for q in range(P)]",
        "label_never_changes",
    ),
    "refused_writes": (
        "insert",
        "with m.If(full):",
        "m.d.comb += [wr_w.addr.eq(0), wr_w.en.eq(1), wr_w.data[0].w.eq(I), wr_w.data[0].norm.eq(spec.norm_I)]",
        "refused_no_write",
    ),
}


def learner_bmc_depth(*, capacity: int, parallel: int) -> int:
    """The BMC bound of the mutation runs: ``ceil(capacity / parallel) + 10`` cycles from reset,
    enough for a few host writes (a memory image, a count), one command through a whole scan and
    its decision, its write, and the cycle that sees it."""
    return -(-capacity // parallel) + 10


class LearnerMutationError(MutationAnchorError):
    """A mutation's anchor is not (or not once) in ``SFAMLearner.elaborate``: the learner changed."""


def _mutated_source(src: str, mutation: str) -> str:
    how, anchor, text, _ = LEARNER_MUTATIONS[mutation]
    return edit_source(
        src, how, anchor, text, what=f"learner mutation {mutation!r}", where="SFAMLearner.elaborate",
        error=LearnerMutationError,
    )  # fmt: skip


def mutant_learner_class(mutation: str) -> type:
    """A subclass of :class:`SFAMLearner` whose ``elaborate`` has the one edit of ``mutation``."""
    _check_mutation(mutation, LEARNER_MUTATIONS, "mutant_learner_class")
    how, anchor, text, _ = LEARNER_MUTATIONS[mutation]
    cls = mutant_class(
        SFAMLearner, "elaborate", how, anchor, text, what=f"learner mutation {mutation!r}", error=LearnerMutationError
    )
    cls.__name__ = f"SFAMLearner_{mutation}"
    return cls


def learner_spec(*, mutation: str | None = None, **learner_kw) -> Harness:
    """The learner invariants on ``SFAMLearner(**learner_kw)`` (an empty memory unless boot
    contents are given), with every port free: commands and their payloads, ``o.ready``, host
    writes and reads, ``rdata.ready`` and reset.

    ``mutation`` (one of :data:`LEARNER_MUTATIONS`) builds the learner from a mutated copy of
    its ``elaborate`` instead.
    """
    _check_mutation(mutation, LEARNER_MUTATIONS, "learner_spec")
    cls = SFAMLearner if mutation is None else mutant_learner_class(mutation)
    dut = cls(**learner_kw)
    C, P, B = dut.capacity, dut.parallel, dut.blocks
    # observation: the word and the label of one category, any one (a free constant)
    w_port = dut.wmem.read_port(domain="comb")
    l_port = dut.lmem.read_port(domain="comb")
    inputs = free_stream_inputs(dut)

    def build(m, h):
        m.submodules.dut = dut
        drive_streams(m, h, dut)
        # ``j``: any lane of the memories, the unused ones of the last word included
        j = Signal(range(B * P), name="tracked")
        m.d.comb += [j.eq(AnyConst(j.shape())), Assume(j < B * P)]
        m.d.comb += [w_port.addr.eq(j // P), l_port.addr.eq(j // P)]
        word = Signal.like(w_port.data[0], name="tracked_word")
        lab = Signal.like(l_port.data[0], name="tracked_label")
        m.d.comb += [word.eq(w_port.data[j % P]), lab.eq(l_port.data[j % P])]

        # One clock of history, reset-less (a reset clears neither the memories nor the count);
        # ``started`` marks that it holds a real cycle (not the initial values at step 0).
        def hist(v, name):
            s = Signal.like(v, name=name, reset_less=True)
            m.d.sync += s.eq(v)
            return s

        started = Signal(name="started", reset_less=True)
        m.d.sync += started.eq(1)
        was_word = hist(word, "was_word")
        was_lab = hist(lab, "was_label")
        was_count = hist(dut.count, "was_count")
        was_host = hist(dut.wr.valid & dut.wr.ready, "was_host_write")
        was_rst = hist(ResetSignal(), "was_reset")
        learning = started & ~was_host  # the edge into this cycle was not a host write
        committed = (j < C) & (j < was_count)

        M2 = 2 * dut.spec.m
        m.d.comb += Assert(
            ~learning | ~committed | _all([word.w[k] <= was_word.w[k] for k in range(M2)]), "weight_never_increases"
        )
        m.d.comb += Assert(dut.count <= C, "count_within_capacity")
        m.d.comb += Assert(~learning | (dut.count >= was_count), "count_never_decreases")
        m.d.comb += Assert(~learning | ~committed | (lab == was_lab), "label_never_changes")
        changed = (word.as_value() != was_word.as_value()) | (lab != was_lab) | (dut.count != was_count)
        # a learning write, not yet answered by its command's result
        pending = Signal(name="write_pending")
        wrote = Signal(name="wrote")
        m.d.comb += wrote.eq(pending | (learning & ~was_rst & changed))
        m.d.sync += pending.eq(wrote & ~(dut.o.valid & dut.o.ready))
        outcome = dut.o.payload.outcome
        answered = dut.o.valid & ((outcome == Outcome.COMMITTED) | (outcome == Outcome.ACCEPTED))
        m.d.comb += Assert(~wrote | answered, "refused_no_write")

    return Harness(inputs, build)


def _all(terms):
    """The conjunction of 1-bit terms, flat (a chain of ``&`` over hundreds of terms is too deep)."""
    return Cat(*terms).all()
