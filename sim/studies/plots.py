"""Figures: trajectories (Figs. 11-14), association matrices (Fig. 10), category boxes."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from famnn.model.core import situations as S  # noqa: E402

COLOURS = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown"]


def _save(fig, path):
    """Save through a temporary file, so that an interrupted run leaves no half figure; mode 0644, as
    every file famnn writes (``atomic_write_text``), not the temporary file's 0600."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", metadata={"Software": None})
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    finally:
        Path(tmp).unlink(missing_ok=True)
        plt.close(fig)


def draw_obstacles(ax, obstacles, arena):
    for x, y, r in obstacles.circles:
        ax.add_patch(Circle((x, y), r, color="0.45"))
    for ax_, ay, bx, by in obstacles.segments:
        ax.plot([ax_, bx], [ay, by], color="0.2", lw=2.5, solid_capstyle="round")
    for a, b, r in zip(obstacles.osc_a, obstacles.osc_b, obstacles.osc_radius):
        ax.plot([a[0], b[0]], [a[1], b[1]], color="tab:orange", lw=2 * r * 20, alpha=0.18, solid_capstyle="round")
        ax.plot([a[0], b[0]], [a[1], b[1]], "--", color="tab:orange", lw=1)
    x0, y0, x1, y1 = arena
    ax.set_xlim(x0 - 0.5, x1 + 0.5)
    ax.set_ylim(y0 - 0.5, y1 + 0.5)
    ax.set_aspect("equal")


def plot_trajectories(scenario, result, path, *, title=""):
    fig, ax = plt.subplots(figsize=(6.5, 6.5))
    draw_obstacles(ax, scenario.obstacles, scenario.arena)
    if result.osc_paths is not None and result.osc_paths.shape[1]:
        last = result.osc_paths[-1]
        for (x, y), r in zip(last, scenario.obstacles.osc_radius):
            ax.add_patch(Circle((x, y), r, fill=False, ec="tab:orange", lw=1.5))
    for i, (p, s, t, o) in enumerate(zip(result.paths, scenario.starts, scenario.targets, result.outcomes)):
        c = COLOURS[i % len(COLOURS)]
        ax.plot(p[:, 0], p[:, 1], "-", color=c, lw=1.4, label=f"Veh{i + 1}: {o}, {len(p) - 1} steps")
        ax.plot(*s, "o", color=c, ms=8, mfc="white", mew=2)
        ax.plot(*t, "*", color=c, ms=15, mec="k")
        ax.text(s[0], s[1] + 0.4, f"Veh{i + 1}", color=c, ha="center", fontsize=8)
        ax.text(t[0], t[1] + 0.45, f"Tar{i + 1}", color=c, ha="center", fontsize=8)
        if o == "collision":
            ax.plot(*p[-1], "x", color="k", ms=12, mew=3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=8, frameon=False)
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    _save(fig, path)


def plot_association(nn3, path):
    """U and V as in Figure 10: area proportional to |weight|, filled if positive, hollow if negative."""
    mats = [("U: target association", nn3.U, "T"), ("V: obstacle association", nn3.V, "O")]
    fig, axes = plt.subplots(2, 1, figsize=(11, 5.6), gridspec_kw={"height_ratios": [1, 1]})
    vmax = max(np.abs(nn3.U).max(), np.abs(nn3.V).max())
    for ax, (title, M, sym) in zip(axes, mats):
        n_a, n_c = M.shape
        for i in range(n_a):
            for j in range(n_c):
                w = M[i, j]
                r = 0.45 * np.sqrt(abs(w) / vmax)
                ax.add_patch(Circle((j, n_a - 1 - i), r, fill=w > 0, fc="k", ec="k", lw=1))
        ax.set_xlim(-0.6, n_c - 0.4)
        ax.set_ylim(-0.6, n_a - 0.4)
        ax.set_aspect("equal")
        ax.set_xticks(range(n_c), [f"{sym}{j + 1}" for j in range(n_c)], fontsize=7, rotation=90 if n_c > 10 else 0)
        ax.set_yticks(range(n_a), [f"A{n_a - k}" for k in range(n_a)])
        ax.set_title(title + "  (filled: positive, hollow: negative; area ~ |weight|)", fontsize=9)
    _save(fig, path)


def plot_boxes(sfam, path, *, names=None, title=""):
    """Category boxes of an SFAM projected onto the pairs of inputs (k, k+1)."""
    M = sfam.weights_.shape[1] // 2
    u = sfam.weights_[:, :M]
    v = 1.0 - sfam.weights_[:, M:]
    pairs = [(k, k + 1) for k in range(M - 1)]
    fig, axes = plt.subplots(1, len(pairs), figsize=(3.2 * len(pairs), 3.4))
    labels = sfam.labels_
    cmap = plt.get_cmap("tab20" if labels.max() > 10 else "tab10")
    classes = sorted(set(labels.tolist()))
    for ax, (a, b) in zip(axes, pairs):
        for J in range(len(u)):
            c = cmap(classes.index(labels[J]) % cmap.N)
            w, h = max(v[J, a] - u[J, a], 0.004), max(v[J, b] - u[J, b], 0.004)
            ax.add_patch(Rectangle((u[J, a], u[J, b]), w, h, fill=False, ec=c, lw=1.2))
        ax.set_xlim(-0.03, 1.03)
        ax.set_ylim(-0.03, 1.03)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{names[a] if names else a}")
        ax.set_ylabel(f"{names[b] if names else b}")
    fig.suptitle(f"{title}: {len(u)} categories, coloured by class", fontsize=10)
    _save(fig, path)


def plot_model(model, out):
    """The figures of ``famnn train`` in folder ``out``: association.png and each SFAM's category boxes.

    The inputs are named after the directions of the actions: ``t30``..``t150`` (FAMNN1's
    temperatures X_T), ``d30``..``d150`` (FAMNN2's readings X_O).
    """
    out = Path(out)
    degrees = [int(d) for d in S.ACTION_DEG]
    plot_association(model.nn3, out / "association.png")
    plot_boxes(model.famnn1, out / "boxes_famnn1.png", names=[f"t{d}" for d in degrees], title="FAMNN1")
    plot_boxes(model.famnn2, out / "boxes_famnn2.png", names=[f"d{d}" for d in degrees], title="FAMNN2")


def plot_bench(report, path):
    """Outcome rates of both controllers side by side, and their path-length ratios."""
    names = ("famnn", "potential_field")
    outcomes = ("reached", "collision", "stopped", "timeout")
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    x = np.arange(len(outcomes))
    for k, n in enumerate(names):
        a1.bar(x + (k - 0.5) * 0.38, [100 * report[n]["rates"][o] for o in outcomes], 0.38, label=n)
    a1.set_xticks(x, outcomes)
    a1.set_ylabel("% of worlds")
    a1.set_title(f"{report['n_worlds']} random worlds")
    a1.legend()
    for n in names:
        r = [w["path_length_m"] / w["shortest_m"] for w in report[n]["worlds"] if w["outcome"] == "reached"]
        if r:
            a2.hist(r, bins=30, alpha=0.55, label=f"{n} (median {np.median(r):.3f})")
    a2.set_xlabel("path length / shortest grid path")
    a2.set_ylabel("worlds")
    a2.legend()
    _save(fig, path)


def plot_sfam_speed(report, path):
    """Median samples/s of every SFAM method on every set, fit and predict side by side (log scale)."""
    methods = report["methods"]
    sets = list(report["sets"])
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    x = np.arange(len(sets))
    w = 0.8 / len(methods)
    for ax, op in zip(axes, ("fit", "predict")):
        for k, m in enumerate(methods):
            v = [report["sets"][s]["times"][m][op]["per_s"] for s in sets]
            ax.bar(x + (k - (len(methods) - 1) / 2) * w, v, w, label=m)
        ax.set_xticks(x, sets, rotation=15)
        ax.set_yscale("log")
        ax.set_title(f"{op}: medians of {report['repeats']} interleaved rounds")
    axes[0].set_ylabel("samples / s")
    axes[1].legend(fontsize=8)
    _save(fig, path)


def plot_compare(scenario, ref, other, report, path, *, title="", label="fixed"):
    """Float and fixed (or hdl) trajectories overlaid, the first divergence of each vehicle marked."""
    fig, ax = plt.subplots(figsize=(6.5, 6.8))
    draw_obstacles(ax, scenario.obstacles, scenario.arena)
    for i, (p, q) in enumerate(zip(ref.paths, other.paths)):
        c = COLOURS[i % len(COLOURS)]
        ax.plot(p[:, 0], p[:, 1], "-", color=c, lw=1.6, label=f"Veh{i + 1} float: {ref.outcomes[i]}")
        ax.plot(q[:, 0], q[:, 1], "--", color="k", lw=1.0, alpha=0.8, label=f"Veh{i + 1} {label}: {other.outcomes[i]}")
        k = report["first_divergence_step_per_vehicle"][i]
        if k is not None and k < len(p):
            ax.plot(*p[k], "D", color=c, mec="k", ms=8, label=f"Veh{i + 1} first divergence (step {k})")
        ax.plot(*scenario.starts[i], "o", color=c, ms=8, mfc="white", mew=2)
        ax.plot(*scenario.targets[i], "*", color=c, ms=15, mec="k")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=7, frameon=False)
    ax.set_title(title)
    _save(fig, path)


def plot_sweep(report, path):
    """Agreement with float and weight memory against the input width n."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    for source, style in (("quantised", "-"), ("trained", ":")):
        rows = [r for r in report["rows"] if r["source"] == source]
        if not rows:
            continue
        n = [r["n"] for r in rows]
        for key, c in (("t_agreement", "tab:blue"), ("o_agreement", "tab:green"), ("decision_agreement", "k")):
            a1.plot(n, [100 * (1 - r[key]) for r in rows], style, marker="o", color=c, label=f"{key} ({source})")
        a2.plot(n, [r["memory_bits"]["total"] / 8192 for r in rows], style, marker="o", color="k", label=source)
    per_seed = report.get("training_seeds", {}).get("decision_agreement", {})
    for k, row in enumerate(per_seed.values()):
        n = sorted(row)
        a1.plot(
            n,
            [100 * (1 - row[w]) for w in n],
            "-",
            color="0.6",
            lw=0.8,
            label="decisions, models of training seeds 0.." + str(len(per_seed) - 1) if k == 0 else None,
        )
    a1.axhline(0.1, color="r", lw=0.8, ls="--", label="0.1 % (99.9 % agreement)")
    a1.set_yscale("log")
    a1.set_xlabel("input width n (bits)")
    a1.set_ylabel("disagreement with float (%)")
    a1.legend(fontsize=7)
    best = report["smallest_n_at_999"].get("quantised")
    a1.set_title(f"{report['n_vectors']} navigation vectors; smallest n at 99.9 %: {best}")
    a2.set_xlabel("input width n (bits)")
    a2.set_ylabel("weight memory (KiB)")
    a2.legend(fontsize=7)
    _save(fig, path)


def plot_faults(report, path):
    """Reached rate (random worlds) and O-class accuracy under each fault, fault-free first."""
    rows = report["faults"]
    names = [r["name"] for r in rows]
    reached = [100 * r["navigation"]["random_worlds"]["reached"] for r in rows]
    coll = [100 * r["navigation"]["random_worlds"]["collision"] for r in rows]
    oacc = [100 * r["recognition"]["o_accuracy"] for r in rows]
    tacc = [100 * r["recognition"]["t_accuracy"] for r in rows]
    y = np.arange(len(rows))[::-1]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 0.22 * len(rows) + 1.6), sharey=True)
    a1.barh(y, reached, color="tab:green", label="reached")
    a1.barh(y, coll, left=reached, color="tab:red", label="collision")
    a1.set_xlabel(f"% of {report['n_worlds']} random worlds")
    a1.set_xlim(0, 100)
    a1.legend(loc="lower left", fontsize=7)
    a2.plot(oacc, y, "o", color="tab:blue", ms=3, label="O class accuracy")
    a2.plot(tacc, y, "s", color="tab:orange", ms=3, label="T class accuracy")
    a2.set_xlabel(f"% of {report['n_vectors']} navigation vectors")
    a2.legend(loc="lower left", fontsize=7)
    a1.set_yticks(y, names, fontsize=6)
    fig.suptitle("fixed-point controller under faults", fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def plot_pareto(report, path):
    """famnn_nav's area against its cycles per decision, one curve per width, Pareto points filled."""
    rows = report["rows"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    colours = dict(zip(report["widths"], ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple")))
    panels = (
        (axes[0], "cycles_streamed", "LUT", "pareto", "cycles per decision, streamed (interval)"),
        (axes[1], "cycles_one_at_a_time", "LUT", "pareto_one_at_a_time", "cycles per decision, one at a time"),
        (axes[2], "cycles_streamed", "FF", None, "cycles per decision, streamed (interval)"),
    )
    middle = report["widths"][len(report["widths"]) // 2]
    for ax, x, y, flag, xlabel in panels:
        for n in report["widths"]:
            rs = [r for r in rows if r["n"] == n]
            c = colours[n]
            ax.plot([r[x] for r in rs], [r[y] for r in rs], ":", color=c, lw=0.8)
            if flag:
                front = sorted((r for r in rs if r[flag]), key=lambda r: r[x])
                ax.plot([r[x] for r in front], [r[y] for r in front], "-", color=c, lw=1.5, label=f"n = {n}, Pareto")
            for r in rs:
                filled = r[flag] if flag else True
                ax.plot(r[x], r[y], "o", color=c, mfc=c if filled else "white", ms=6)
                if n == middle:
                    ax.annotate(
                        f"P={r['parallel']}", (r[x], r[y]), textcoords="offset points", xytext=(5, 4), fontsize=7
                    )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(y)
        ax.grid(True, which="both", lw=0.3)
    axes[0].legend(fontsize=8)
    dsp = {}
    for r in rows:
        dsp.setdefault(r["parallel"], set()).add(r["DSP48E1"])
    order = {P: k for k, P in enumerate(report["parallel"])}
    axes[2].set_title(
        "FF; DSP48E1 by P: "
        + ", ".join(f"{p}: {'/'.join(map(str, sorted(d)))}" for p, d in sorted(dsp.items(), key=lambda t: order[t[0]])),
        fontsize=8,
    )
    axes[0].set_title("LUT against throughput (open marker: dominated)", fontsize=9)
    axes[1].set_title("LUT against the world loop's wait (latency + 1)", fontsize=9)
    bram = sorted({r["BRAM"] for r in rows})
    fig.suptitle(
        f"famnn_nav on Xilinx 7-series (Yosys), {report['source']} model; "
        f"BRAM: {'/'.join(map(str, bram))} at every point"
    )
    _save(fig, path)


def plot_claim(report, path):
    """FAMNN1/2 against NN1/2 on the FPGA: the ratios baseline / FAMNN per resource, and absolute counts."""
    comp = report["comparison"]
    # The resources compared, in the claim's order (famnn.sim.studies.claim.COMPARED), as the report lists them.
    compared = list(comp[0]["resources"]) if comp else []
    groups = [f"{c['pair'].replace(' vs ', '/')}, P={c['parallel']}" for c in comp]
    fig = plt.figure(figsize=(14, 8.5))
    top = fig.add_subplot(2, 1, 1)
    ratios = [r for r in compared if r != "BRAM"]
    width = 0.8 / len(ratios)
    x = np.arange(len(comp))
    for k, r in enumerate(ratios):
        vals = [c["resources"][r]["ratio_baseline_to_famnn"] for c in comp]
        xs = x - 0.4 + (k + 0.5) * width
        top.bar(xs, vals, width, label=r.replace("_fabric_only", " (all in LUTs: -nodsp -nobram)"))
        for xx, v in zip(xs, vals):
            top.annotate(f"{v:.2f}", (xx, v), ha="center", va="bottom" if v >= 1 else "top", fontsize=6)
    top.axhline(1.0, color="k", lw=0.8)
    top.set_yscale("log")
    top.set_xticks(
        x,
        [
            g
            + "\nBRAM "
            + " / ".join(str(v) for v in list(c["resources"]["BRAM"].values())[:2][::-1])
            + " (baseline / FAMNN)"
            for g, c in zip(groups, comp)
        ],
        fontsize=8,
    )
    top.set_ylabel("baseline / FAMNN (above 1: FAMNN smaller)")
    top.legend(fontsize=7, ncol=3)
    top.grid(True, axis="y", which="both", lw=0.3)
    for j, r in enumerate(("LUT", "DSP48E1", "LUT_fabric_only")):
        ax = fig.add_subplot(2, 3, 4 + j)
        fam = [list(c["resources"][r].values())[0] for c in comp]
        base = [list(c["resources"][r].values())[1] for c in comp]
        ax.bar(x - 0.2, fam, 0.4, color="tab:blue", label="FAMNN (SFAM)")
        ax.bar(x + 0.2, base, 0.4, color="tab:red", label="baseline (back-propagation)")
        for k, (a, b) in enumerate(zip(fam, base)):
            ax.annotate(str(a), (k - 0.2, a), ha="center", va="bottom", fontsize=6)
            ax.annotate(str(b), (k + 0.2, b), ha="center", va="bottom", fontsize=6)
        ax.set_xticks(x, [g.replace(", ", "\n") for g in groups], fontsize=7)
        ax.set_yscale("log")
        ax.set_title(r.replace("_fabric_only", " (all in LUTs: -nodsp -nobram)"), fontsize=9)
        ax.grid(True, axis="y", lw=0.3)
        if j == 0:
            ax.legend(fontsize=7)
    fig.suptitle(f"The paper's FPGA claim at n = {report['n']} bits (Yosys, Xilinx 7-series), each design alone")
    fig.tight_layout()
    _save(fig, path)


def plot_seu_map(report, path):
    """Criticality of every memory bit of a :func:`famnn.sim.studies.seu.seu_map` report.

    One heat map per memory: bit of the word (LSB first, field boundaries marked) across, address
    down; the colour is the flip's decision disagreement (log scale; white where no decision
    changes, grey where the bit was not flipped), and a red cross marks a bit whose flip causes a
    collision. A map with parity (``seu-map --parity``) says per memory how many of its flips
    were detected, and in the title how many bits cause a collision without parity.
    """
    mems = report["memories"]
    by = {m: np.full((v["addresses"], v["width"]), np.nan) for m, v in mems.items()}
    hits = {m: [] for m in mems}
    for r in report["bits"]:
        by[r["memory"]][r["address"], r["bit"]] = r["disagreement"]
        if r["new_collisions"]:
            hits[r["memory"]].append((r["bit"], r["address"]))
    heights = [max(v["addresses"], 2) + 3 for v in mems.values()]
    fig, axes = plt.subplots(
        len(mems), 1, figsize=(12, 0.12 * sum(heights) + 1.5), gridspec_kw={"height_ratios": heights}
    )
    floor = 10 ** np.floor(np.log10(1.0 / max(report["fault_free"]["decisions"], 1)))
    norm = LogNorm(vmin=floor, vmax=1.0)
    cmap = plt.get_cmap("viridis").with_extremes(bad="0.85", under="white")
    image = None
    for ax, (m, v) in zip(np.atleast_1d(axes), mems.items()):
        grid = by[m]
        shown = np.where(grid == 0, floor / 10, grid)
        image = ax.imshow(shown, aspect="auto", cmap=cmap, norm=norm, interpolation="nearest", origin="upper")
        for _, lsb, _ in v["fields"]:
            ax.axvline(lsb - 0.5, color="0.3", lw=0.4)
        if len(v["fields"]) <= 16:
            ax.set_xticks([lsb + (w - 1) / 2 for _, lsb, w in v["fields"]], [f[0] for f in v["fields"]], fontsize=6)
        if hits[m]:
            x, y = zip(*hits[m])
            ax.plot(x, y, "x", color="red", ms=3, mew=0.8)
        label = f"{m}\naddress"
        if report.get("parity"):
            v_p = report["protection"].get(m, {"detected": 0, "bits": 0})
            label = f"{m}\n{v_p['detected']}/{v_p['bits']} detected"
        ax.set_ylabel(label, fontsize=7)
        ax.tick_params(axis="y", labelsize=6)
    np.atleast_1d(axes)[-1].set_xlabel("field of the word (bit positions LSB first)", fontsize=8)
    fig.colorbar(image, ax=axes, fraction=0.02, pad=0.01, label="decision disagreement (log)", extend="min")
    title = (
        f"single-bit upsets: {len(report['bits'])} bits over {report['n_worlds']} random worlds "
        f"(red x: causes a collision, {len(report['collision_bits'])} bits)"
    )
    if report.get("parity"):
        p = report["protection"]["all"]
        title += (
            f"\nwith parity: {p['detected']} flips detected, {p['silent']} silent; data bits causing a collision "
            f"{p['with_parity']['bits_causing_collisions']} with parity, "
            f"{p['without_parity']['bits_causing_collisions']} without"
        )
    fig.suptitle(title, fontsize=10)
    _save(fig, path)


def plot_learn_study(report, path):
    """Frozen against lifelong learning over the worlds driven (famnn learn-study): per start, the reach
    and collision rates of each block of worlds, the held-out accuracy of FAMNN1 and FAMNN2, the
    committed categories and the samples presented and refused. Solid: learning; dashed: frozen."""
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.2))
    (reach, coll, cats), (acc1, acc2, pres) = axes
    cap = report.get("capacity") or {}
    for i, (start, r) in enumerate(report["starts"].items()):
        col = COLOURS[i % len(COLOURS)]
        pts = r["curve"]
        w = [p["worlds"] for p in pts]
        blocks = pts[1:]
        wb = [p["worlds"] for p in blocks]
        for ax, outcome in ((reach, "reached"), (coll, "collision")):
            ax.plot(wb, [100 * p["block"]["learning"][outcome] for p in blocks], "-o", ms=3, color=col, label=start)
            ax.plot(wb, [100 * p["block"]["frozen"][outcome] for p in blocks], "--", color=col, alpha=0.8)
        for ax, c in ((acc1, "famnn1"), (acc2, "famnn2")):
            ax.plot(w, [100 * p["accuracy"][c] for p in pts], "-", color=col, label=start)
            ax.axhline(100 * r["frozen"]["heldout"][c]["accuracy"], ls="--", color=col, alpha=0.8)
        for c, mark in (("famnn1", "-"), ("famnn2", ":")):
            cats.plot(w, [p["categories"][c] for p in pts], mark, color=col, label=f"{start} {c}")
            pres.plot(w, [p["presented"][c] for p in pts], mark, color=col, label=f"{start} {c} presented")
            if any(p["refused"][c] for p in pts):
                pres.plot(
                    w,
                    [p["refused"][c] for p in pts],
                    mark,
                    color=col,
                    marker="x",
                    ms=4,
                    lw=0.8,
                    label=f"{start} {c} refused",
                )
    for c, mark in (("famnn1", "-"), ("famnn2", ":")):
        if c in cap:
            cats.axhline(cap[c], ls=mark, color="k", lw=0.8, label=f"capacity {c} ({cap[c]})")
    titles = (
        (reach, "reached, per block of worlds (%)"),
        (coll, "collisions, per block of worlds (%)"),
        (cats, "committed categories"),
        (acc1, "FAMNN1 held-out accuracy (%)"),
        (acc2, "FAMNN2 held-out accuracy (%)"),
        (pres, "samples presented / refused (cumulative)"),
    )
    for ax, t in titles:
        ax.set_title(t, fontsize=10)
        ax.set_xlabel("worlds driven")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7)
    pres.set_yscale("symlog", linthresh=10)
    fig.suptitle(
        f"Lifelong learning (solid) against frozen (dashed): {report['worlds']} random worlds, "
        f"{report['backend']} backend, learn on {report['learn_on']}, blocks of {report['every']}"
    )
    fig.tight_layout()
    _save(fig, path)


def plot_congestion(report, path):
    """router2's congestion (``famnn timing --router router2 --heatmap``, its congestion_report.json).

    Left: the overuse of every tile of the die (the number of nets on each wire that more than one
    takes, summed per tile; x across, y down) for the seed with the most at the end: at the last
    iteration written when the seed was stopped (where it is stuck), at the first when it finished
    (where the placement asked for the most). Middle: the overuse summed over the die per routing
    iteration, per seed (log scale; a run that converges falls to zero). Right: the groups of nets
    with the most overused wires at the last iteration written.
    """
    seeds = {s: c for s, c in report["by_seed"].items() if c.get("map")}
    if not seeds:
        raise ValueError("the congestion report holds no heatmap (router2 wrote none)")
    worst = max(seeds, key=lambda s: seeds[s]["overuse"])
    c = seeds[worst]
    fig, (ax_map, ax_it, ax_g) = plt.subplots(
        1, 3, figsize=(17, 5), layout="constrained", gridspec_kw={"width_ratios": [1.3, 1, 1.2]}
    )
    if c["finished"]:
        tiles, title = c["first_map"], f"seed {worst} (finished), iteration {c['iterations'][0]['iteration']}"
    else:
        tiles, title = c["map"], f"seed {worst} (stopped), iteration {c['last_iteration']}"
    image = ax_map.imshow(np.array(tiles, dtype=float).T, cmap="magma", interpolation="nearest", aspect="auto")
    fig.colorbar(image, ax=ax_map, fraction=0.04, pad=0.02, label="overuse per tile")
    ax_map.set_title(title, fontsize=9)
    ax_map.set_xlabel("x (tile)")
    ax_map.set_ylabel("y (tile)")
    for s, cs in seeds.items():
        its = [i["iteration"] for i in cs["iterations"]]
        ax_it.plot(its, [max(i["overuse"], 1) for i in cs["iterations"]], marker=".", label=f"seed {s}")
    ax_it.set_yscale("log")
    ax_it.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax_it.set_xlabel("router2 iteration")
    ax_it.set_ylabel("overuse over the die")
    ax_it.legend(fontsize=7)
    groups = c["by_group"][:12][::-1]
    ax_g.barh([g["group"].removeprefix("dut.") for g in groups], [100 * g["share"] for g in groups], color="tab:red")
    ax_g.set_xlabel("share of the overused wires (%)")
    ax_g.tick_params(axis="y", labelsize=7)
    ax_g.set_title("nets on overused wires, by group", fontsize=9)
    fig.suptitle(f"{report['device']}: router2 congestion", fontsize=10)
    _save(fig, path)
