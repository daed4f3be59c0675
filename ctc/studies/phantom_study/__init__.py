"""The phantom study (thesis chapter 3 and beyond): ``ctc phantom-study``; see docs/phantom-study.md."""

from ctc.studies.phantom_study.config import PRESETS, STUDIES, StudyConfig, load_study_config
from ctc.studies.phantom_study.runner import StudyResults, run_studies
from ctc.studies.phantom_study.study import StudyRun, run_phantom_study

__all__ = ["PRESETS", "STUDIES", "StudyConfig", "StudyResults", "StudyRun", "load_study_config",
           "run_phantom_study", "run_studies"]
