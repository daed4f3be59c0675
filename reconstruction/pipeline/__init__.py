"""The campaign pipeline: frame phases, streaming phase averages, calibration, reconstruction of the
mean and every phase volume, results file and figures, serially or on Dask (``docs/pipeline.md``)."""

from reconstruction.pipeline.config import ProcessConfig, config_from_toml, load_process_config
from reconstruction.pipeline.errors import PipelineError, ViewSkipped
from reconstruction.pipeline.process import ProcessResult, process_campaign
from reconstruction.pipeline.scheduler import TlsFiles, dask_client

__all__ = [
    "PipelineError",
    "ProcessConfig",
    "ProcessResult",
    "TlsFiles",
    "ViewSkipped",
    "config_from_toml",
    "dask_client",
    "load_process_config",
    "process_campaign",
]
