from famnn.sim.studies.bench import SFAM_FIGURES, bench_table


def _rate(per_s, lo, hi, **extra):
    return {"per_s": per_s, "min_per_s": lo, "max_per_s": hi, **extra}


def _report():
    sfam = {k: _rate(1000.0 * (i + 1), 900.0 * (i + 1), 1100.4 * (i + 1)) for i, k in enumerate(SFAM_FIGURES)}
    hw = {
        "simulator": "amaranth",
        "parallel": 4,
        "cycles_per_decision_in_the_loop": 24.0,
        "hil_decisions": {"per_s": 67.2},
        "streamed_decisions": {"per_s": 129.4, "cycles_per_s": 1105.2},
        "interval_cycles": 8,
        "setup_s": 0.54,
    }
    return {
        "repeats": 3,
        "sfam": {
            "famnn1": {
                "categories": 6,
                "training_set": 24,
                "vectors": 10_000,
                "categories_after_vectors": {"float": 16, "fixed": 14},
                **sfam,
            }
        },
        "vehicle_steps_per_s": {
            "single": _rate(733.0, 700.0, 750.0, worlds=3),
            "batched": _rate(24_231.0, 24_000.0, 25_000.0, worlds=100, steps=20),
            "batched_to_the_end": _rate(9_820.0, 9_000.0, 10_000.0, worlds=100),
        },
        "random_world_benchmark": {
            "worlds": 50,
            "seconds": {"total": 7.44, "generate_worlds": 5.12, "famnn": 1.81, "potential_field": 0.49},
            "outcomes": {"famnn": {"reached": 48, "timeout": 2}},
        },
        "hardware_simulation": {"runs": [hw], "native": None},
        "sfam_vs_artlib": None,
        "command": "famnn bench --model M --out D",
    }


def _native(report):
    """``report`` with the native harness's figures and artlib's ratios."""
    native = {
        "parallel": "all",
        "streamed": _rate(243_874.4, 200_000.0, 250_000.0, per_cpu_s=349_592.0, cycles_per_s=238_000.0),
        "vehicles": {"per_s": 264_177.0},
        "one_at_a_time": {"per_s": 11_883.0},
        "equal_to_fixed": True,
    }
    report["hardware_simulation"]["native"] = {"decisions_per_s": 243_874.4, "by_parallel": {"Pall": native}}
    report["random_world_benchmark"]["hdl_native"] = {
        "parallel": "all",
        "seconds": 2.0,
        "decisions": 9_000,
        "total_s": 7.62,
        "identical_to_fixed": True,
    }
    report["sfam_vs_artlib"] = {
        "famnn1": {"fit_ratio": 2.5, "predict_ratio": 4.25},
        "famnn2": {"fit_ratio": 1.04, "predict_ratio": 0.999},
    }
    return report


def test_bench_table_gives_medians_and_their_spread():
    lines = bench_table(_report()).splitlines()
    assert lines[:5] == [
        "medians of 3 runs [min .. max]",
        "",
        "SFAM",
        "  famnn1 (6 categories, paper set 24, 10,000 vectors)",
        "    train_float_samples              1,000/s  [900 .. 1,100]",
    ]
    assert lines[12:] == [
        "    categories after training on the vectors: float 16, fixed 14",
        "",
        "navigation (vehicle-steps)",
        "  single, 3 worlds one by one           733/s  [700 .. 750]",
        "  batched, 100 worlds x 20 steps        24,231/s  [24,000 .. 25,000]",
        "  batched to the end, 100 worlds         9,820/s  [9,000 .. 10,000]",
        "  batched / single: 33.1x",
        "",
        "random-world benchmark, 50 worlds: 7.4 s (generate 5.1 s, FAMNN 1.8 s, potential field 0.5 s)",
        "  outcomes: {'famnn': {'reached': 48, 'timeout': 2}}",
        "",
        "hardware in the loop",
        "  amaranth   P=4    24 cycles/decision: one at a time 67/s, streamed 129/s (interval 8, 1,105 cycles/s); "
        "setup 0.5 s",
        "",
        "SFAM against artlib (throughput over artlib's; the smallest over sets and float/int)",
        "  artlib is not installed (pip install 'famnn[bench]')",
        "",
        "command: famnn bench --model M --out D",
    ]


def test_bench_table_gives_the_native_harness_and_the_ratios_to_artlib():
    lines = bench_table(_native(_report())).splitlines()
    assert lines[21:24] == [
        "  outcomes: {'famnn': {'reached': 48, 'timeout': 2}}",
        "  FAMNN on the native HDL (P=all): 2.0 s for 9,000 decisions (4,500/s), benchmark total 7.6 s; "
        "world by world identical to the fixed backend: True",
        "",
    ]
    assert lines[26:] == [
        "  native     P=all  streamed      243,874/s  [200,000 .. 250,000] (349,592 per CPU s, 238,000 cycles/s); "
        "vehicles 264,177/s; one at a time 11,883/s; equal to fixed: True",
        "",
        "SFAM against artlib (throughput over artlib's; the smallest over sets and float/int)",
        "  famnn1: fit 2.50x, predict 4.25x",
        "  famnn2: fit 1.04x, predict 1.00x",
        "",
        "command: famnn bench --model M --out D",
    ]
