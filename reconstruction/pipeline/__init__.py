"""The campaign pipeline: frame phases, streaming phase averages, calibration, reconstruction of the
mean and every phase volume, results file and figures, serially or on Dask (``docs/pipeline.md``)."""

from foundation.lazy_exports import lazy_exports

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

lazy_exports(
    __name__,
    {
        "ProcessConfig": ".config",
        "config_from_toml": ".config",
        "load_process_config": ".config",
        "PipelineError": ".errors",
        "ViewSkipped": ".errors",
        "ProcessResult": ".process",
        "process_campaign": ".process",
        "TlsFiles": ".scheduler",
        "dask_client": ".scheduler",
    },
)
