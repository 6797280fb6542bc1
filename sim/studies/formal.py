"""The formal proofs of the hardware, run and reported (``famnn formal``, docs/formal.md).

:func:`checks` lists what is proved: each :class:`Check` is one spec of :mod:`famnn.hw.proofs`
at one configuration, with the mutations that must make it fail. :func:`run_checks` proves each
property with :func:`famnn.hw.formal.prove`, then each mutation, and returns the report that
:func:`write_formal` writes as ``formal_report.json`` and ``formal_report.md``.

Two sets: ``quick`` (small widths and categories; what ``make test`` runs, a few minutes) and
the full set of ``make formal`` (adds the shipped spec's widths, the shipped classifiers and
famnn_nav at every ``P``).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import re
import shutil
import threading
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from amaranth.back import rtlil
from amaranth.lib import wiring
from tqdm import tqdm

from famnn.hw import formal, proofs, proofs_flow, proofs_learner, proofs_ports
from famnn.hw import regmap as hw_regmap
from famnn.hw.axi import FamnnAxi, regmap_parameters
from famnn.hw.learner import SFAMLearner
from famnn.hw.sfam import FAMNNClassifier
from famnn.hw.top import FamnnNav
from famnn.model.core import situations as S
from famnn.model.core.fixedpoint import FixedSpec
from famnn.model.core.io import atomic_write_text
from famnn.model.fixed import FixedModel, IntSFAM

# Properties that fail on the current design, each with the issue that will fix it. Their
# expected status is FAIL: a counterexample is recorded, and a pass would be reported as a change.
KNOWN_FAILING = {
    "no_accept_in_reset": "issue 14: a classifier's i.ready is high during reset (an input offered then is taken "
    "and lost); famnn_nav gates its input with a skid buffer whose ready is low in reset",
}


@dataclasses.dataclass
class Check:
    """One spec at one configuration.

    ``build(mutation)`` returns the spec; ``props`` selects its asserts (default all);
    ``mutations`` maps each mutation to the property it must break, checked in
    ``mutation_mode`` to ``mutation_depth`` (default: ``mode``, ``depth``); ``known_failing`` the
    properties that fail on the current design, with the reason. A ``probe`` measures whether the
    solver manages at all (the shipped sizes): a TIMEOUT is then an expected outcome, not an error.
    ``mutation_configs`` names, for a mutation that runs on a smaller design than the properties
    (see :func:`_stream_checks`' ``mutant``), that design's configuration, which its row reports.
    ``joint``: the properties prove only together (a law and the lemma its induction assumes):
    a joint run that times out is reported TIMEOUT for each, not split into runs of one property
    each, whose induction would fail for want of the others (UNKNOWN, a false alarm).
    """

    name: str
    group: str
    config: str
    build: Callable
    mode: str
    depth: int
    mutations: dict = dataclasses.field(default_factory=dict)
    known_failing: dict = dataclasses.field(default_factory=dict)
    timeout: int | None = None
    props: tuple | None = None
    mutation_mode: str | None = None
    mutation_depth: int | None = None
    probe: bool = False
    mutation_configs: dict = dataclasses.field(default_factory=dict)
    joint: bool = False


CONSERVATION_DEPTH = 2  # the law and its lemma close by 2-induction (docs/formal.md)

SMALL = dict(n=4, m=2, n_categories=8, n_classes=6, seed=1)

# The categories per classifier of the design that the output-register mutations of famnn_nav and
# famnn_axi at P = all run on (:func:`cut_model`): since issue 14's pipeline (latency 26) their
# BMC to 30 cycles on the shipped capacities (16 and 64 lanes, 161 multipliers) ran past 600 s
# without a counterexample; at two lanes each it fails in seconds (docs/formal.md).
MUTANT_CATEGORIES = 2


def cut_model(fixed: FixedModel, categories: int = MUTANT_CATEGORIES) -> FixedModel:
    """``fixed`` with only the first ``categories`` categories of FAMNN1 and of FAMNN2 (the
    shipped widths, NN3 and vigilances): a small famnn_nav (``capacity=(categories,) * 2``) with
    the same pipeline, ports and output register as the shipped one."""
    if isinstance(categories, bool) or not isinstance(categories, int) or categories < 1:
        raise ValueError(f"cut_model categories must be a positive integer, not {categories!r}")
    nets = []
    for net in (fixed.famnn1, fixed.famnn2):
        if categories > net.n_categories:
            raise ValueError(f"cut_model categories must be at most {net.n_categories} (a net's), not {categories}")
        d = net.to_dict() | {"weights": net.weights_[:categories].tolist(), "labels": net.labels_[:categories].tolist()}
        d.pop("capacity", None)
        nets.append(IntSFAM.from_dict(d, fixed.spec))
    return FixedModel(spec=fixed.spec, famnn1=nets[0], famnn2=nets[1], nn3=fixed.nn3, source=fixed.source)


def small_net():
    spec = FixedSpec(n=SMALL["n"], m=SMALL["m"])
    return spec, proofs.random_net(
        spec, n_categories=SMALL["n_categories"], n_classes=SMALL["n_classes"], seed=SMALL["seed"]
    )


def _reference_checks(spec: FixedSpec, rhos, *, direct: FixedSpec | None) -> list[Check]:
    cfg = f"n={spec.n} M={spec.m}"
    out = [
        Check(
            "complement_coder",
            "reference",
            cfg,
            lambda mu: proofs.complement_coder_spec(spec, mutation=mu),
            "bmc",
            1,
            {"off_by_one": "complement_coder"},
        ),
        Check(
            "min_sum",
            "reference",
            cfg,
            lambda mu: proofs.min_sum_spec(spec, mutation=mu),
            "bmc",
            1,
            {"flipped_compare": "min_sum"},
        ),
        Check(
            "choice",
            "reference",
            cfg + " expanded",
            lambda mu: proofs.choice_spec(spec, form="expanded", mutation=mu),
            "bmc",
            1,
            {"tie_wins": "choice"},
        ),
    ]
    if direct is not None:
        out.append(
            Check(
                "choice",
                "reference",
                f"n={direct.n} M={direct.m} direct",
                lambda mu: proofs.choice_spec(direct, form="direct", mutation=mu),
                "bmc",
                1,
                {"tie_wins": "choice"},
            )
        )
    for rho in rhos:
        out.append(
            Check(
                "vigilance",
                "reference",
                f"{cfg} rho={rho}",
                lambda mu, rho=rho: proofs.vigilance_spec(spec, rho=rho, mutation=mu),
                "bmc",
                1,
                {"off_by_one": "vigilance"},
            )
        )
    return out


def _p_checks(
    spec, net, n_classes, parallels, *, label, tag_width=1, mutate_at=None, timeout=None, probe=False
) -> list[Check]:
    out = []
    for P in parallels:
        lat = max(_latency(FAMNNClassifier(spec=spec, net=net, n_classes=n_classes, parallel=p)) for p in (1, P))
        out.append(
            Check(
                "p_equivalence",
                "p_equivalence",
                f"{label} C={net.n_categories} P={P} vs P=1",
                lambda mu, P=P: proofs.p_equivalence_spec(
                    spec, net, n_classes=n_classes, parallel=P, tag_width=tag_width, mutation=mu
                ),
                "prove",
                lat + 2,
                {"tie_wins": "eq_category"} if P == mutate_at else {},
                timeout=timeout,
                probe=probe,
            )
        )
    return out


def _latency(dut) -> int:
    """A design's latency; it is not elaborated, so its unused-elaboratable warnings are silenced."""
    for obj in (dut, *vars(dut).values()):
        if isinstance(obj, wiring.Component):
            obj._MustUse__silence = True
    return dut.latency


def _stream_checks(
    make_dut,
    *,
    name,
    config,
    timeout=None,
    probe=False,
    mutations=True,
    conservation_mutations=None,
    known_failing=None,
    conservation=True,
    extra_mutations=None,
    bound_margin=0,
    bound=None,
    mutant=None,
    mutant_config=None,
    extra_on_mutant=False,
) -> list[Check]:
    """valid_held, payload_stable, no_accept_in_reset by k-induction; no_duplicate, which two
    counters keep from closing by induction, and the mutations by BMC: two inputs through, back to
    back, and one cycle more. Exact conservation (``conserved``, with the lemma
    ``issue_block_in_range``) by 2-induction against the design's occupancy; its mutations
    (``conservation_mutations``, default ``mutations``) by BMC to the same bound; without
    ``conservation``, not. ``extra_mutations`` (name: (build, property)) are the design's own,
    by BMC; ``bound_margin`` cycles are added to the bound (famnn_axi's reset flip-flops), or
    ``bound`` replaces it. ``mutant`` (a smaller design, ``mutant_config``) is what the output
    register's mutations (:data:`famnn.hw.proofs.STREAM_MUTATIONS`) run on, when the design's own
    BMC to the bound does not finish; its rows say so. ``extra_on_mutant``: the
    ``extra_mutations`` build that smaller design too (their rows say so)."""
    if bound is None:  # a design with no fixed latency (the learner) gives its own
        dut = make_dut()
        bound = _latency(dut) + 2 * dut.interval + 2 + bound_margin
    extra = dict(extra_mutations or {})

    def build(mu):
        if mu in extra:
            return proofs.stream_contract_spec(extra[mu][0])
        return proofs.stream_contract_spec(make_dut if mu is None or mutant is None else mutant, mutation=mu)

    def on_mutant(mus) -> dict:
        small = set(proofs.STREAM_MUTATIONS) | (set(extra) if extra_on_mutant else set())
        return {mu: mutant_config for mu in mus if mu in small} if mutant is not None else {}

    muts = {mu: prop for mu, (_, prop) in proofs.STREAM_MUTATIONS.items()} if mutations else {}
    muts |= {mu: prop for mu, (_, prop) in extra.items()}
    inductive = ("valid_held", "payload_stable", "no_accept_in_reset")
    by_induction = {mu: p for mu, p in muts.items() if p in inductive}
    by_bmc = {mu: p for mu, p in muts.items() if p == "no_duplicate"}
    out = [
        Check(
            name,
            "stream",
            config,
            build,
            "prove",
            3,
            by_induction,
            known_failing=dict(KNOWN_FAILING if known_failing is None else known_failing),
            props=inductive,
            mutation_mode="bmc",
            mutation_depth=bound,
            timeout=timeout,
            mutation_configs=on_mutant(by_induction),
        ),
        Check(
            name,
            "stream",
            config,
            build,
            "bmc",
            bound,
            by_bmc,
            props=("no_duplicate",),
            timeout=timeout,
            probe=probe,
            mutation_configs=on_mutant(by_bmc),
        ),
    ]
    if not conservation:
        return out
    flow = (
        {mu: "conserved" for mu in proofs_flow.FLOW_MUTATIONS}
        if (mutations if conservation_mutations is None else conservation_mutations)
        else {}
    )

    def flow_build(mu):
        return proofs_flow.conservation_spec(make_dut if mu is None or mutant is None else mutant, mutation=mu)

    return out + [
        Check(
            name, "stream", config, flow_build, "prove", CONSERVATION_DEPTH, flow,
            props=proofs_flow.FLOW_PROPERTIES, mutation_mode="bmc", mutation_depth=bound, timeout=timeout,
            mutation_configs=on_mutant(flow), joint=True,
        ),
    ]  # fmt: skip


# The learner's small configurations (n, M, capacity, P, epsilon), as in tests/hw/test_formal_learner.py:
# P = 1 and 2, a P that does not divide the capacity (an unused lane) and step 0 (the extra
# comparator); the mutations run on the second.
LEARNER_SMALL = ((2, 2, 2, 1, 0.01), (2, 2, 4, 2, 0.01), (4, 2, 3, 2, 0.0))
LEARNER_INDUCTION_DEPTH = 2  # one clock of history: 2-induction closes
# At the shipped widths, the mutations whose counterexample needs a full memory (a scan of
# capacity / P blocks from reset) time out at P = 1 (no_capacity_check: over 300 s at capacity
# 16); they run on the small configurations only.
LEARNER_SHIPPED_MUTATIONS = ("max_update", "count_reset", "relabel_on_mismatch")


def _learner_check(spec, *, capacity, n_classes, rho, epsilon, parallel, mutations, timeout=None, probe=False):
    kw = dict(
        spec=spec,
        capacity=capacity,
        n_classes=n_classes,
        theta=spec.vigilance_threshold(rho),
        step=spec.tracking_step(epsilon),
        parallel=parallel,
    )
    muts = {mu: prop for mu, (*_, prop) in proofs_learner.LEARNER_MUTATIONS.items() if mu in mutations}
    return Check(
        "learner",
        "learner",
        f"n={spec.n} M={spec.m} C={capacity} K={n_classes} P={parallel} theta={kw['theta']} step={kw['step']}",
        lambda mu: proofs_learner.learner_spec(mutation=mu, **kw),
        "prove",
        LEARNER_INDUCTION_DEPTH,
        muts,
        mutation_mode="bmc",
        mutation_depth=proofs_learner.learner_bmc_depth(capacity=capacity, parallel=parallel),
        timeout=timeout,
        probe=probe,
    )


def _learner_checks(*, fixed: FixedModel | None, full: bool, timeout=None) -> list[Check]:
    """The learner invariants: the small configurations; with ``full`` and ``fixed``, the shipped
    widths with FAMNN1's vigilance and capacity 16 (P = 1, 4, 16) and FAMNN2's with capacity 64
    (P = 1, 16), the capacities of docs/learning-hw.md; the mutations of
    :data:`LEARNER_SHIPPED_MUTATIONS` at P = 1 (at P = 4 a BMC run takes minutes: the search's
    lanes, not the invariants, are what costs). P = 16 (16 lanes of
    multipliers in the induction step: minutes) is a probe, a TIMEOUT there is an outcome."""
    out = [
        _learner_check(
            FixedSpec(n=n, m=m),
            capacity=c,
            n_classes=3,
            rho=0.5,
            epsilon=e,
            parallel=p,
            mutations=proofs_learner.LEARNER_MUTATIONS if k == 1 else (),
        )
        for k, (n, m, c, p, e) in enumerate(LEARNER_SMALL)
    ]
    if full and fixed is not None:
        fs, f1, f2 = fixed.spec, fixed.famnn1, fixed.famnn2
        for P in (1, 4, 16):
            out.append(
                _learner_check(
                    fs, capacity=16, n_classes=S.N_TARGET_CLASSES, rho=f1.rho, epsilon=f1.epsilon, parallel=P,
                    mutations=LEARNER_SHIPPED_MUTATIONS if P == 1 else (), timeout=timeout, probe=P == 16,
                )
            )  # fmt: skip
        for P in (1, 16):
            out.append(
                _learner_check(
                    fs, capacity=64, n_classes=S.N_OBSTACLE_CLASSES, rho=f2.rho, epsilon=f2.epsilon, parallel=P,
                    mutations=LEARNER_SHIPPED_MUTATIONS if P == 1 else (), timeout=timeout, probe=P == 16,
                )
            )  # fmt: skip
    return out


def _skid_checks() -> list[Check]:
    """famnn_nav's input skid buffer: the stream contracts by k-induction, ``no_duplicate`` and
    ``in_order`` (every item once, in order) by BMC, each mutation by BMC."""
    build = lambda mu: proofs.skid_buffer_spec(mutation=mu)  # noqa: E731
    muts = {mu: prop for mu, (_, prop) in proofs.SKID_MUTATIONS.items()}
    inductive = ("valid_held", "payload_stable", "no_accept_in_reset")
    config = "payload 3 bits"
    return [
        Check("skid_buffer", "stream", config, build, "prove", 3, {mu: p for mu, p in muts.items() if p in inductive},
              props=inductive, mutation_mode="bmc", mutation_depth=12),
        Check("skid_buffer", "stream", config, build, "bmc", 10, {mu: p for mu, p in muts.items() if p == "in_order"},
              props=("no_duplicate", "in_order")),
    ]  # fmt: skip


HOST_BMC_DEPTH = 12  # a read answered in 2 cycles (classifier, learner): a dozen cycles of requests


def _host_checks(
    make_dut,
    *,
    name,
    config,
    mutations,
    bound=HOST_BMC_DEPTH,
    inductive=proofs_ports.HOST_INDUCTIVE,
    timeout=None,
    read_timeout=None,
    read_probe=False,
) -> list[Check]:
    """The host port's stream contracts (:func:`famnn.hw.proofs_ports.host_port_spec`): the word on
    ``rdata`` held and stable, no request taken in reset, by k-induction; one read outstanding by
    BMC to ``bound`` (stopped after ``read_timeout`` seconds, default ``timeout``; with
    ``read_probe`` a feasibility probe, whose TIMEOUT is expected); each of
    ``mutations`` (of :data:`famnn.hw.proofs_ports.HOST_MUTATIONS`) by BMC."""
    build = lambda mu: proofs_ports.host_port_spec(make_dut, mutation=mu)  # noqa: E731
    muts = {mu: proofs_ports.HOST_MUTATIONS[mu][-1] for mu in mutations}
    return [
        Check(name, "host", config, build, "prove", proofs_ports.HOST_PROVE_DEPTH,
              {mu: p for mu, p in muts.items() if p in inductive},
              props=inductive, mutation_mode="bmc", mutation_depth=bound, timeout=timeout),
        Check(name, "host", config, build, "bmc", bound,
              {mu: p for mu, p in muts.items() if p not in inductive},
              props=("one_read_outstanding",), timeout=read_timeout or timeout, probe=read_probe),
    ]  # fmt: skip


# famnn_nav_host's one_read_outstanding: BMC to the core's latency + 4 cycles (a read waits for
# a quiet core, then a second request during the wait): 30 on the shipped core, 20 on the cut one
NAV_HOST_BMC_MARGIN = 4
NAV_HOST_READ_TIMEOUT_FACTOR = 3  # famnn_nav_host's one_read_outstanding: 3 x the timeout
LITE_BMC_DEPTH = 12  # a write answered in 2 cycles after AW and W, a read in 3: a few of each


def _lite_checks(fixed: FixedModel, *, timeout=None) -> list[Check]:
    """famnn_axi's AXI4-Lite channels (:func:`famnn.hw.proofs_ports.axi_lite_spec`) at the shipped
    model, P = all: the contracts and their lemma by k-induction, the response count and each
    mutation of :data:`famnn.hw.proofs_ports.LITE_MUTATIONS` by BMC."""
    rm = hw_regmap.load(parameters=regmap_parameters(0xACE1))
    build = lambda mu: proofs_ports.axi_lite_spec(lambda: FamnnAxi(fixed=fixed, regmap=rm, parallel="all"), mutation=mu)  # noqa: E731
    muts = {mu: prop for mu, (*_, prop) in proofs_ports.LITE_MUTATIONS.items()}
    config = f"shipped n={fixed.spec.n} P=all, streams free"
    return [
        Check("famnn_axi_lite", "stream", config, build, "prove", 3, muts, props=proofs_ports.LITE_INDUCTIVE,
              mutation_mode="bmc", mutation_depth=LITE_BMC_DEPTH, timeout=timeout),
        Check("famnn_axi_lite", "stream", config, build, "bmc", LITE_BMC_DEPTH,
              props=("lite_no_response_unasked",), timeout=timeout),
    ]  # fmt: skip


def checks(*, full: bool, fixed: FixedModel | None = None, timeout: int = 600) -> list[Check]:
    """The checks of the quick set, or with ``full`` the set of ``make formal``; each stops after
    ``timeout`` seconds.

    ``fixed``: the shipped integer model (famnn_nav's stream contracts, and in the full set the
    reference proofs at its widths and the P-equivalence of its classifiers); without it, those
    are left out.
    """
    spec, net = small_net()
    nc = SMALL["n_classes"]
    out = _reference_checks(spec, [0.5, 0.7], direct=FixedSpec(n=2, m=2))
    out += _p_checks(spec, net, nc, [2, 4, 8], label=f"n={spec.n} M={spec.m}", mutate_at=4)
    out += _stream_checks(
        lambda: FAMNNClassifier(spec=spec, net=net, n_classes=nc, parallel=2),
        name="classifier",
        config=f"n={spec.n} M={spec.m} C={net.n_categories} P=2",
    )
    out += _skid_checks()
    out += _host_checks(
        lambda: FAMNNClassifier(spec=spec, net=net, n_classes=nc, parallel=2, host=True),
        name="classifier_host",
        config=f"n={spec.n} M={spec.m} C={net.n_categories} P=2",
        mutations=("accept_in_reset", "read_over_held_word", "rdata_drop"),
    )
    ls = FixedSpec(n=2, m=2)

    def learner():
        theta, step = ls.vigilance_threshold(0.5), ls.tracking_step(0.01)
        return SFAMLearner(spec=ls, capacity=4, n_classes=3, theta=theta, step=step, parallel=2)

    # The learner's command and result streams: the contracts, and its reset gate removed.
    out += _stream_checks(
        learner,
        name="learner_streams",
        config=f"n={ls.n} M={ls.m} C=4 K=3 P=2",
        mutations=False,
        conservation=False,
        known_failing={},
        bound=16,  # a command and its result take a few cycles at C = 4, P = 2: a dozen commands
        extra_mutations={
            "learner_accept_in_reset": (
                lambda: proofs_ports.host_mutant(learner(), "learner_accept_in_reset"),
                "no_accept_in_reset",
            )
        },
    )
    out += _host_checks(
        learner,
        name="learner_host",
        config=f"n={ls.n} M={ls.m} C=4 K=3 P=2",
        mutations=("learner_accept_in_reset",),
    )
    if fixed is not None:
        cut, k = cut_model(fixed), MUTANT_CATEGORIES
        cut_config = f"shipped n={fixed.spec.n} P=all, {k} categories per classifier (capacity {k},{k})"

        def cut_nav():
            return FamnnNav(fixed=cut, parallel="all", capacity=(k, k))

        out += _stream_checks(
            lambda: FamnnNav(fixed=fixed, parallel="all"),
            name="famnn_nav",
            config=f"shipped n={fixed.spec.n} P=all",
            conservation_mutations=False,  # minutes each; the classifier's run in the quick set
            known_failing={},
            mutant=cut_nav,
            mutant_config=cut_config,
        )
    out += _learner_checks(fixed=fixed, full=full, timeout=timeout)
    if not full:
        return _with_timeout(out, timeout)
    if fixed is not None:
        fs = fixed.spec
        out += _reference_checks(fs, sorted({fixed.famnn1.rho, fixed.famnn2.rho}), direct=FixedSpec(n=3, m=2))
        out += _stream_checks(
            lambda: FamnnNav(fixed=fixed, parallel=1),
            name="famnn_nav",
            config=f"shipped n={fs.n} P=1",
            timeout=timeout,
            probe=True,
            mutations=False,  # BMC to its bound (106 cycles) does not finish; P=all has them
            known_failing={},
        )
        out += _stream_checks(
            lambda: proofs.AxiStreamView(fixed=fixed, parallel="all"),
            name="famnn_axi",
            config=f"shipped n={fs.n} P=all, AXI4-Lite idle",
            timeout=timeout,
            known_failing={},
            conservation=False,  # the occupancy is famnn_nav's; famnn_axi adds no storage on the streams
            mutations=True,
            # famnn_axi's own mutations (edits of FamnnAxi.elaborate) on the cut core too: on the
            # shipped one, port_gate_only's BMC to 34 cycles timed out at a load of 5 to 9
            extra_mutations={
                mu: (
                    functools.partial(proofs.AxiStreamView, fixed=cut, parallel="all", mutation=mu, capacity=(k, k)),
                    prop,
                )
                for mu, (*_, prop) in proofs.AXI_MUTATIONS.items()
            },
            extra_on_mutant=True,
            bound_margin=4,
            mutant=lambda: proofs.AxiStreamView(fixed=cut, parallel="all", capacity=(k, k)),
            mutant_config=f"{cut_config}, AXI4-Lite idle",
        )
        out += _lite_checks(fixed, timeout=timeout)
        out += _host_checks(
            lambda: FamnnNav(fixed=fixed, parallel="all"),
            name="famnn_nav_host",
            config=f"shipped n={fs.n} P=all",
            mutations=("second_read", "tables_rdata_drop"),
            bound=_latency(FamnnNav(fixed=fixed, parallel="all")) + NAV_HOST_BMC_MARGIN,
            inductive=proofs_ports.HOST_NAV_INDUCTIVE,
            timeout=timeout,
            # BMC to 30 cycles of the whole shipped core: 430 s before issue 14's pipeline, over
            # 1,800 s after it (docs/formal.md): a probe there, and proved on the cut core below
            read_timeout=NAV_HOST_READ_TIMEOUT_FACTOR * timeout,
            read_probe=True,
        )
        out += _host_checks(
            cut_nav,
            name="famnn_nav_host",
            config=cut_config,
            mutations=(),
            # its latency is 17 cycles (27 shipped; 16 and 26 before NN3's `words` stage, when BMC to 30
            # timed out at step 28 after 600 s)
            bound=_latency(cut_nav()) + NAV_HOST_BMC_MARGIN,
            inductive=proofs_ports.HOST_NAV_INDUCTIVE,
            timeout=timeout,
        )[1:]  # its BMC; the inductive contracts are proved on the shipped core
        c1 = fixed.famnn1.n_categories
        out += _p_checks(
            fs, fixed.famnn1, S.N_TARGET_CLASSES, [c1], label=f"shipped FAMNN1 n={fs.n}", timeout=timeout, probe=True
        )
        c2 = fixed.famnn2.n_categories
        out += _p_checks(
            fs,
            fixed.famnn2,
            S.N_OBSTACLE_CLASSES,
            [math.ceil(c2 / 4)],
            label=f"shipped FAMNN2 n={fs.n}",
            tag_width=2,
            timeout=timeout,
            probe=True,
        )
    return _with_timeout(out, timeout)


def _with_timeout(items: list[Check], timeout: int) -> list[Check]:
    """Every check stops after ``timeout`` seconds (a TIMEOUT row, reported as unexpected)."""
    return [c if c.timeout else dataclasses.replace(c, timeout=timeout) for c in items]


def _row(
    check: Check, mutation, res: formal.ProofResult, expected: str, reason: str | None, out: Path, reused: bool = False
) -> dict:
    vcd = None
    if res.vcd:
        try:
            vcd = str(Path(res.vcd).relative_to(out.resolve()))
        except ValueError:
            vcd = res.vcd
    return {
        "check": check.name,
        "group": check.group,
        "config": check.mutation_configs.get(mutation, check.config),
        "mutation": mutation,
        "property": res.prop,
        "mode": res.mode,
        "depth": res.depth,
        "solver": res.solver,
        "expected": expected,
        "status": res.status,
        "ok": res.status == expected or (check.probe and mutation is None and res.status == "TIMEOUT"),
        "probe": check.probe,
        "cex_depth": res.cex_depth,
        "vcd": vcd,
        "induction_only": res.induction_only,
        "shared_run": res.shared,
        "time_s": res.time_s,
        "note": reason,
        "reused": reused,
    }


_SRC = re.compile(r"^ *attribute \\src .*\n", re.M)


class _Earlier:
    """An earlier run's report and work files, for :func:`run_checks`' ``reuse``."""

    def __init__(self, out: Path):
        path = out / "formal_report.json"
        try:
            self.report_rows = json.loads(path.read_text())["rows"]
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"run_checks reuse must be the output directory of a famnn formal run: {path}: {e}") from e
        self.work = out / "work"

    def results(self, check: Check, mu, job: str, il: str, *, props, mode, depth, solver, out: Path):
        """The earlier results of this run, with its work files copied to ``out``; or None when
        the design, the proof script or the outcome (TIMEOUT, ERROR) asks for a new proof. The
        expected status is the current check's (a property may have become known to fail)."""
        try:
            old_il = (self.work / f"{job}.il").read_text()
            old_sby = (self.work / f"{job}.sby").read_text()
        except OSError:
            return None
        named, props, sby = formal.work_files(
            il, name=job, props=props, mode=mode, depth=depth, solver=solver, timeout=check.timeout
        )
        if old_sby != sby or _SRC.sub("", old_il) != _SRC.sub("", named):
            return None
        config = check.mutation_configs.get(mu, check.config)
        wanted = set(props)
        rows = [
            r
            for r in self.report_rows
            if (r["group"], r["check"], r["config"], r["mutation"]) == (check.group, check.name, config, mu)
            and r["property"] in wanted
        ]
        if {r["property"] for r in rows} != wanted or len(rows) != len(wanted):
            return None
        # A timeout depends on the machine's load: proved again, but for a probe's (its expected outcome).
        if any(r["status"] == "ERROR" or (r["status"] == "TIMEOUT" and not check.probe) for r in rows):
            return None
        work = out / "work"
        if self.work.resolve() != work.resolve():
            work.mkdir(parents=True, exist_ok=True)
            tasks = {f"{job}_{t}" for t in (*wanted, "all")}
            for f in self.work.iterdir():
                if f.is_dir() and f.name in tasks:
                    shutil.copytree(f, work / f.name, dirs_exist_ok=True)
                elif f.name in (f"{job}.il", f"{job}.sby"):
                    shutil.copy2(f, work / f.name)
        by_prop = {r["property"]: r for r in rows}
        return [
            formal.ProofResult(
                job, p, r["mode"], r["depth"], r["solver"], r["status"], r["time_s"], r["cex_depth"],
                None if r["vcd"] is None else str((out / r["vcd"]).resolve()), r["induction_only"], r["shared_run"],
            )
            for p in props
            for r in [by_prop[p]]
        ]  # fmt: skip


def _job_name(check: Check, mu: str | None) -> str:
    """The file name of a run's work files (``work/<name>*``)."""
    config = check.mutation_configs.get(mu, check.config)
    key = f"{check.group}_{check.name}_{config}_{'_'.join(check.props or ())}"
    key = key.replace(" ", "_").replace("=", "")
    key = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in key)
    return key + (f"__{mu}" if mu else "")


def run_checks(
    items: list[Check],
    *,
    out,
    solver: str = "boolector",
    mutations: bool = True,
    progress: bool = True,
    jobs: int = 1,
    reuse=None,
) -> dict:
    """Prove every property of every check, then each mutation (only its target property).

    Returns ``{"rows": [...], "summary": {...}}``; a row is one property of one run, with the
    status it is expected to have (``PASS``; ``FAIL`` for a known failing property and for the
    target of a mutation) and ``ok`` when it has it. ``jobs`` runs that many yowasp-sby proofs at
    once (threads: each proof is a subprocess; elaboration and RTLIL conversion hold a lock); the
    rows keep the order of the runs whatever the order they finish in.

    ``reuse``: the output directory of an earlier run. A run whose design and proof script are
    those of that run's (its work files ``<name>.il``, with Amaranth's ``src`` attributes left
    out, and ``<name>.sby``) takes that run's rows (``reused``) and work files instead of
    proving again; a run whose rows there are TIMEOUT or ERROR, which depend on the machine, is
    proved again (but a feasibility probe's TIMEOUT, its expected outcome). So after a change
    only the designs it changed are proved (docs/formal.md).
    """
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"run_checks jobs must be a positive integer, not {jobs!r}")
    out = Path(out)
    work = out / "work"
    earlier = None if reuse is None else _Earlier(Path(reuse))
    runs = [(c, None) for c in items] + ([(c, mu) for c in items for mu in c.mutations] if mutations else [])
    build_lock = threading.Lock()

    names = [_job_name(check, mu) for check, mu in runs]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"run_checks: two runs would share the work files of {twice}; give them different configs")

    def one(i: int) -> list[dict]:
        (check, mu), job = runs[i], names[i]
        props = [check.mutations[mu]] if mu else check.props
        mode, depth = check.mode, check.depth
        if mu:
            mode, depth = check.mutation_mode or mode, check.mutation_depth or depth
        with build_lock:
            il = rtlil.convert(check.build(mu))
        results = None
        if earlier is not None:
            results = earlier.results(check, mu, job, il, props=props, mode=mode, depth=depth, solver=solver, out=out)
        reused = results is not None
        results = results or formal.prove(
            None,
            il=il,
            name=job,
            workdir=work,
            mode=mode,
            depth=depth,
            solver=solver,
            timeout=check.timeout,
            props=props,
            split_after_timeout=not (check.probe or check.joint),
        )
        rows = []
        for r in results:
            if mu:
                expected, reason = "FAIL", f"mutation {mu} must break {r.prop}"
            elif r.prop in check.known_failing:
                expected, reason = "FAIL", check.known_failing[r.prop]
            elif check.probe:
                expected, reason = "PASS", "feasibility probe at the shipped size: PASS or TIMEOUT"
            else:
                expected, reason = "PASS", None
            rows.append(_row(check, mu, r, expected, reason, out, reused))
        return rows

    if runs:  # the shims and the yowasp tools' first-call banner, once before the threads start
        work.mkdir(parents=True, exist_ok=True)
        formal.warm_up(str(work.resolve() / "bin"))
    done: list[list[dict] | None] = [None] * len(runs)
    with (
        ThreadPoolExecutor(max_workers=jobs) as pool,
        tqdm(total=len(runs), desc="formal", unit="proof", disable=not progress) as bar,
    ):
        futures = {pool.submit(one, i): i for i in range(len(runs))}
        try:
            for fut in as_completed(futures):
                done[futures[fut]] = fut.result()
                bar.update()
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise
    rows = [row for part in done for row in part]
    summary = {
        "properties": sum(1 for r in rows if r["mutation"] is None),
        "proved": sum(1 for r in rows if r["mutation"] is None and r["status"] == "PASS"),
        "known_failing": sum(1 for r in rows if r["mutation"] is None and r["expected"] == "FAIL" and r["ok"]),
        "mutations": sum(1 for r in rows if r["mutation"] is not None),
        "mutations_caught": sum(1 for r in rows if r["mutation"] is not None and r["ok"]),
        "unexpected": sum(1 for r in rows if not r["ok"]),
        "timeouts": sum(1 for r in rows if r["status"] == "TIMEOUT"),
        "time_s": round(sum(r["time_s"] for r in rows if not r["reused"]), 1),
        "reused": sum(1 for r in rows if r["reused"]),
        "solver": solver,
    }
    return {"rows": rows, "summary": summary}


def formal_table(report: dict) -> str:
    """The report as a Markdown table, one row per property and run."""
    s = report["summary"]
    lines = [
        "# Formal proofs (famnn formal)",
        "",
        f"{s['proved']} of {s['properties']} properties proved, {s['known_failing']} known to fail "
        f"(expected), {s['mutations_caught']} of {s['mutations']} mutations caught, "
        f"{s['timeouts']} timed out, {s['unexpected']} unexpected; {s['time_s']} s in yowasp-sby ({s['solver']})"
        + (
            f"; {s['reused']} rows reused from an earlier run of the same designs (time *r*)."
            if s.get("reused")
            else "."
        ),
        "",
        "| group | check | configuration | mutation | property | mode | depth | status | expected | cex step"
        " | time (s) | counterexample |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in report["rows"]:
        cex = "" if r["cex_depth"] is None else str(r["cex_depth"])
        mark = "" if r["ok"] else " **(unexpected)**"
        t = f"{r['time_s']} r" if r.get("reused") else r["time_s"]
        lines.append(
            f"| {r['group']} | {r['check']} | {r['config']} | {r['mutation'] or ''} | {r['property']} | {r['mode']}"
            f" | {r['depth']} | {r['status']}{mark} | {r['expected']} | {cex} | {t} | {r['vcd'] or ''} |"
        )
    notes = sorted({r["note"] for r in report["rows"] if r["note"] and r["mutation"] is None})
    if notes:
        lines += ["", "Known failing:", ""] + [f"- {n}" for n in notes]
    return "\n".join(lines)


def write_formal(report: dict, out) -> None:
    out = Path(out)
    atomic_write_text(out / "formal_report.json", json.dumps(report, indent=2) + "\n")
    atomic_write_text(out / "formal_report.md", formal_table(report) + "\n")
