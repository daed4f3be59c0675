"""Open an MFC from its rig-config entry (``[mfc.<name>]``): serial ASCII, Modbus TCP or Modbus RTU."""

from __future__ import annotations

from foundation.config.flow import MFCUnit
from foundation.errors import ConfigError
from instruments.alicat.device import AlicatMFC
from instruments.alicat.modbus import AlicatModbusMFC
from instruments.alicat.protocol import AlicatProtocol
from instruments.alicat.transport import open_shared, release
from instruments.protocols import MFC


def open_mfc(
    name: str,
    unit: MFCUnit,
    *,
    timeout_s: float = 0.5,
    retries: int = 2,
    full_scale_known: bool = True,
    kind_known: bool = True,
) -> MFC:
    """Connect to the unit ``name`` described by ``unit``; serial units on one port share one bus.

    ``full_scale_known=False`` (a unit not in a rig config) leaves the setpoint limit to the unit;
    ``kind_known=False`` lets a serial unit tell whether it is a meter or a controller (``unit.controller``
    is then ignored; Modbus units always take it from ``unit``).
    """
    full_scale = unit.full_scale_slpm if full_scale_known else None
    endpoint = unit.port if unit.transport in ("serial", "modbus_rtu") else unit.host
    if endpoint and endpoint.startswith("sim://"):
        raise ConfigError(
            f"mfc.{name}: endpoint {endpoint!r} is the in-process simulator: use --sim, or the rig file "
            "written by `ctc sim serve --write-rig`"
        )
    if unit.transport == "serial":
        assert unit.port is not None
        transport = open_shared(unit.port, unit.baud)
        try:
            return AlicatMFC(
                AlicatProtocol(transport, timeout_s=timeout_s, retries=retries),
                unit.unit_id,
                name=name,
                controller=unit.controller if kind_known else None,
                firmware=unit.firmware,
                full_scale_slpm=full_scale,
                release=lambda: release(transport),
            )
        except BaseException:
            release(transport)
            raise
    options = {"name": name, "controller": unit.controller, "full_scale_slpm": full_scale}
    if unit.transport == "modbus_tcp":
        assert unit.host is not None
        return AlicatModbusMFC.tcp(unit.host, unit.tcp_port, unit.device_id, timeout_s=timeout_s, **options)
    from pymodbus.client import ModbusSerialClient

    client = ModbusSerialClient(port=unit.port, baudrate=unit.baud, timeout=timeout_s, retries=retries)
    return AlicatModbusMFC(client, unit.device_id, **options)
