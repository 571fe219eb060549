"""The paper's figures from a study (analogues of Figures 4, 6, 8-14), PNG and SVG."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..control.impedance import port_impedance  # noqa: E402
from ..control.stability import NET_INERTIA  # noqa: E402
from .study import SERIES_RATE_HZ, Study  # noqa: E402

COLORS = {"UNCOUPLED": "#4c72b0", "BASELINE": "#dd8452", "ASSIST": "#55a868"}
PAIR_LABELS = {"U,B": "BASELINE vs UNCOUPLED", "B,A": "ASSIST vs BASELINE",
               "U,A": "ASSIST vs UNCOUPLED"}


def save(fig, out: Path, name: str) -> list[str]:
    files = []
    for ext in ("png", "svg"):
        fig.savefig(out / f"{name}.{ext}", dpi=110, bbox_inches="tight")
        files.append(f"{name}.{ext}")
    plt.close(fig)
    return files


def figure4(out: Path, I_net: float = NET_INERTIA) -> list[str]:
    """Parametric plot of Z_e^p(j2πf) for I_c as fractions of I_arm + I_e^d."""
    f = np.linspace(0.1, 3.0, 200)
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for frac in (0.0, -0.25, -0.5, -0.75, -1.0):
        Z = port_impedance(f, frac * I_net)
        ax.plot(Z.real, Z.imag, label=f"I_c = {frac:+.2f} Ī_e")
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("Re Z (N·m·s/rad)")
    ax.set_ylabel("Im Z (N·m·s/rad)")
    ax.set_title("Figure 4: port impedance, f_c = 0.1-3 Hz")
    ax.legend(fontsize=8)
    return save(fig, out, "fig04_impedance")


def figure6(study: Study, out: Path) -> list[str]:
    ex = study.example
    if ex is None:
        return []
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.5, 5), sharex=True)
    a1.plot(ex["t"], ex["Omega_h"], label="Ω_h")
    a1.axhline(ex["Omega_ref"], color="k", ls="--", label="Ω_ref")
    a1.plot(ex["t"], ex["I_c"] * -20, color="gray", lw=0.8, label="-20·I_c")
    a1.set_ylabel("rad/s")
    a1.legend(fontsize=8)
    a2.plot(ex["t"], ex["e_x"])
    a2.axhline(0, color="k", lw=0.5)
    a2.set_ylabel("e_x (rad)")
    a2.set_xlabel("t (s)")
    a1.set_title("Figures 6/7: an ASSIST catch trial (I_c = 0 on [15, 22.5] s)")
    return save(fig, out, "fig06_trial")


def bars(summary: dict, measures: list[str], out: Path, name: str, title: str) -> list[str]:
    fig, axes = plt.subplots(1, len(measures), figsize=(4 * len(measures), 3.6), squeeze=False)
    for ax, m in zip(axes[0], measures, strict=True):
        pv = summary["measures"][m]["percentage_variation"]
        keys = list(PAIR_LABELS)
        mean = [pv[k]["mean"] for k in keys]
        sem = [pv[k]["sem"] for k in keys]
        ax.bar(range(3), mean, yerr=sem, capsize=4, color=["#dd8452", "#55a868", "#8172b2"])
        paper = summary["measures"][m].get("paper", {})
        for i, k in enumerate(keys):
            if k in paper:
                ax.plot(i, paper[k][0], "k*", ms=10, label="paper" if i == 0 else None)
        ax.set_xticks(range(3), ["U→B", "B→A", "U→A"])
        p = summary["measures"][m]["anova_p"]["condition"]
        ax.set_title(f"R({m}) %, p = {p:.3g}", fontsize=9)
        ax.axhline(0, color="k", lw=0.5)
    fig.suptitle(title)
    return save(fig, out, name)


def histories(study: Study, keys: list[str], out: Path, name: str, title: str) -> list[str]:
    fig, axes = plt.subplots(len(keys), 1, figsize=(6.5, 2.4 * len(keys)), squeeze=False)
    for ax, key in zip(axes[:, 0], keys, strict=True):
        for cond, s in study.series.items():
            if not s[key]:
                continue
            x = np.array(s[key])
            t = np.arange(x.shape[1]) / SERIES_RATE_HZ
            m, e = x.mean(0), x.std(0, ddof=1) / np.sqrt(len(x)) if len(x) > 1 else 0 * x[0]
            ax.plot(t, m, color=COLORS[cond], label=cond)
            ax.fill_between(t, m - e, m + e, color=COLORS[cond], alpha=0.25)
        ax.set_ylabel(key)
        if ax.get_lines():
            ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel("t (s)")
    fig.suptitle(title)
    return save(fig, out, name)


def figure12(summary: dict, out: Path) -> list[str]:
    files = bars(summary, ["sigma_E"], out, "fig12a_sigma_E", "Figure 12(a): decay rate σ_E")
    fig, ax = plt.subplots(figsize=(4, 3.4))
    a = summary["alpha_E_by_condition"]
    conds = list(a)
    ax.bar(range(3), [a[c]["mean"] for c in conds], yerr=[a[c]["sem"] for c in conds],
           capsize=4, color=[COLORS[c] for c in conds])
    ax.set_xticks(range(3), [c[0] for c in conds])
    p = summary["measures"]["alpha_E"]["anova_p"]["condition"]
    ax.set_title(f"Figure 12(b): α_E, p = {p:.3g}", fontsize=9)
    return files + save(fig, out, "fig12b_alpha_E")


def figure14(summary: dict, out: Path) -> list[str]:
    by = summary["catch"]["ic_off_window_by_trial"]
    if not by:
        return []
    fig, ax = plt.subplots(figsize=(4, 3.4))
    ks = sorted(by)
    ax.bar(range(len(ks)), [by[k]["mean"] for k in ks], yerr=[by[k]["sem"] for k in ks],
           capsize=4)
    ax.axhline(1, color="k", lw=0.5)
    ax.set_xticks(range(len(ks)), [f"#{k}" for k in ks])
    ax.set_title("Figure 14: Ω_h(I_c=0) / Ω_h,ss", fontsize=9)
    return save(fig, out, "fig14_catch")


def all_figures(study: Study, summary: dict, out: Path) -> list[str]:
    out.mkdir(parents=True, exist_ok=True)
    files = figure4(out) + figure6(study, out)
    files += bars(summary, ["t_c"], out, "fig08_t_c", "Figure 8: time to zero position error")
    files += histories(study, ["Omega_h", "f_c", "A_c"], out, "fig09_kinematics",
                       "Figure 9: RMS velocity, swing frequency, amplitude (mean ± s.e.m.)")
    files += bars(summary, ["Omega_h_tr", "f_c_tr", "A_c_tr"], out, "fig10_transient",
                  "Figure 10: transient-phase means")
    files += histories(study, ["e_x"], out, "fig11_e_x", "Figure 11: position error e_x(t)")
    files += figure12(summary, out)
    files += bars(summary, ["rms_e_x_ss"], out, "fig13_rms_e_x", "Figure 13: steady-state RMS e_x")
    from .energetics import figure as activation_figure
    from .energetics import work_figure

    files += work_figure(summary["work"], out, save)
    files += activation_figure(summary["activation_vs_work"], out, save)
    return files + figure14(summary, out)
