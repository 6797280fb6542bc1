"""famnn.hw.driver.FamnnCore's memory window protocol and its refusals, over a recording transport
(the cocotb testbench, tests/hw/test_axi.py, runs the same calls against the simulated core)."""

import pytest

from famnn.hw import regmap
from famnn.hw.axi import regmap_parameters
from famnn.hw.driver import FamnnCore, load_regs
from famnn.model import memory
from famnn.model.core.fixedpoint import FixedSpec


@pytest.fixture(scope="module")
def regs(tmp_path_factory):
    out = tmp_path_factory.mktemp("regs")
    regmap.generate_all(out, parameters=regmap_parameters(0xACE1))
    return load_regs(out / "famnn_axi_regs.py")


class Recorder:
    """A transport that answers CAPACITY, MEM_STATUS (``busy`` as given) and MEM_DATA from the
    words written, and records every write."""

    def __init__(self, regs, *, width: int, capacity=(16, 64), busy: int = 0):
        self.regs, self.width, self.capacity, self.busy = regs, width, capacity, busy
        self.writes = []

    def read32(self, offset):
        o = self.regs.OFFSETS
        if offset == o["MEM_STATUS"]:
            return self.width << 8 | self.busy
        if offset == o["CAPACITY"]:
            return self.capacity[0] | self.capacity[1] << 16
        return 0

    def write32(self, offset, value):
        self.writes.append((offset, value))


def commands(regs, writes):
    """The memory accesses in ``writes``: (MEM_SEL value, data slices written since, MEM_CMD value)."""
    out, sel, data = [], None, []
    base = regs.MEMORIES["MEM_DATA"][0]
    for offset, value in writes:
        if offset == regs.OFFSETS["MEM_SEL"]:
            sel, data = value, []
        elif offset >= base:
            data.append(value)
        elif offset == regs.OFFSETS["MEM_CMD"]:
            out.append((sel, sum(v << (32 * k) for k, v in enumerate(data)), value))
    return out


def test_load_writes_count_zero_then_every_word_then_the_count_then_nn3s_tables(regs, fixed):
    t = Recorder(regs, width=114)
    FamnnCore(t, regs, spec=fixed.spec).load(fixed)
    got = commands(regs, t.writes)
    img = memory.image(fixed, capacity=(16, 64))
    want = []
    for net, c in ((0, "famnn1"), (1, "famnn2")):
        want.append((net << 24 | 3 << 16, 0, 1))
        for target, name in ((0, "w"), (1, "label"), (2, "theta")):
            want += [(net << 24 | target << 16 | a, w, 1) for a, w in enumerate(img.words[f"{c}.{name}"])]
        want.append((net << 24 | 3 << 16, img.count[c], 1))
    for target, name in ((0, "nn3.u"), (1, "nn3.v")):
        want += [(2 << 24 | target << 16 | a, w, 1) for a, w in enumerate(img.words[name])]
    assert got == want
    assert max(o for o, _ in t.writes) == 0x800 + 4 * 3  # 114 bits: slices 0..3


def test_load_refuses_a_model_of_another_spec(regs, fixed):
    from famnn.hw.axi import spec_id

    core = FamnnCore(Recorder(regs, width=114), regs, spec=FixedSpec(n=8))
    with pytest.raises(ValueError) as e:
        core.load(fixed)
    assert str(e.value) == (
        f"FamnnCore load needs a model of the core's spec (SPEC_ID {spec_id(FixedSpec(n=8)):#010x}), "
        f"not one with SPEC_ID {spec_id(fixed.spec):#010x}"
    )
    with pytest.raises(TypeError) as e:
        core.load("model.json")
    assert str(e.value) == "FamnnCore load needs a FixedModel, not 'model.json'"


def test_window_refusals_name_the_parameter(regs, fixed):
    core = FamnnCore(Recorder(regs, width=114), regs, spec=fixed.spec)
    with pytest.raises(ValueError) as e:
        core.write_word("nn3.w", 0, 1)
    assert str(e.value) == (
        "FamnnCore memory must be one of famnn1.w, famnn1.label, famnn1.theta, famnn1.count, famnn2.w, "
        "famnn2.label, famnn2.theta, famnn2.count, nn3.u, nn3.v, not 'nn3.w'"
    )
    with pytest.raises(ValueError) as e:
        core.read_word("famnn1.w", -1)
    assert str(e.value) == "FamnnCore address must be an integer in [0, 65535], not -1"
    with pytest.raises(ValueError) as e:
        core.write_word("famnn1.w", 0, 1 << 114)
    assert str(e.value) == f"FamnnCore word must be an integer in [0, 2^114), not {1 << 114}"


def test_a_window_that_stays_busy_is_reported(regs, fixed):
    core = FamnnCore(Recorder(regs, width=114, busy=1), regs, spec=fixed.spec)
    with pytest.raises(RuntimeError) as e:
        core.read_word("famnn1.theta", 0)
    assert str(e.value) == "FamnnCore: MEM_STATUS.busy still 1 after 1000 reads (a stalled m_axis holds it)"


def test_learn_refusals_name_the_parameter(regs, fixed):
    core = FamnnCore(Recorder(regs, width=114), regs, spec=fixed.spec)
    with pytest.raises(ValueError) as e:
        core.learn("nn3", [0] * 5, 1)
    assert str(e.value) == "FamnnCore classifier must be 'famnn1' or 'famnn2', not 'nn3'"
    with pytest.raises(ValueError) as e:
        core.learn("famnn1", [0] * 4, 1)
    assert str(e.value) == "FamnnCore learn needs x of shape (5,), not (4,)"


def test_write_word_with_inject_sets_mem_cmd_inject_with_write(regs, fixed):
    t = Recorder(regs, width=115)
    core = FamnnCore(t, regs, spec=fixed.spec)
    core.write_word("famnn1.w", 3, 0x1234, inject=True)
    core.write_word("famnn1.w", 3, 0x1234)
    assert commands(regs, t.writes) == [(3, 0x1234, 0b101), (3, 0x1234, 0b001)]
    with pytest.raises(TypeError) as e:
        core.write_word("famnn1.w", 3, 0x1234, inject=1)
    assert str(e.value) == "FamnnCore inject must be a bool, not 1"


def test_status_reports_features_and_the_parity_registers(regs, fixed):
    class Parity(Recorder):
        def read32(self, offset):
            o = self.regs.OFFSETS
            values = {o["FEATURES"]: 0b10, o["PARITY"]: 1, o["PARITY_ERRORS"]: 0xFFFF_FFFF, o["VERSION"]: 1 << 16 | 2}
            return values.get(offset, super().read32(offset))

    st = FamnnCore(Parity(regs, width=115), regs, spec=fixed.spec).status()
    assert (st["learn_mode"], st["parity_mode"], st["parity_error"], st["parity_errors"]) == (
        False, True, True, 0xFFFF_FFFF
    )  # fmt: skip
    assert st["version"] == (1, 2)
    st = FamnnCore(Recorder(regs, width=114), regs, spec=fixed.spec).status()
    assert (st["parity_mode"], st["parity_error"], st["parity_errors"]) == (False, False, 0)
