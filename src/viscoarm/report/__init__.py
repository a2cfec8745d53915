"""Report: the reproduce study, its results.json, figures and self-contained report.html.

- :func:`reproduce` (:mod:`.reproduce`): run or reuse every stage, write the output folder.
- :mod:`.stages`: the stages (viscoelasticity ... refinement) and what each computes.
- :mod:`.config`: :class:`StudyConfig`, :func:`make_config` (full and quick designs, seeds).
- :mod:`.cache`: the stage cache (configuration-hash keys, checksummed artefacts).
- :mod:`.warm`: the warm path (every stage cached: the study memo, no models imported).
- :mod:`.results`, :mod:`.schema`: results.json and its schema + validator.
- :mod:`.compare`, :mod:`.paper`: the paper's numbers and the findings in words.
- :mod:`.figures`, :mod:`.html`, :mod:`.terminal`: figures, report page, terminal output.
"""
from .config import StudyConfig, make_config
from .reproduce import reproduce, run_stages
from .schema import SCHEMA, validate

__all__ = ["StudyConfig", "make_config", "reproduce", "run_stages", "SCHEMA", "validate",
           "STAGE_IDS", "STAGES"]


def __getattr__(name):
    # the stage table imports numpy and the run record: loaded when asked for, so that a
    # study whose every stage is cached does not pay for them (viscoarm.report.warm)
    if name in ("STAGE_IDS", "STAGES"):
        from . import stages
        return getattr(stages, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

