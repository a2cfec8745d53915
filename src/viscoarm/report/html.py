"""``report.html``: one self-contained page (figures embedded as base64 PNG, inline CSS, no
script, no network) with the paper's tables beside ours, the findings in words, every figure and
every assumption.

Element ids the tests (and readers' links) rely on: ``table3``, ``table4``, ``table-k-sweep``,
``table-ablation``, ``table-generalisation``, ``table-autotune``, ``table-refinement``,
``assumptions``, ``parameters``, ``timings``; one ``<figure id="fig-<id>">`` per figure of
results.json, its caption starting with "Figure N:" for the paper's figures.
"""
from __future__ import annotations

import base64
import html
from pathlib import Path

from . import paper

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1180px;
margin:0 auto;padding:0 18px 60px;color:#1d2330;line-height:1.45}
h1{font-size:1.6em;margin:.9em 0 .2em}h2{border-bottom:2px solid #dfe3ea;padding-bottom:.2em;
margin-top:2em}h3{margin-top:1.4em}
.meta{color:#5b6474;font-size:.92em}
table{border-collapse:collapse;margin:.6em 0 1em;font-size:.9em}
th,td{border:1px solid #d5dae3;padding:3px 8px;text-align:right}
th{background:#f1f3f7}td.l,th.l{text-align:left}
tr:nth-child(even) td{background:#fafbfc}
.sic{color:#b3261e;font-weight:600}
figure{margin:1.2em 0;padding:8px;border:1px solid #e3e6ec;border-radius:6px;background:#fff}
figure img{max-width:100%;height:auto;display:block;margin:auto}
figcaption{font-size:.9em;color:#333;margin-top:6px}
ul.find{list-style:none;padding-left:0}ul.find li{margin:.35em 0;padding-left:.2em}
.v{display:inline-block;min-width:4.6em;text-align:center;border-radius:4px;font-size:.8em;
font-weight:600;margin-right:.5em;padding:1px 4px}
.agree{background:#d8f0dd;color:#16602c}.differ{background:#fde2d6;color:#8a3510}
.note{background:#e6ebf5;color:#2c3e66}
.fail{background:#fdecea;border:1px solid #f5c2bd;padding:8px 12px;border-radius:6px}
.box{background:#f6f8fb;border:1px solid #e0e5ee;border-radius:6px;padding:8px 14px}
nav a{margin-right:1em}code{background:#f1f3f7;padding:0 3px;border-radius:3px}
details{margin:.6em 0}
"""


def e(x) -> str:
    return html.escape(str(x), quote=True)


def _num(x, fmt="{:.3g}") -> str:
    return "-" if x is None else fmt.format(x)


def _table(tid: str, head: list, rows: list, caption: str | None = None,
           left: int = 1) -> str:
    h = "".join(f'<th class="l">{e(c)}</th>' if i < left else f"<th>{e(c)}</th>"
                for i, c in enumerate(head))
    body = []
    for r in rows:
        body.append("<tr>" + "".join(
            f'<td class="l">{c}</td>' if i < left else f"<td>{c}</td>"
            for i, c in enumerate(r)) + "</tr>")
    cap = f"<caption>{e(caption)}</caption>" if caption else ""
    return f'<table id="{e(tid)}">{cap}<thead><tr>{h}</tr></thead><tbody>' + "".join(body) + \
        "</tbody></table>"


def _findings(items: list) -> str:
    if not items:
        return ""
    return '<ul class="find">' + "".join(
        f'<li><span class="v {e(f["verdict"])}">{e(f["verdict"])}</span>{e(f["text"])}</li>'
        for f in items) + "</ul>"


def _figure(rec: dict, out_dir: Path) -> str:
    data = (out_dir / rec["file"]).read_bytes()
    b64 = base64.b64encode(data).decode("ascii")
    mime = "image/gif" if rec["file"].endswith(".gif") else "image/png"
    return (f'<figure id="fig-{e(rec["id"])}"><img alt="{e(rec["title"])}" '
            f'src="data:{mime};base64,{b64}"><figcaption>{e(rec["caption"])}</figcaption>'
            f"</figure>")


def _figs(res: dict, stage: str, out_dir: Path) -> str:
    return "".join(_figure(f, out_dir) for f in res["figures"] if f["stage"] == stage)


def _stage_status(res: dict, stage: str) -> str:
    rec = next((s for s in res["stages"] if s["id"] == stage), None)
    if rec is None or rec["status"] in ("computed", "cached"):
        return ""
    return (f'<p class="fail">Stage {e(rec["number"])} ({e(rec["title"])}) {e(rec["status"])}: '
            f'{e(rec.get("error") or "")}</p>')


def _rmse_cell(m, s=None) -> str:
    if m is None:
        return "-"
    return f"{m:.3g}" + (f" &plusmn; {s:.2g}" if s else "")


def _ratio(a, b) -> str:
    return "-" if a is None or b is None or b == 0 else f"{a / b:.2f}"


def _paper_cell(table: str, row, j: int, value) -> str:
    t = paper.typo(table, row, j)
    if t is None:
        return paper.printed(value)
    return (f'<span class="sic" title="{e(t[1])}">{paper.printed(value)} (sic)</span> &rarr; '
            f'{paper.printed(t[0])}')


# ------------------------------------------------------------------------------- sections
def _section_visco(res, out_dir) -> str:
    v = res.get("viscoelasticity")
    parts = ['<h2 id="s1">1. Viscoelasticity, human and scaled (Figures 6, 7)</h2>',
             _stage_status(res, "viscoelasticity")]
    if v:
        h, s = v["entry"], v["scaled"]
        rows = []
        for nm, unit, H, S in (("R", "N m/rad", h["R"], s["R"]),
                               ("D", "N m s/rad", h["D"], s["D"])):
            for a in range(2):
                for b in range(2):
                    rows.append([f"{nm}{a + 1}{b + 1} [{unit}]", f"{H[a][b]:.4g}",
                                 f"{S[a][b]:.4g}"])
        how = (f"chosen with <code>--viscoelasticity {e(v.get('source', ''))}</code>"
               if v.get("chosen") else "the default entry")
        parts.append(f"<p>Human values: {e(h['name'])} ({e(h['citation'])}), {how}. Scaling: "
                     f"{e(s['method'])}. The robot values are the feedback gains R, D of every "
                     f"run of the study (the PD baseline uses their diagonals).</p>")
        parts.append(_table("table-viscoelasticity", ["entry", "human", "robot (scaled)"], rows))
        af, bf = s["after"], s["before"]
        parts.append(f"<p>Per-joint natural frequency [rad/s]: human "
                     f"{_num(bf['joint_frequency_rad_s'][0])}, "
                     f"{_num(bf['joint_frequency_rad_s'][1])}; robot "
                     f"{_num(af['joint_frequency_rad_s'][0])}, "
                     f"{_num(af['joint_frequency_rad_s'][1])}. "
                     f"Damping ratio: human {_num(bf['joint_damping'][0])}, "
                     f"{_num(bf['joint_damping'][1])}; robot {_num(af['joint_damping'][0])}, "
                     f"{_num(af['joint_damping'][1])}.</p>")
    parts.append(_figs(res, "viscoelasticity", out_dir))
    return "".join(parts)


def _section_training(res, out_dir) -> str:
    t = res.get("training")
    parts = ['<h2 id="s2">2. Training data under PD control (Figure 8)</h2>',
             _stage_status(res, "training")]
    if t:
        rows = [[str(r["seed"]), str(r["n_samples"]),
                 f"{r['volts_max_abs'][0]:.3g} / {r['volts_max_abs'][1]:.3g}",
                 f"{r['pd_rmse'][0]:.3g} / {r['pd_rmse'][1]:.3g}"] for r in t["rows"]]
        parts.append(_table("table-training", ["noise seed", "samples",
                                               "max |v| link 1 / 2 [V]",
                                               "PD RMSE link 1 / 2 [rad]"], rows))
    parts.append(_figs(res, "training", out_dir))
    return "".join(parts)


def _section_table3(res, out_dir) -> str:
    parts = ['<h2 id="s3">3. C-sweep: Table 3 and Figure 10</h2>', _stage_status(res, "c_sweep")]
    c = res.get("c_sweep")
    if c:
        n = len(c["seeds"])
        rows = []
        for r in c["rows"]:
            p = paper.paper_table3(r["C"])
            pr = paper.paper_table3_read(r["C"])
            cells = [f"{r['C']:g}"]
            for j in range(2):
                cells += [_paper_cell("table3", r["C"], j, p[j]) if p else "-",
                          _rmse_cell(r["rmse"][j], r["rmse_std"][j] if n > 1 else None),
                          _ratio(r["rmse"][j], pr[j] if pr else None)]
            rows.append(cells)
        parts.append(_table("table3", ["C", "paper link 1 [rad]", "ours link 1 [rad]",
                                       "ours / paper", "paper link 2 [rad]",
                                       "ours link 2 [rad]", "ours / paper"], rows,
                            caption=f"Table 3: RMSE (eq. 60) of the proposed control system for "
                                    f"each C; ours mean +- std over {n} noise seed(s)"))
        parts.append(f"<p>Chosen C (smallest mean RMSE per link): link 1 C = "
                     f"{c['chosen_C'][0]:g}, link 2 C = {c['chosen_C'][1]:g}; the paper chose "
                     f"C = {paper.PAPER_C[0]:g} for both.</p>")
        parts.append(_findings(res["comparisons"].get("table3", [])))
    parts.append(_figs(res, "c_sweep", out_dir))
    return "".join(parts)


def _section_table4(res, out_dir) -> str:
    parts = ['<h2 id="s4">4. Feedforward comparison: Table 4 and Figures 11-13</h2>',
             _stage_status(res, "feedforward")]
    f = res.get("feedforward")
    if f:
        n = len(f["seeds"])
        names = {"none": "None", "mechanical": "Mechanical model", "svr": "SVR"}
        rows = []
        for r in f["rows"]:
            k = r["feedforward"]
            p, pr = paper.TABLE4[k], paper.TABLE4_READ[k]
            cells = [names[k]]
            for j in range(2):
                cells += [_paper_cell("table4", k, j, p[j]),
                          _rmse_cell(r["rmse"][j], r["rmse_std"][j] if n > 1 else None),
                          _ratio(r["rmse"][j], pr[j])]
            rows.append(cells)
        parts.append(_table("table4", ["FF controller", "paper link 1 [rad]", "ours link 1 [rad]",
                                       "ours / paper", "paper link 2 [rad]",
                                       "ours link 2 [rad]", "ours / paper"], rows,
                            caption=f"Table 4: RMSE with the same feedback and operator loop; "
                                    f"SVR at C = {f['C'][0]:g} / {f['C'][1]:g}; ours mean +- "
                                    f"std over {n} noise seed(s)"))
        parts.append(_findings(res["comparisons"].get("table4", [])))
    parts.append(_figs(res, "feedforward", out_dir))
    return "".join(parts)


def _section_hand(res, out_dir) -> str:
    parts = ['<h2 id="s5">5. Hand path (Figure 14)</h2>', _stage_status(res, "hand_path")]
    h = res.get("hand_path")
    if h:
        def mm(x):
            return _num(None if x is None else 1e3 * x)
        rows = [[r["feedforward"], mm(r["hand_rmse_m"]), mm(r["hand_max_m"]),
                 mm(r["hand_final_m"])] for r in h["rows"]]
        parts.append(_table("table-hand", ["feedforward", "hand RMSE [mm]", "max [mm]",
                                           "final (last 0.5 s) [mm]"], rows))
    parts.append(_figs(res, "hand_path", out_dir))
    parts.append(_stage_status(res, "animation"))
    parts.append(_figs(res, "animation", out_dir))
    return "".join(parts)


def _section_operator(res, out_dir) -> str:
    parts = ['<h2 id="s6">6. Operator design: k sweep and ablation</h2>',
             _stage_status(res, "operator")]
    o = res.get("operator")
    if o:
        parts.append("<p>The paper gives no numbers for the operator design; these are ours: "
                     "the design parameter k of eq. 58-59 swept on the nominal arm and with every "
                     "inertia scaled (model mismatch), with the mechanical-model feedforward.</p>")
        rows = [[f"{r['k']:g}", f"x{r['mismatch']:g}", _num(r["rmse"][0]), _num(r["rmse"][1]),
                 f"{100 * r['saturated_fraction']:.0f} %", "yes" if r["stable"] else "no",
                 "-" if r["k"] == 0 else ("unbounded" if r["lipschitz"] is None
                                          else f"{r['lipschitz']:.3g}"),
                 "-" if r["robust"] is None else ("yes" if r["robust"] else "no")]
                for r in o["k_sweep"]["rows"]]
        parts.append(_table("table-k-sweep", ["k", "inertia", "RMSE link 1 [rad]",
                                              "RMSE link 2 [rad]", "ticks at DA limit", "stable",
                                              "Lipschitz estimate", "robust (< 1)"], rows,
                            left=2))
        rows = [[r["feedforward"], f"x{r['mismatch']:g}",
                 f"{r['rmse_without'][0]:.3g} / {r['rmse_without'][1]:.3g}",
                 f"{r['rmse_with'][0]:.3g} / {r['rmse_with'][1]:.3g}",
                 f"{100 * r['improvement'][0]:.0f} % / {100 * r['improvement'][1]:.0f} %"]
                for r in o["ablation"]["rows"]]
        parts.append(_table("table-ablation", ["feedforward", "inertia",
                                               "without operator link 1 / 2 [rad]",
                                               f"with operator (k = {o['k']:g}) [rad]",
                                               "improvement"], rows, left=2))
        parts.append(_findings(res["comparisons"].get("operator", [])))
    parts.append(_figs(res, "operator", out_dir))
    return "".join(parts)


def _section_beyond(res, out_dir) -> str:
    b = res.get("beyond", {})
    parts = ['<h2 id="s7">7. Beyond the paper</h2>']
    study = res["study"]
    parts.append(f"<p>These studies run on the arm with n_modes = {study['beyond_n_modes']} "
                 f"with {'their reduced' if study['beyond_quick'] else 'their full'}"
                 f" design, noise seed {e(', '.join(map(str, study['beyond_seeds'])))} (many runs "
                 f"and fits each; see <code>viscoarm.studies.generalisation</code> and "
                 f"<code>viscoarm.report.config</code>).</p>")
    parts.append('<h3 id="s7a">7a. Generalisation to unseen trajectories</h3>')
    parts.append(_stage_status(res, "generalisation"))
    g = b.get("generalisation")
    if g:
        parts.append(f"<p>Training trajectories of the 'excitation' learners: "
                     f"{e(', '.join(g['train_trajectories']))}; test trajectories: "
                     f"{e(', '.join(g['test_trajectories']))}.</p>")
        if g.get("summary"):
            rows = [[e(s["learner"]), _num(s["rmse_unseen_mean"][0]),
                     _num(s["rmse_unseen_mean"][1]),
                     "yes" if s["beats_none_on_all_unseen"] else "no"] for s in g["summary"]]
            parts.append(_table("table-generalisation", ["learner",
                                                         "mean RMSE unseen, link 1 [rad]",
                                                         "link 2 [rad]",
                                                         "beats none on all unseen"], rows))
        rows = [[e(r["learner"]), e(r["trajectory"]), "yes" if r["seen"] else "no",
                 _num(r["rmse"][0]), _num(r["rmse"][1])] for r in g["rows"]]
        parts.append("<details><summary>every learner on every test trajectory</summary>"
                     + _table("table-generalisation-all", ["learner", "trajectory", "seen",
                                                           "RMSE link 1 [rad]",
                                                           "RMSE link 2 [rad]"], rows, left=3)
                     + "</details>")
        parts.append(_findings(res["comparisons"].get("generalisation", [])))
        parts.append(_heldout_table(g.get("heldout")))
        parts.append(_findings(res["comparisons"].get("heldout", [])))
    parts.append(_figs(res, "generalisation", out_dir))
    parts.append('<h3 id="s7b">7b. Automatic hyperparameter choice</h3>')
    parts.append(_stage_status(res, "autotune"))
    a = b.get("autotune")
    if a:
        rows = [[e(r["method"]), f"{r['C'][0]:g} / {r['C'][1]:g}",
                 f"{_num(r['epsilon'][0])} / {_num(r['epsilon'][1])}",
                 e(" / ".join(r["gamma"])), _num(r["rmse_test"][0]), _num(r["rmse_test"][1]),
                 f"{r['cost_s']:.2f}"] for r in a["rows"]]
        parts.append(_table("table-autotune", ["method", "C link 1 / 2", "epsilon [V]", "gamma",
                                               "test RMSE link 1 [rad]", "link 2 [rad]",
                                               "cost [s]"], rows))
        parts.append(_findings(res["comparisons"].get("autotune", [])))
    parts.append(_figs(res, "autotune", out_dir))
    parts.append('<h3 id="s7c">7c. Iterative refinement</h3>')
    parts.append(_stage_status(res, "refinement"))
    r_ = b.get("refinement")
    if r_:
        rows = [[str(r["iteration"]), _num(r["rmse"][0]), _num(r["rmse"][1])]
                for r in r_["rows"]]
        parts.append(_table("table-refinement", ["iteration", "RMSE link 1 [rad]",
                                                 "RMSE link 2 [rad]"], rows))
        parts.append(_findings(res["comparisons"].get("refinement", [])))
    parts.append(_figs(res, "refinement", out_dir))
    parts.append(_section_best_tracking(res, out_dir))
    return "".join(parts)


def _section_linear(res, out_dir) -> str:
    parts = ['<h2 id="s8">8. Linear analysis (python-control) and an LQR baseline</h2>',
             _stage_status(res, "linear_analysis")]
    la = res.get("linear_analysis")
    if la and "skipped" in la:
        parts.append(f"<p>Not computed: {e(la['skipped'])}.</p>")
    elif la:
        q = la["posture_rad"]
        parts.append(f"<p>Beyond the paper: the arm and its drive chain linearised about the "
                     f"start posture ({q[0]:.4f}, {q[1]:.4f}) rad ({la['n_modes']} mode(s) of "
                     f"link 2; dead zone, Coulomb friction and quantisation left out), sampled "
                     f"with a zero-order hold, and the controller's loops as python-control "
                     f"systems: the feedback with its velocity RC filter, alone and inside the "
                     f"operator loop (k = {la['k']:g}). Margins are loop-at-a-time (one joint's "
                     f"loop broken at its input, the other closed); the bandwidth is the -3 dB "
                     f"frequency of the complementary sensitivity. The LQR is designed on the "
                     f"sampled rigid linear model (Bryson weights, assumed) and runs as 2x2 "
                     f"R, D matrices in the same controller; every run uses the mechanical-model "
                     f"feedforward and the operator loop, seed {la['seed']}.</p>")

        def pair(v, fmt="{:.3g}"):
            return " / ".join("-" if x is None else fmt.format(x) for x in v)
        rows = [[r["feedback"], pair(r["rmse"]), f"{100 * r['saturated_fraction']:.0f} %",
                 pair(r["feedback_gain_margin"]), pair(r["feedback_phase_margin_deg"], "{:.0f}"),
                 pair(r["feedback_bandwidth_hz"], "{:.2f}"), pair(r["proposed_gain_margin"]),
                 pair(r["proposed_phase_margin_deg"], "{:.0f}"),
                 _num(r["gain_limit"]), _num(r["critical_k_on_arm"])]
                for r in la["comparison"]]
        parts.append(_table("table-linear", [
            "feedback", "RMSE link 1 / 2 [rad]", "ticks at a limit", "gain margin",
            "phase margin [deg]", "bandwidth [Hz]", "gain margin with operator",
            "phase margin with operator [deg]", "unstable at R, D x", "critical k on the arm"],
            rows, caption="Per joint values as joint 1 / joint 2; 'with operator': the feedback "
                          "inside the operator loop."))
        c = la["critical_k"]
        parts.append(f"<p>Critical k of the operator loop on the nominal plant: "
                     f"{c['python_control']:.4f} from python-control's gain margin of S P_hat, "
                     f"{c['bezout']:.4f} from the Bezout identity's root radius (section 6); "
                     f"the whole proposed loop on the linear arm loses stability at k = "
                     f"{c['proposed_loop_on_arm']:.3f}.</p>")
        mrows = [[str(m["mode"]), f"{m['open_loop_hz']:.1f}", f"{m['open_loop_damping']:.4f}",
                  f"{m.get('proposed_hz', m.get('feedback_hz')):.1f}",
                  f"{m.get('proposed_damping', m.get('feedback_damping')):.4f}",
                  "yes" if m["decays_within_tick"] else "no"] for m in la["flexible_modes"]]
        if not mrows:
            parts.append("<p>Link 2 is rigid in this study: no flexible modes.</p>")
        else:
            parts.append(_table("table-modes", ["mode", "open loop [Hz]", "damping",
                                                "closed loop [Hz]", "damping",
                                                "decays within a tick"], mrows,
                                caption="Flexible modes of link 2, free joints, and in the "
                                        "proposed closed loop (viscoelastic feedback)."))
    parts.append(_figs(res, "linear_analysis", out_dir))
    return "".join(parts)


def _heldout_table(h) -> str:
    """The held-out benchmark per learner (7a)."""
    if not h:
        return ""
    raw = {s["learner"]: s for s in h["summary_raw"]}
    def pct(x):
        return f"{100 * x:.0f} %"
    rows = [[e(s["learner"]), pct(s["beats_mechanical"]), _num(s["worst_ratio_mechanical"]),
             _num(s["mean_ratio_mechanical"][0]), _num(s["mean_ratio_mechanical"][1]),
             pct(raw[s["learner"]]["beats_mechanical"]),
             _num(raw[s["learner"]]["worst_ratio_mechanical"]), pct(s["beats_none"])]
            for s in h["summary"]]
    return (f"<p>Held-out benchmark: {len(h['cases'])} reaches and paths never used for "
            f"training or tuning (<code>viscoarm.studies.heldout</code>), rigid arm, noise seeds "
            f"{e(', '.join(map(str, h['seeds'])))}; ratios are learner / mechanical model "
            f"RMSE.</p>"
            + _table("table-heldout", ["learner", "better than mechanical (gated)",
                                       "worst ratio", "mean ratio link 1", "link 2",
                                       "better (no gate)", "worst ratio (no gate)",
                                       "better than none"], rows))


def _section_best_tracking(res, out_dir) -> str:
    parts = ['<h3 id="s7d">7d. Best tracking against the encoder floor</h3>',
             _stage_status(res, "best_tracking")]
    b = res.get("beyond", {}).get("best_tracking")
    if b:
        c = b["best"]
        rows = [[e(LINK_NAMES[j]), _num(b["rmse"][j]), _num(b["rmse_test_mean"][j]),
                 _num(b["floor"][j]), f"{b['rmse_test_mean'][j] / b['floor'][j]:.2f}"]
                for j in range(2)]
        parts.append(f"<p>Best configuration (search seeds {e(str(b['seeds']['search']))}, "
                     f"reported on test seeds {e(str(b['seeds']['test']))}, rigid arm): "
                     f"feedforward <code>{e(c['feedforward'])}</code>, {e(c['feedback'])} "
                     f"feedback, operator structure {e(c['structure'])}, k = {c['k']:g}, "
                     f"velocity filter {c['fc_velocity']:g} Hz, F "
                     f"{'none' if c['fc_diff'] is None else format(c['fc_diff'], 'g') + ' Hz'}."
                     f" Reproduce it with</p><pre>{e(b['command'])}</pre>")
        parts.append(_table("table-best-tracking", ["link", "RMSE, command's seed [rad]",
                                                    "mean over test seeds [rad]",
                                                    "encoder floor [rad]", "mean / floor"],
                            rows))
        parts.append(_findings(res["comparisons"].get("best_tracking", [])))
    parts.append(_figs(res, "best_tracking", out_dir))
    return "".join(parts)


LINK_NAMES = ("link 1", "link 2")


def _value(v) -> str:
    if isinstance(v, list):
        return ", ".join(_value(x) for x in v)
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _section_assumptions(res) -> str:
    rows = [[f"<code>{e(a['name'])}</code>", e(_value(a["value"])), e(a["unit"]), e(a["why"]),
             e(a["source"])] for a in res["assumptions"]]
    return ('<h2 id="assumptions-h">Assumptions</h2><p>Everything the paper leaves open and we '
            f'had to choose ({len(rows)} items). Each is a named parameter or module constant; '
            'change the preset file to change the parameters.</p>'
            + _table("assumptions", ["name", "value", "unit", "why", "where"], rows, left=5))


def _section_params(res) -> str:
    rows = []
    p = res["params"]
    rows.append(["sample_time", e(_value(p["sample_time"]))])
    for sec in ("arm", "equipment"):
        for k, v in p[sec].items():
            rows.append([f"{sec}.{k}", e(_value(v))])
    return ("<details><summary>All parameters used (" + e(p["name"]) + ")</summary>"
            + _table("parameters", ["parameter", "value"], rows) + "</details>")


def _section_timings(res) -> str:
    rows = [[e(s["number"]), e(s["title"]), e(s["status"]), f"{s['wall_s']:.2f}",
             "-" if s.get("compute_s") is None else f"{s['compute_s']:.2f}"]
            for s in res["stages"]]
    return ('<h2 id="timings-h">Stages and timings</h2>'
            + _table("timings", ["stage", "title", "status", "this run [s]",
                                 "when computed [s]"], rows, left=3)
            + f"<p>Total wall time of this run: {res['wall_time_s']:.1f} s.</p>")


def _study_inputs(st: dict) -> str:
    """One line: the viscoelasticity and the target trajectory of the study (HTML)."""
    ve = st.get("viscoelasticity") or {}
    tf = st.get("trajectory_file")
    tr = st.get("trajectory", {})
    if ve.get("default", True):
        v = f"viscoelasticity {e(str(ve.get('entry', 'default')))} (default)"
    else:
        v = (f"viscoelasticity {e(str(ve.get('entry')))} (<code>--viscoelasticity "
             f"{e(str(ve.get('source')))}</code>, sha256 {e(str(ve.get('sha256', ''))[:12])})")
    n, dt = tr.get("n_steps"), tr.get("dt")
    span = f", {(n - 1) * dt:.2f} s" if n and dt else ""
    if tf is None:
        t = f"target trajectory: the default reach ({e(str(tr.get('name', 'default')))}{span})"
    else:
        t = (f"target trajectory: {e(str(tf.get('name')))} (<code>--trajectory "
             f"{e(str(tf.get('path')))}</code>, sha256 {e(str(tf.get('sha256', ''))[:12])}"
             f"{span})")
    return f"{v} &middot; {t}"


def _device_line(res: dict) -> str:
    """The header line naming the device a study was measured on ('' for the simulated arm)."""
    d = res.get("device")
    if not d:
        return ""
    kind = ("lockstep (simulated time)" if d.get("lockstep") else "free-running (wall clock)"
            if "lockstep" in d else "")
    reset = ("RESET holds the arm (moves to each start posture)" if d.get("hold")
             else "RESET places the arm" if "hold" in d else "")
    runs = sum((s or {}).get("measured", 0) + (s or {}).get("replayed", 0)
               for s in (d.get("stages") or {}).values())
    parts = [f"device {e(d['url'])}"] + [x for x in (kind, reset) if x]
    if d.get("counts_per_rev"):
        parts.append(f"{d['counts_per_rev'][0]} / {d['counts_per_rev'][1]} counts per rev")
    parts.append(f"{runs} runs measured there")
    return f'<p class="meta device">Measured on {" &middot; ".join(parts)}</p>'


def render(res: dict, out_dir) -> str:
    """The report page for results ``res`` whose figures are under ``out_dir``."""
    out_dir = Path(out_dir)
    st = res["study"]
    head = (f"<h1>viscoarm reproduce: Nonlinear Intelligent Control of Two Link Robot Arm by "
            f"Considering Human Voluntary Components (MDPI 2022)</h1>"
            f'<p class="meta">viscoarm {e(res["version"])} &middot; preset {e(st["preset"])} '
            f'&middot; seed {st["seed"]} (noise seeds {e(", ".join(map(str, st["noise_seeds"])))})'
            f' &middot; {"quick (reduced) study" if st["quick"] else "full study"} &middot; '
            f'{st["n_modes"]} assumed mode(s) of link 2 &middot; integrator '
            f'{e(st.get("integrator", "rk4"))} &middot; {e(res["created"])} &middot; '
            f'wall time {res["wall_time_s"]:.1f} s</p>'
            f'<p class="meta">{_study_inputs(st)}</p>' + _device_line(res))
    failed = [s for s in res["stages"] if s["status"] in ("failed", "skipped")]
    summary = ['<div class="box">']
    if res.get("device"):
        summary.append(f"<p>The paper's experiments (section 5) measured on the device "
                       f"{e(res['device']['url'])}: every closed-loop run of every table and "
                       f"figure ran there, the preset ({e(st['preset'])}) being the "
                       f"controllers' model only; our numbers beside the published ones.</p>")
    else:
        summary.append("<p>The paper's experiments (section 5) rerun on the simulated arm, our "
                       "numbers beside the published ones. Simulation, not the authors' "
                       "hardware: what the paper leaves open (dead zone, friction, amplifier, "
                       "encoder noise, trajectory, the scaled viscoelasticity) is assumed and "
                       "listed at the end.</p>")
    if failed:
        summary.append('<p class="fail">Incomplete: ' + "; ".join(
            f"stage {e(s['number'])} {e(s['id'])} {e(s['status'])}" for s in failed) + "</p>")
    if res.get("chosen_C"):
        summary.append(f"<p>Chosen C: {res['chosen_C'][0]:g} (link 1), {res['chosen_C'][1]:g} "
                       f"(link 2).</p>")
    summary.append("</div>")
    nav = ('<nav><a href="#s1">1 viscoelasticity</a><a href="#s2">2 training</a>'
           '<a href="#s3">3 Table 3</a><a href="#s4">4 Table 4</a><a href="#s5">5 hand</a>'
           '<a href="#s6">6 operator</a><a href="#s7">7 beyond</a><a href="#s8">8 linear</a>'
           '<a href="#assumptions-h">assumptions</a><a href="#timings-h">timings</a></nav>')
    body = [head, nav, "".join(summary), _section_visco(res, out_dir),
            _section_training(res, out_dir), _section_table3(res, out_dir),
            _section_table4(res, out_dir), _section_hand(res, out_dir),
            _section_operator(res, out_dir), _section_beyond(res, out_dir),
            _section_linear(res, out_dir),
            _section_assumptions(res), _section_params(res), _section_timings(res),
            f'<p class="meta">Runs (CSV + JSON) are in <code>runs/</code>, figures in '
            f'<code>figures/</code>, all numbers in <code>results.json</code> '
            f'({len(res["runs"])} runs, {len(res["figures"])} figures).</p>']
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            "<title>viscoarm reproduce report</title><style>" + CSS + "</style></head><body>"
            + "".join(body) + "</body></html>\n")
