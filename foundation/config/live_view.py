"""The ``live_view`` section: who may open the operator's live view (``--live``)."""

from __future__ import annotations

from pydantic import Field

from foundation.config.base import Section


class LiveView(Section):
    """Where the live view may listen. It listens on 127.0.0.1 unless this table allows more."""

    allow_remote: bool = Field(
        False,
        description="allow `--live-address` other than 127.0.0.1 (it then also needs --live-cert and "
        "--live-key: TLS, besides the token every request carries)",
    )
