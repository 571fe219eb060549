"""A self-contained report.html: figures embedded, tables, the paper's values beside ours."""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path

from .figures import PAIR_LABELS


def _f(x, fmt="{:+.1f}") -> str:
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else fmt.format(x)


def _variation_table(summary: dict) -> str:
    rows = []
    for m, d in summary["measures"].items():
        pv, paper = d["percentage_variation"], d.get("paper", {})
        cells = []
        for k in PAIR_LABELS:
            ours = f"{_f(pv[k]['mean'])} ± {_f(pv[k]['sem'], '{:.1f}')}"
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
<h2>Percentage variations and ANOVA</h2>{_variation_table(summary)}
<h2>Catch trials (Table 1)</h2><table>
<tr><th>#4, #8: Ω_h(I_c=0) / Ω_h,ss</th><td>{_f(c['ic_off_window']['mean'], '{:.3f}')} ±
{_f(c['ic_off_window']['sem'], '{:.3f}')} (n={c['ic_off_window']['n']}), paired p =
{_f(c['p_ic_off_window'], '{:.3g}')}</td><td class=p>paper: &lt; 1, p = 0.034</td></tr>
<tr><th>#11 / #10: max Ω_h, t &lt; 7.5 s</th><td>{_f(c['ic_off']['mean'], '{:.3f}')} ±
{_f(c['ic_off']['sem'], '{:.3f}')} (n={c['ic_off']['n']})</td><td class=p>paper: 0.96 ±
0.02</td></tr></table>
<h2>Calibrated I_c</h2><p>{_f(ic['mean'], '{:.4f}')} ± {_f(ic['sem'], '{:.4f}')} kg·m²
(s.e.m., n={ic['n']}); paper: −0.1417 ± 0.0133 (s.d.), range −0.12 to −0.15.</p>
<h2>Missing values</h2><ul>{missing}</ul>
<h2>Left out (damaged or unreadable files)</h2><ul>{skipped}</ul>
<h2>Figures</h2>{imgs}</body></html>"""
    path = out / "report.html"
    path.write_text(body, encoding="utf-8")
    return path
