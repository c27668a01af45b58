"""Tables and plots of the place-recognition report (:func:`pipeline.eval.place.run`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

LABELS = {"gist": "Gist", "omnigist": "OmniGist"}
SHORT = {"corridor": "corr", "room": "room", "door": "door", "stairs": "stair", "elevator": "elev"}


def label(name: str) -> str:
    """Display name: ``lis-n8`` -> ``LIS n=8``, ``lis-n8-gravity`` -> ``LIS n=8 (gravity)``."""
    if name.startswith("lis-n"):
        parts = name[5:].split("-", 1)
        return f"LIS n={parts[0]}" + (f" ({parts[1]})" if len(parts) > 1 else "")
    return LABELS.get(name, name)


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100.0 * x:5.1f}"


def _share(x: float | None) -> str:
    return "-" if x is None else f"{x:.1f}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(len(header))]

    def line(r):
        cells = zip(r, widths, strict=True)
        return "  ".join(
            str(c).rjust(w) if i else str(c).ljust(w) for i, (c, w) in enumerate(cells)
        )

    return "\n".join([line(header), line(["-" * w for w in widths]), *map(line, rows)]) + "\n"


def format_tables(report: dict) -> str:
    """The report as plain-text tables (what the command prints without --json)."""
    classes = report["classes"]
    sh = report["shares"]
    out = [
        f"Class shares, % of frames (train {sh['frames']['train']}, test {sh['frames']['test']})"
    ]
    rows = [
        [k.replace("_", " ")] + [_share(sh[k].get(c)) for c in classes]
        for k in ("train", "paper_train", "test", "paper_test")
    ]
    out.append(_table(["walk", *classes], rows))

    out.append(
        f"Place recognition, 1-NN on {sh['frames']['test']} test frames at "
        f"{report.get('compare_fps', 0):.1f} fps (%; filt = with the temporal filter)"
    )
    rows = []
    for m in report["methods"]:
        rows.append(
            [
                label(m["name"]),
                str(m["size"]),
                f"{m['ms_median']:.1f}",
                _pct(m["precision"]),
                _pct(m["average_class_precision"]),
                _pct(m["filtered"]["precision"]),
                _pct(m["filtered"]["average_class_precision"]),
                *[_pct(m["class_precision"].get(c)) for c in classes],
            ]
        )
    out.append(
        _table(
            [
                "descriptor",
                "values",
                "ms/img",
                "prec",
                "avg cls",
                "filt prec",
                "filt cls",
                *[SHORT.get(c, c) for c in classes],
            ],
            rows,
        )
    )

    st = report.get("stream")
    if st:
        out.append(
            f"Temporal filter on the whole test stream ({st['frames']} frames at {st['fps']:.1f} "
            "fps), LIS (%)"
        )
        rows = [
            [
                label(m["name"]),
                _pct(m["precision"]),
                _pct(m["average_class_precision"]),
                _pct(m["filtered"]["precision"]),
                _pct(m["filtered"]["average_class_precision"]),
                *[_pct(m["filtered"]["class_precision"].get(c)) for c in classes],
            ]
            for m in st["methods"]
        ]
        out.append(
            _table(
                ["descriptor", "raw prec", "raw cls", "filt prec", "filt cls"]
                + [f"filt {SHORT.get(c, c)}" for c in classes],
                rows,
            )
        )

    out.append("Confusion matrices (rows truth, columns prediction; frames)")
    for m in report["methods"]:
        out.append(f"  {label(m['name'])}")
        cm = m["confusion"]
        out.append(
            _table(
                ["", *[SHORT.get(c, c) for c in classes]],
                [[SHORT.get(c, c), *map(str, cm[i])] for i, c in enumerate(classes)],
            )
        )

    rot = report["rotation"]
    out.append(
        f"Rotation sweep ({len(rot['angles_deg'])} frames 10 deg apart, {rot['place']}): distance "
        "to the first frame / mean distance between frames of different places"
    )
    rows = []
    for name, c in rot["methods"].items():
        norm = np.asarray(c["normalised"])
        rows.append(
            [
                label(name),
                f"{c['mean_normalised']:.3f}",
                f"{norm[1:].max():.3f}",
                f"{norm[9]:.3f}" if len(norm) > 9 else "-",
                f"{norm[18]:.3f}" if len(norm) > 18 else "-",
            ]
        )
    out.append(_table(["descriptor", "mean", "max", "at 90", "at 180"], rows))

    tilt = report["tilt"]
    out.append(
        f"Head-tilt walk (tilt median {tilt['head_tilt_deg_median']:.1f} deg, p90 "
        f"{tilt['head_tilt_deg_p90']:.1f}): 1-NN against the training walk (%)"
    )
    rows = []
    for m in tilt["methods"]:
        vp = m.get("vertical_vp_error_deg_median")
        rows.append(
            [
                label(m["name"]),
                _pct(m["precision"]),
                _pct(m["average_class_precision"]),
                _pct(m["filtered"]["precision"]),
                "-" if vp is None else f"{vp:.2f}",
            ]
        )
    out.append(_table(["descriptor", "prec", "avg cls", "filt prec", "vert VP err deg"], rows))

    out.append("Targets")
    rows = [
        [t["target"], f"{t['value']:.3f}", t["bound"], "yes" if t["reached"] else "NO"]
        for t in report["targets"]
    ]
    out.append(_table(["target", "value", "bound", "reached"], rows))
    s = report["seconds"]
    out.append(f"{s['total']:.0f} s ({s['render']:.0f} s rendering or reading the frame cache)\n")
    return "\n".join(out)


# ---------------------------------------------------------------- plots
def check_plotting() -> None:
    """Raise ValueError with the fix if matplotlib (the ``plots`` extra) is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise ValueError(
            "--plots needs matplotlib: install the plots extra (pip install 'omnihelm[plots]')"
        ) from None


def write_plots(report: dict, out_dir: Path) -> list[Path]:
    """Write ``confusion.png``, ``precision_size.png`` and ``rotation.png`` into ``out_dir``.

    Returns
    -------
    The paths written.
    """
    check_plotting()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    classes = report["classes"]
    written = []

    # Fig. 9: row-normalised confusion matrices
    methods = report["methods"]
    fig, axes = plt.subplots(1, len(methods), figsize=(2.3 * len(methods), 2.8), squeeze=False)
    for ax, m in zip(axes[0], methods, strict=True):
        cm = np.asarray(m["confusion"], dtype=float)
        rows = cm.sum(axis=1, keepdims=True)
        norm = np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)
        ax.imshow(norm, vmin=0, vmax=1, cmap="jet")
        for i in range(len(classes)):
            for j in range(len(classes)):
                if norm[i, j] > 0.15:  # the paper shows only values above 15 %
                    ax.text(
                        j,
                        i,
                        f"{100 * norm[i, j]:.0f}",
                        ha="center",
                        va="center",
                        fontsize=7,
                        color="w",
                    )
        ax.set_title(f"{label(m['name'])}\n{100 * m['precision']:.0f} %", fontsize=8)
        ax.set_xticks(range(len(classes)), [str(k + 1) for k in range(len(classes))], fontsize=7)
        ax.set_yticks(range(len(classes)), [str(k + 1) for k in range(len(classes))], fontsize=7)
    fig.suptitle("1: corridor  2: room  3: door  4: stairs  5: elevator (rows: truth)", fontsize=8)
    fig.tight_layout()
    written.append(_save(fig, out_dir / "confusion.png", plt))

    # Fig. 10: precision against descriptor size
    fig, ax = plt.subplots(figsize=(4.6, 3.2))
    for key, colour, name in (
        ("precision", "tab:red", "precision"),
        ("average_class_precision", "tab:blue", "average class precision"),
    ):
        for filt, style in ((False, "o"), (True, "s")):
            xs = [m["size"] for m in methods]
            ys = [100 * (m["filtered"] if filt else m)[key] for m in methods]
            ax.semilogx(
                xs,
                ys,
                style,
                color=colour,
                mfc="none" if filt else colour,
                label=name + (" (filtered)" if filt else ""),
            )
    for m in methods:
        ax.annotate(
            label(m["name"]),
            (m["size"], 100 * m["precision"]),
            fontsize=6,
            xytext=(3, -9),
            textcoords="offset points",
        )
    ax.set_xlabel("descriptor size (values)")
    ax.set_ylabel("%")
    ax.legend(fontsize=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    written.append(_save(fig, out_dir / "precision_size.png", plt))

    # Fig. 12: rotation sweep, in between-place units and standard scores
    rot = report["rotation"]
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 3.2))
    shown = ("lis-n2", f"lis-n{report['config']['lis_n']}", "gist", "omnigist")
    for name, c in rot["methods"].items():
        if name not in shown:
            continue
        axes[0].plot(rot["angles_deg"], c["normalised"], marker=".", label=label(name))
        axes[1].plot(rot["angles_deg"], c["zscore"], marker=".", label=label(name))
    axes[0].set_ylabel("d / mean between-place distance", fontsize=8)
    axes[1].set_ylabel("(d - mean) / std, between-place", fontsize=8)
    for ax in axes:
        ax.set_xlabel("rotation from the first frame (deg)", fontsize=8)
        ax.set_xticks(range(0, 361, 45))
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(
        f"distance to the first frame, 36 frames 10 deg apart ({rot['place']})", fontsize=9
    )
    fig.tight_layout()
    written.append(_save(fig, out_dir / "rotation.png", plt))
    return written


def _save(fig, path: Path, plt) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
