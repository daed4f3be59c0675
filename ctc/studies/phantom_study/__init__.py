"""The phantom study (thesis chapter 3 and beyond): ``ctc phantom-study``; see docs/phantom-study.md."""

from foundation.lazy_exports import lazy_exports

__all__ = [
    "PRESETS",
    "STUDIES",
    "StudyConfig",
    "StudyResults",
    "StudyRun",
    "load_study_config",
    "run_phantom_study",
    "run_studies",
]

lazy_exports(
    __name__,
    {
        "PRESETS": ".config",
        "STUDIES": ".config",
        "StudyConfig": ".config",
        "load_study_config": ".config",
        "StudyResults": ".runner",
        "run_studies": ".runner",
        "StudyRun": ".study",
        "run_phantom_study": ".study",
    },
)
