"""Poll rate of the Alicat ASCII driver against the pty emulator: three units on one bus.

Run by hand: ``python benchmarks/bench_alicat_poll.py``. Prints polls per second and the mean and
worst round trip; a real RS-485 bus at 19200 baud carries a ~60-byte frame in ~31 ms, so the real rate
is bounded by the wire, not by the driver.
"""

from __future__ import annotations

import statistics
import time

from foundation.clock import ScaledClock
from foundation.config import default_sim_rig
from instruments.alicat import AlicatMFC
from instruments.alicat.protocol import AlicatProtocol
from instruments.alicat.transport import SerialTransport
from sim.alicat_serial import DIALECTS, AlicatBus, EmulatedUnit
from sim.rig_model import SimRig


def main(polls: int = 600) -> None:
    model = SimRig(default_sim_rig(), ScaledClock(20.0))
    units = [
        EmulatedUnit(uid, ch, DIALECTS[d])
        for uid, ch, d in (("A", "air1", "10v20"), ("B", "air2", "10v20"), ("C", "fuel", "5v12"))
    ]
    bus = AlicatBus(model, units).start()
    transport = SerialTransport(bus.port)
    try:
        protocol = AlicatProtocol(transport)
        mfcs = [AlicatMFC(protocol, u.unit_id) for u in units]
        times = []
        start = time.perf_counter()
        for i in range(polls):
            t0 = time.perf_counter()
            mfcs[i % len(mfcs)].read()
            times.append(time.perf_counter() - t0)
        total = time.perf_counter() - start
    finally:
        transport.close()
        bus.close()
    print(
        f"{polls} polls over one pty bus in {total:.2f} s: {polls / total:.0f} polls/s, "
        f"round trip mean {1e3 * statistics.mean(times):.2f} ms, worst {1e3 * max(times):.2f} ms"
    )


if __name__ == "__main__":
    main()
