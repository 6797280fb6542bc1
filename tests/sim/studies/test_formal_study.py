"""famnn formal: the report of the proofs (famnn.sim.studies.formal), and the command."""

import dataclasses
import json
from pathlib import Path

import pytest
from amaranth.back import rtlil
from click.testing import CliRunner

from famnn.hw import formal, proofs, proofs_flow, proofs_learner, proofs_ports
from famnn.model.core.fixedpoint import FixedSpec
from famnn.sim import cli
from famnn.sim.studies import formal as study

SPEC = FixedSpec(n=4, m=2)


def vigilance_check(*, broken=False, known_failing=None, config="n=4 M=2 rho=0.5"):
    """A cheap check: the vigilance test against its reference, or (``broken``) its off-by-one mutant."""
    return study.Check(
        "vigilance",
        "reference",
        config,
        lambda mu: proofs.vigilance_spec(SPEC, rho=0.5, mutation="off_by_one" if broken else mu),
        "bmc",
        1,
        {} if broken else {"off_by_one": "vigilance"},
        known_failing=known_failing or {},
    )


def test_report_has_each_property_and_each_mutation(tmp_path):
    rep = study.run_checks([vigilance_check()], out=tmp_path, progress=False)
    proof, mutant = rep["rows"]
    assert (proof["mutation"], proof["status"], proof["expected"], proof["ok"]) == (None, "PASS", "PASS", True)
    assert (mutant["mutation"], mutant["status"], mutant["expected"], mutant["ok"]) == (
        "off_by_one",
        "FAIL",
        "FAIL",
        True,
    )
    assert mutant["cex_depth"] == 0 and (tmp_path / mutant["vcd"]).is_file()
    s = rep["summary"]
    assert (s["properties"], s["proved"], s["mutations"], s["mutations_caught"], s["unexpected"]) == (1, 1, 1, 1, 0)


def test_known_failing_property_is_expected_to_fail(tmp_path):
    rep = study.run_checks(
        [vigilance_check(broken=True, known_failing={"vigilance": "a reason"})], out=tmp_path, progress=False
    )
    (row,) = rep["rows"]
    assert (row["status"], row["expected"], row["ok"], row["note"]) == ("FAIL", "FAIL", True, "a reason")
    assert rep["summary"]["known_failing"] == 1


def test_quick_set_covers_every_kind_and_every_mutation():
    items = study.checks(full=False)
    assert {c.group for c in items} == {"reference", "p_equivalence", "stream", "learner", "host"}
    assert {c.name for c in items if c.group == "reference"} == {"complement_coder", "min_sum", "choice", "vigilance"}
    targets = {p for c in items for p in c.mutations.values()}
    assert targets >= {
        "complement_coder",
        "min_sum",
        "choice",
        "vigilance",
        "eq_category",
        *proofs.STREAM_MUTATION_TARGETS,
        *proofs_learner.LEARNER_PROPERTIES,
        "conserved",
        *proofs_ports.HOST_INDUCTIVE,
    }
    host = {mu for c in items if c.group == "host" for mu in c.mutations}
    # famnn_nav's run in the full set
    assert host == set(proofs_ports.HOST_MUTATIONS) - {"second_read", "tables_rdata_drop"}
    conservation = [c for c in items if c.props == proofs_flow.FLOW_PROPERTIES]
    assert [(c.name, c.mode, bool(c.mutations)) for c in conservation] == [
        ("classifier", "prove", True),
    ]


def test_full_set_proves_the_learner_at_the_shipped_widths(model):
    fixed = model.fixed["quantised"]
    learner = [c for c in study.checks(full=True, fixed=fixed) if c.group == "learner"]
    shipped = [c.config.split(" theta")[0] for c in learner if c.config.startswith(f"n={fixed.spec.n} ")]
    assert shipped == [
        f"n={fixed.spec.n} M={fixed.spec.m} C=16 K=6 P=1",
        f"n={fixed.spec.n} M={fixed.spec.m} C=16 K=6 P=4",
        f"n={fixed.spec.n} M={fixed.spec.m} C=16 K=6 P=16",
        f"n={fixed.spec.n} M={fixed.spec.m} C=64 K=30 P=1",
        f"n={fixed.spec.n} M={fixed.spec.m} C=64 K=30 P=16",
    ]
    assert all((c.mode, c.depth, c.mutation_mode) == ("prove", 2, "bmc") for c in learner)
    with_mutations = [c for c in learner if c.mutations]
    assert len(with_mutations) == 3
    assert [c.config.split(" theta")[0].split(" ")[-1] for c in with_mutations] == ["P=2", "P=1", "P=1"]
    small, *shipped_muts = with_mutations
    assert set(small.mutations.values()) == set(proofs_learner.LEARNER_PROPERTIES)
    assert all(set(c.mutations) == set(study.LEARNER_SHIPPED_MUTATIONS) for c in shipped_muts)


@pytest.mark.parametrize("broken, code", [(False, 0), (True, 1)], ids=["expected", "unexpected"])
def test_cli_writes_report_and_fails_on_an_unexpected_status(tmp_path, monkeypatch, broken, code):
    monkeypatch.setattr(study, "checks", lambda **kw: [vigilance_check(broken=broken)])
    res = CliRunner().invoke(cli.main, ["formal", "--out", str(tmp_path)])
    assert res.exit_code == code, res.output
    rep = json.loads(Path(tmp_path / "formal_report.json").read_text())
    assert rep["rows"][0]["property"] == "vigilance"
    assert "| reference | vigilance |" in (tmp_path / "formal_report.md").read_text()
    if broken:
        assert "1 properties did not have their expected status" in res.output


def test_full_set_proves_famnn_navs_host_port(model):
    fixed = model.fixed["quantised"]
    host = [c for c in study.checks(full=True, fixed=fixed) if c.name == "famnn_nav_host"]
    k = study.MUTANT_CATEGORIES
    cut = f"shipped n={fixed.spec.n} P=all, {k} categories per classifier (capacity {k},{k})"
    k_ind = proofs_ports.HOST_PROVE_DEPTH
    assert [(c.config, c.mode, c.depth, c.props, c.probe) for c in host] == [
        (f"shipped n={fixed.spec.n} P=all", "prove", k_ind, proofs_ports.HOST_NAV_INDUCTIVE, False),
        (f"shipped n={fixed.spec.n} P=all", "bmc", 39 + study.NAV_HOST_BMC_MARGIN, ("one_read_outstanding",), True),
        (cut, "bmc", 19 + study.NAV_HOST_BMC_MARGIN, ("one_read_outstanding",), False),
    ]
    assert host[0].mutations == {"tables_rdata_drop": "rdata_valid_held"}
    assert host[1].mutations == {"second_read": "one_read_outstanding"} and host[2].mutations == {}
    # the whole shipped core to 43 cycles (a probe): three timeouts for the read's BMC, one for the rest
    assert [c.timeout for c in host] == [600, 600 * study.NAV_HOST_READ_TIMEOUT_FACTOR, 600]


def test_output_register_mutations_at_p_all_run_on_the_cut_design(model):
    fixed = model.fixed["quantised"]
    items = [c for c in study.checks(full=True, fixed=fixed) if c.name in ("famnn_nav", "famnn_axi")]
    k = study.MUTANT_CATEGORIES
    cut = f"shipped n={fixed.spec.n} P=all, {k} categories per classifier (capacity {k},{k})"
    on_cut = {(c.name, mu): cfg for c in items if c.config.startswith(f"shipped n={fixed.spec.n} P=all")
              for mu, cfg in c.mutation_configs.items()}  # fmt: skip
    assert on_cut == {
        **{("famnn_nav", mu): cut for mu in proofs.STREAM_MUTATIONS},
        **{("famnn_axi", mu): f"{cut}, AXI4-Lite idle" for mu in (*proofs.STREAM_MUTATIONS, *proofs.AXI_MUTATIONS)},
    }
    # a mutation's design is named only where the mutation runs
    assert all(set(c.mutation_configs) <= set(c.mutations) for c in items)
    # each names its own work files
    names = [study._job_name(c, mu) for c in items for mu in c.mutations]
    assert len(names) == len(set(names))
    # the property runs build the shipped design, the mutation runs the cut one (a fraction of its size)
    (stream,) = [c for c in items if c.name == "famnn_nav" and c.mutation_configs and "valid_held" in c.props]
    shipped, mutant = (len(rtlil.convert(stream.build(mu))) for mu in (None, "dropped_stall"))
    assert mutant < shipped / 4, (mutant, shipped)


def test_cut_model_keeps_the_first_categories(model):
    fixed = model.fixed["quantised"]
    cut = study.cut_model(fixed, 3)
    for a, b in ((cut.famnn1, fixed.famnn1), (cut.famnn2, fixed.famnn2)):
        assert a.n_categories == 3 and (a.weights_ == b.weights_[:3]).all() and (a.labels_ == b.labels_[:3]).all()
        assert (a.rho, a.epsilon) == (b.rho, b.epsilon)
    assert cut.nn3 is fixed.nn3 and cut.spec == fixed.spec


@pytest.mark.parametrize("k, message", [
    (0, "cut_model categories must be a positive integer, not 0"),
    (True, "cut_model categories must be a positive integer, not True"),
    (10_000, "cut_model categories must be at most {c} (a net's), not 10000"),
])  # fmt: skip
def test_cut_model_refuses_a_bad_count(model, k, message):
    fixed = model.fixed["quantised"]
    c = min(fixed.famnn1.n_categories, fixed.famnn2.n_categories)
    with pytest.raises(ValueError) as e:
        study.cut_model(fixed, k)
    assert str(e.value) == message.format(c=fixed.famnn1.n_categories if k == 10_000 else c)


def test_full_set_proves_famnn_axis_lite_channels(model):
    fixed = model.fixed["quantised"]
    lite = [c for c in study.checks(full=True, fixed=fixed) if c.name == "famnn_axi_lite"]
    assert [(c.mode, c.depth, c.props) for c in lite] == [
        ("prove", 3, proofs_ports.LITE_INDUCTIVE),
        ("bmc", 12, ("lite_no_response_unasked",)),
    ]
    assert lite[0].mutations == {mu: p for mu, (*_, p) in proofs_ports.LITE_MUTATIONS.items()}


def test_jobs_run_proofs_at_once_and_keep_the_order_of_the_runs(tmp_path):
    broken = vigilance_check(broken=True, known_failing={"vigilance": "a reason"}, config="broken")
    rep = study.run_checks([broken, vigilance_check()], out=tmp_path, progress=False, jobs=2)
    runs = [(r["config"], r["mutation"], r["status"]) for r in rep["rows"]]
    assert runs == [
        ("broken", None, "FAIL"),
        ("n=4 M=2 rho=0.5", None, "PASS"),
        ("n=4 M=2 rho=0.5", "off_by_one", "FAIL"),
    ]
    assert rep["summary"]["unexpected"] == 0


def test_two_runs_may_not_share_their_work_files(tmp_path):
    with pytest.raises(ValueError, match=r"two runs would share the work files of \['reference_vigilance_n4_M2"):
        study.run_checks([vigilance_check(), vigilance_check()], out=tmp_path, progress=False)


def test_every_run_of_the_full_set_has_its_own_work_files(model):
    items = study.checks(full=True, fixed=model.fixed["quantised"])
    names = [study._job_name(c, mu) for c in items for mu in (None, *c.mutations)]
    assert len(names) == len(set(names)) > 90


@pytest.mark.parametrize("jobs", [0, True, 1.5])
def test_jobs_must_be_a_positive_integer(tmp_path, jobs):
    with pytest.raises(ValueError, match=r"run_checks jobs must be a positive integer, not "):
        study.run_checks([vigilance_check()], out=tmp_path, progress=False, jobs=jobs)


def test_a_law_and_its_lemma_are_not_split_after_a_timeout(tmp_path, monkeypatch, model):
    """A conservation run that times out reports TIMEOUT for the law and its lemma: split, the
    law's induction would fail without the lemma (UNKNOWN, a false alarm)."""
    asked = []

    def prove(spec, *, props, split_after_timeout, **kw):
        asked.append(split_after_timeout)
        r = formal.ProofResult(kw["name"], "", kw["mode"], kw["depth"], kw["solver"], "TIMEOUT", 1.0)
        return [dataclasses.replace(r, prop=p) for p in props or ["vigilance"]]

    monkeypatch.setattr(study.formal, "prove", prove)
    flow = [
        c for c in study.checks(full=False, fixed=model.fixed["quantised"]) if c.props == proofs_flow.FLOW_PROPERTIES
    ]
    assert flow and all(c.joint for c in flow)
    classifier = dataclasses.replace(flow[0], mutations={})
    rep = study.run_checks([classifier, vigilance_check()], out=tmp_path, progress=False, mutations=False)
    assert asked == [False, True]
    assert [r["status"] for r in rep["rows"]] == ["TIMEOUT"] * 3


def test_reuse_takes_the_rows_and_traces_of_an_unchanged_design(tmp_path):
    first = study.run_checks([vigilance_check()], out=tmp_path / "a", progress=False)
    study.write_formal(first, tmp_path / "a")
    # another line number in Amaranth's src attributes is the same design
    for il in (tmp_path / "a" / "work").glob("*.il"):
        text = il.read_text()
        assert '\\src "' in text
        il.write_text(text.replace('\\src "', '\\src "moved.py:1 '))
    again = study.run_checks([vigilance_check()], out=tmp_path / "b", progress=False, reuse=tmp_path / "a")
    assert [r["reused"] for r in again["rows"]] == [True, True]
    strip = [{k: v for k, v in r.items() if k != "reused"} for r in again["rows"]]
    assert strip == [{k: v for k, v in r.items() if k != "reused"} for r in first["rows"]]
    assert again["summary"]["reused"] == 2 and again["summary"]["time_s"] == 0
    (mutant,) = [r for r in again["rows"] if r["mutation"]]
    assert (tmp_path / "b" / mutant["vcd"]).is_file()
    assert "2 rows reused" in study.formal_table(again) and " r |" in study.formal_table(again)


def test_reuse_proves_a_changed_design_and_a_timeout_again(tmp_path):
    first = study.run_checks([vigilance_check()], out=tmp_path / "a", progress=False)
    first["rows"][1]["status"] = "TIMEOUT"  # the mutation's run, as if the machine had been slow
    study.write_formal(first, tmp_path / "a")
    changed = study.Check(
        "vigilance", "reference", "n=4 M=2 rho=0.5", lambda mu: proofs.vigilance_spec(SPEC, rho=0.6), "bmc", 1
    )
    rep = study.run_checks([changed], out=tmp_path / "b", progress=False, reuse=tmp_path / "a")
    assert [(r["reused"], r["status"]) for r in rep["rows"]] == [(False, "PASS")]
    rep = study.run_checks([vigilance_check()], out=tmp_path / "c", progress=False, reuse=tmp_path / "a")
    assert [(r["mutation"], r["reused"], r["status"]) for r in rep["rows"]] == [
        (None, True, "PASS"),
        ("off_by_one", False, "FAIL"),
    ]
    # a feasibility probe's timeout is its expected outcome: reused
    first["rows"][0]["status"] = "TIMEOUT"
    study.write_formal(first, tmp_path / "a")
    probe = dataclasses.replace(vigilance_check(), probe=True)
    rep = study.run_checks([probe], out=tmp_path / "d", progress=False, reuse=tmp_path / "a", mutations=False)
    assert [(r["reused"], r["status"], r["ok"]) for r in rep["rows"]] == [(True, "TIMEOUT", True)]


def test_reuse_must_be_an_earlier_run(tmp_path):
    with pytest.raises(ValueError) as e:
        study.run_checks([vigilance_check()], out=tmp_path / "b", progress=False, reuse=tmp_path)
    assert str(e.value).startswith(
        f"run_checks reuse must be the output directory of a famnn formal run: {tmp_path / 'formal_report.json'}: "
    )


def test_cli_reuses_an_earlier_run(tmp_path, monkeypatch):
    monkeypatch.setattr(study, "checks", lambda **kw: [vigilance_check()])
    assert CliRunner().invoke(cli.main, ["formal", "--out", str(tmp_path / "a")]).exit_code == 0
    res = CliRunner().invoke(cli.main, ["formal", "--out", str(tmp_path / "b"), "--reuse", str(tmp_path / "a")])
    assert res.exit_code == 0, res.output
    rep = json.loads((tmp_path / "b" / "formal_report.json").read_text())
    assert [r["reused"] for r in rep["rows"]] == [True, True] and "2 rows reused" in res.output
    res = CliRunner().invoke(cli.main, ["formal", "--out", str(tmp_path / "c"), "--reuse", str(tmp_path / "none")])
    assert res.exit_code == 2 and "does not exist" in res.output
