"""`shapegrasp router`: the Zenoh router that the services of several hosts connect to.

It is eclipse-zenoh's router mode in a process of its own (zenohd does the same where it is
installed). A configuration file gives it TLS, the users' credentials and the access-control
list (`shapegrasp secure-setup` writes one).
"""

from __future__ import annotations

import logging
import os

from shapegrasp.platform.logs import configure_logging
from shapegrasp.platform.runtime import wait_for_stop_signal
from shapegrasp.platform.transport import NetworkConfig, Node

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"

log = logging.getLogger(__name__)


def run_router(network: NetworkConfig) -> int:
    """Route until SIGTERM/SIGINT."""
    network = network.model_copy(update={"mode": "router"})
    if network.listen is None and network.config_file is None:
        network.listen = [DEFAULT_LISTEN]
    configure_logging("router", os.uname().nodename)
    with Node(network, handler_threads=1) as node:
        where = ", ".join(network.listen or ["the configured endpoints"])
        log.info("routing", extra={"zid": node.zid, "listen": where, "pid": os.getpid()})
        print(f"shapegrasp router {node.zid}: listening on {where}", flush=True)
        wait_for_stop_signal()
    log.info("stopped")
    return 0
