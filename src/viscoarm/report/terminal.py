"""Terminal output of ``viscoarm reproduce``: a rich progress bar per stage and the summary
table (our RMSE beside the paper's, per row of Tables 3 and 4)."""
from __future__ import annotations

from . import paper


class RichReporter:
    """Progress bars on ``console`` (one per stage, kept after it ends, with its status and
    time). On a non-terminal console it prints one line per finished stage instead."""

    def __init__(self, console):
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                   TimeElapsedColumn)
        self.console = console
        self.live = console.is_terminal
        self.progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                 MofNCompleteColumn(), TimeElapsedColumn(),
                                 TextColumn("{task.fields[status]}"), console=console,
                                 disable=not self.live)
        self.tasks = {}
        self._shown = False

    def __enter__(self):
        # the display (and its refresh thread) starts with the first stage, not here: by then
        # the study has forked its helper processes, which must be copies of a process of one
        # thread (viscoarm.studies.parallel.fork_helpers)
        return self

    def __exit__(self, *exc):
        if self._shown:
            return self.progress.__exit__(*exc)
        return False

    def stage_start(self, stage, total):
        if not self._shown:
            self._shown = True
            self.progress.__enter__()
        self.tasks[stage.id] = self.progress.add_task(
            f"{stage.number:>2} {stage.id:<15}", total=total, status="")

    def stage_progress(self, stage, done):
        t = self.tasks.get(stage.id)
        if t is not None:
            self.progress.update(t, completed=done)

    def note(self, message: str) -> None:
        """One line ``viscoarm reproduce: ...`` (above the progress bars), e.g. the device's
        pre-flight."""
        self.console.print(f"viscoarm reproduce: {' '.join(str(message).split())}",
                           highlight=False, markup=False, soft_wrap=True)

    def warning(self, message: str) -> None:
        """One line ``viscoarm: warning: ...`` (above the progress bars)."""
        self.console.print(f"viscoarm: warning: {' '.join(str(message).split())}",
                           highlight=False, markup=False, soft_wrap=True)

    def stage_end(self, stage, rec):
        t = self.tasks.get(stage.id)
        status = rec["status"] + (f" ({rec['error']})" if rec.get("error") else "")
        if t is not None:
            task = self.progress.tasks[[x.id for x in self.progress.tasks].index(t)]
            total = task.total if task.total is not None else 1
            self.progress.update(t, total=total, completed=total,
                                 status=f"{rec['status']} {rec['wall_s']:.1f} s")
        if not self.live:
            self.console.print(f"[{stage.number:>2}] {stage.id:<15} {status:<10} "
                               f"{rec['wall_s']:6.1f} s", highlight=False)


_p = paper.printed


def _f(x) -> str:
    return "-" if x is None else f"{x:.4f}"


def summary_table(res: dict):
    """A rich Table: Tables 3 and 4, paper (as printed) beside ours, rad."""
    from rich.table import Table
    from rich.text import Text

    st = res["study"]
    extra = ""
    ve = st.get("viscoelasticity") or {}
    if not ve.get("default", True):
        extra += f", viscoelasticity {ve.get('entry')}"
    if st.get("trajectory_file"):
        extra += f", trajectory {st['trajectory_file'].get('name')}"
    if st.get("integrator", "exp4") != "exp4":          # not the shipped presets' default
        extra += f", integrator {st['integrator']}"
    t = Table(title=Text(f"RMSE [rad], paper vs ours (preset {st['preset']}, seed "
                         f"{st['seed']}{', quick' if st['quick'] else ''}{extra})"))
    for c, j in (("row", "left"), ("paper L1", "right"), ("ours L1", "right"),
                 ("paper L2", "right"), ("ours L2", "right")):
        t.add_column(c, justify=j, no_wrap=True)
    for r in res.get("table3", []):
        p = paper.paper_table3(r["C"])
        sic = [paper.typo("table3", r["C"], j) is not None for j in range(2)]
        t.add_row(f"Table 3, C = {r['C']:g}",
                  "-" if p is None else _p(p[0]) + (" (sic)" if sic[0] else ""), _f(r["rmse"][0]),
                  "-" if p is None else _p(p[1]) + (" (sic)" if sic[1] else ""), _f(r["rmse"][1]))
    if res.get("table3") and res.get("table4"):
        t.add_section()
    for r in res.get("table4", []):
        k = r["feedforward"]
        p = paper.TABLE4[k]
        sic = [paper.typo("table4", k, j) is not None for j in range(2)]
        t.add_row(f"Table 4, {k}", _p(p[0]) + (" (sic)" if sic[0] else ""), _f(r["rmse"][0]),
                  _p(p[1]) + (" (sic)" if sic[1] else ""), _f(r["rmse"][1]))
    return t


def print_summary(res: dict, console, out_dir) -> None:
    """Summary table, chosen C, failures, wall time and where the report is."""
    console.print(summary_table(res))
    if res.get("chosen_C"):
        console.print(f"chosen C: link 1 {res['chosen_C'][0]:g}, link 2 {res['chosen_C'][1]:g} "
                      f"(paper: {paper.PAPER_C[0]:g} both)", highlight=False)
    k = res.get("operator", {}).get("k_sweep", {}).get("k_crit")
    if k is not None:
        console.print(f"operator design: k = {res['operator']['k']:g}, critical k {k:.3f}",
                      highlight=False)
    for s in res["stages"]:
        if s["status"] in ("failed", "skipped"):
            console.print(f"stage {s['number']} {s['id']} {s['status']}: {s['error']}",
                          style="red", highlight=False)
    n_cached = sum(s["status"] == "cached" for s in res["stages"])
    console.print(f"wall time {res['wall_time_s']:.1f} s ({n_cached} of {len(res['stages'])} "
                  f"stages from cache); report: {out_dir}/report.html, data: "
                  f"{out_dir}/results.json", highlight=False)
