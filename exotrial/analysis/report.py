"""A self-contained report.html: figures embedded, tables, the paper's values beside ours."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from .energetics import report_line
from .figures import PAIR_LABELS


def _f(x, fmt="{:+.1f}") -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _variation_table(summary: dict) -> str:
    rows = []
    for m, d in summary["measures"].items():
        pv, paper = d["percentage_variation"], d.get("paper", {})
        cells = []
        for k in PAIR_LABELS:
            ours = (f"{_f(pv[k]['mean'])} ± {_f(pv[k]['sem'], '{:.1f}')} "
                    f"<small>(n={pv[k].get('n', 0)}, p={_f(pv[k].get('p'), '{:.2g}')})</small>")
            ref = f"{paper[k][0]:+.1f} ± {paper[k][1]:.1f}" if k in paper else ""
            cells.append(f"<td>{ours}</td><td class=p>{ref}</td>")
        p = d["anova_p"]
        pp = paper.get("p_condition")
        rows.append(f"<tr><th>{m}</th>{''.join(cells)}<td>{_f(p['condition'], '{:.3g}')}</td>"
                    f"<td class=p>{'' if pp is None else f'{pp:.3g}'}</td>"
                    f"<td>{_f(p['subject'], '{:.3g}')}</td>"
                    f"<td>{_f(p['trial'], '{:.3g}')}</td></tr>")
    head = "".join(f"<th>{v} (%)</th><th class=p>paper</th>" for v in PAIR_LABELS.values())
    return (f"<table><tr><th>measure</th>{head}<th>p condition</th><th class=p>paper</th>"
            f"<th>p subject</th><th>p trial</th></tr>{''.join(rows)}</table>")


def _grading_table(summary: dict) -> str:
    g = summary.get("grading")
    if not g:
        return ""
    mark = {True: "inside", False: "<b>outside</b>", None: "n/a"}
    rows = "".join(f"<tr><th>{html.escape(r['measure'])}</th><td class=p>"
                   f"{html.escape(r['paper'])}</td><td>{html.escape(r['ours'])}</td><td>"
                   f"{'' if r.get('n') is None else r['n']}</td><td>"
                   f"{html.escape(r['target'])}</td><td>{mark[r['inside']]}</td></tr>"
                   for r in g["rows"])
    lost = "".join(f"<li>{html.escape(x['text'])}</li>" for x in summary.get("left_out", []))
    return (f"<h2>Graded against the paper: {html.escape(g['score'])}</h2><table><tr>"
            "<th>measure</th><th class=p>paper</th><th>ours</th><th>n subjects</th>"
            f"<th>target</th><th></th></tr>{rows}</table>"
            + (f"<p>Left out of statistics:</p><ul>{lost}</ul>" if lost else ""))


def _catch_table(c: dict) -> str:
    rows = []
    for key in ("ic_off_window", "ic_off_window_tc", "ic_off", "ic_off_whole"):
        d = c.get(key) or {}
        p = c.get(f"p_{key}")
        ptxt = f", paired p = {_f(p, '{:.3g}')}" if p is not None else ""
        rows.append(f"<tr><th>{html.escape(c.get('windows', {}).get(key, key))}</th><td>"
                    f"{_f(d.get('mean'), '{:.3f}')} ± {_f(d.get('sem'), '{:.3f}')} (n="
                    f"{d.get('n', 0)} subjects){ptxt}</td></tr>")
    return ("<p>Each subject's catch trials averaged first; mean ± s.e.m. over subjects. "
            "Paper: #4, #8 below 1 (p = 0.034); #11 / #10 0.96 ± 0.02.</p><table>"
            + "".join(rows) + "</table>")


def _incidents(summary: dict) -> str:
    """Each session's faults, refusals and worker silences, from its log, in order."""
    def line(r: dict) -> str:
        plan = f" ({html.escape(r['plan'])})" if r.get("plan") else ""
        who = f" — operator {html.escape(r['operator'])}" if r.get("operator") else ""
        return (f"<li>{html.escape(r['time'])} <b>{html.escape(r['event'])}</b>{plan}: "
                f"{html.escape(r['message'])}{who}</li>")

    parts = [f"<h3>{html.escape(session)}</h3><ul>{''.join(map(line, rows)) or '<li>none</li>'}"
             "</ul>" for session, rows in summary.get("incidents", {}).items()]
    return "".join(parts) or "<p>no session logs</p>"


def _work_table(summary: dict) -> str:
    """Per condition, each work and torque: mean ± s.e.m. over subjects."""
    by = summary.get("work", {})
    conds = ["BASELINE", "CALIBRATION", "ASSIST"]
    rows = "".join(
        f"<tr><th>{html.escape(col)} ({html.escape(v['unit'])})</th>" + "".join(
            f"<td>{_f(v.get(c, {}).get('mean'), '{:+.2f}')} ± "
            f"{_f(v.get(c, {}).get('sem'), '{:.2f}')}</td>" for c in conds) + "</tr>"
        for col, v in by.items())
    return (f"<table><tr><th></th>{''.join(f'<th>{c}</th>' for c in conds)}</tr>{rows}"
            "</table><p class=p>W_exo: the exoskeleton's work on the leg at the torque sensor; "
            "W_exo_P at the brace; W_ic, W_nd: the compensator's and its negative damping's; "
            "W_mus: the muscles' by inverse dynamics (docs/data.md, \"Work and torque\").</p>")


def write_report(summary: dict, figures: list[str], out: Path) -> Path:
    c = summary["catch"]
    ic = summary["I_c_calibrated"]
    imgs = "".join(
        f"<figure><img src='data:image/png;base64,"
        f"{base64.b64encode((out / f).read_bytes()).decode()}'><figcaption>{html.escape(f)}"
        f"</figcaption></figure>" for f in figures if f.endswith(".png"))
    missing = "".join(f"<li>{html.escape(k)}: {v} trials</li>" for k, v in
                      summary["missing"].items()) or "<li>none</li>"
    skipped = "".join(f"<li><code>{html.escape(s['file'])}</code>: {html.escape(s['problem'])}"
                      f"</li>" for s in summary.get("skipped", [])) or "<li>none</li>"
    body = f"""<!doctype html><html><head><meta charset=utf-8><title>exotrial report</title>
<style>body{{font-family:sans-serif;max-width:1100px;margin:auto}} td,th{{padding:3px 8px;
border-bottom:1px solid #ddd;text-align:right}} .p{{color:#777}} img{{max-width:100%}}
figure{{display:inline-block;max-width:48%;margin:4px}}</style></head><body>
<h1>exotrial study report</h1>
<p>{summary['n_subjects']} subjects, {summary['n_trials']} trials. Percentage variations are
eq. (12)-(13) (mean ± s.e.m. over subjects), each block's first trial dropped (eq. 11).
Grey columns: the paper's published values where it gives them.</p>
{_grading_table(summary)}
<h2>Percentage variations and ANOVA</h2>{_variation_table(summary)}
<h2>Catch trials (Table 1)</h2>{_catch_table(c)}
<h2>Calibrated I_c</h2><p>{_f(ic['mean'], '{:.4f}')} ± {_f(ic['sem'], '{:.4f}')} kg·m²
(s.e.m., n={ic['n']}); paper: −0.1417 ± 0.0133 (s.d.), range −0.12 to −0.15.</p>
<h2>Work and muscle activation (§4.2, §4.4)</h2>{_work_table(summary)}
<p>{html.escape(report_line(summary["activation_vs_work"]))}</p>
<h2>Missing values</h2><ul>{missing}</ul>
<h2>Left out (damaged or unreadable files)</h2><ul>{skipped}</ul>
<h2>Faults and refusals, per session (session.log.jsonl)</h2>{_incidents(summary)}
<h2>Figures</h2>{imgs}</body></html>"""
    path = out / "report.html"
    path.write_text(body, encoding="utf-8")
    return path
