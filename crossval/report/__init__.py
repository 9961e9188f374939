"""The report: markdown pages and plots rendered from a computed :class:`~crossval.pipeline.RunSet`.

No physics here: every number comes from the run set (the pipeline and the studies computed it). One module per
page: ``index``, ``scenario_page``, ``paper_page``, ``studies_page``; shared helpers in ``render``.
"""

from __future__ import annotations

import time
from pathlib import Path

from ..exec.pool import parallel_map
from ..io import atomic_write_text
from ..provenance import stamp
from ..runtime import log
from .index import index_markdown
from .paper_page import paper_page
from .scenario_page import scenario_page


def write_reports(runset, folder: Path, workers: int = 1) -> list[Path]:
    """Write index.md, one page per scenario, the paper-studies page and their figures; return the paths. The
    scenario pages are drawn on ``workers`` processes (each page and its figures are its scenario's alone; most of
    a report's time is matplotlib drawing them)."""
    folder = Path(folder)
    figures = folder / "figures"
    written = _export_models(runset, folder)  # first: the scenario pages link what was exported
    order = list(runset.engines)
    tasks = [(runs, folder, figures, runset.capabilities, order) for runs in runset.runs.values()]
    for paths in parallel_map(_scenario_page_task, tasks, workers, progress="all: pages"):
        written += paths
    written += paper_page(runset, folder, figures)
    if runset.studies:
        from .studies_page import write_studies_page

        written += write_studies_page(runset, folder, figures)
    runset.total_wall_s = time.perf_counter() - runset.started
    index = folder / "index.md"
    atomic_write_text(index, index_markdown(runset))
    written.append(index)
    _stamp_pages([p for p in written if p.suffix == ".md"])
    return written


def _scenario_page_task(task) -> list[Path]:
    """One scenario's page and figures (a worker's job)."""
    return scenario_page(*task)


def _stamp_pages(pages: list[Path]) -> None:
    """Every page names what made it (crossval's version, commit or uncommitted changes, date) under its title."""
    line = f"*Made by {stamp()}.*"
    for page in pages:
        title, _, rest = page.read_text().partition("\n")
        atomic_write_text(page, f"{title}\n\n{line}\n\n{rest.lstrip()}")


def _export_models(runset, folder: Path) -> list[Path]:
    """Engine model files (e.g. MuJoCo MJCF) beside the reports, for a user to open in the engine's viewer."""
    from .. import engines
    from ..engines import ExportsModel

    written = []
    for name, (ok, _) in runset.engines.items():
        if not ok:
            continue
        engine = engines.get(name)
        if not isinstance(engine, ExportsModel):
            continue
        for runs in runset.runs.values():
            if not engine.supports(runs.scenario)[0]:
                continue  # nothing to export: the engine does not model this scenario
            try:
                written += list(engine.export_model(runs.scenario, folder / "models"))
            except Exception as exc:  # export is a convenience; a failure must not cost the report
                log(f"warning: {name} model export of {runs.scenario.name} failed: {exc}")
    return written
