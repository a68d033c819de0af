"""A private network namespace for the tests and benchmarks that send CAN on
python-can's udp_multicast interface: only loopback, multicast routed on it,
so the traffic never leaves the machine (or the test)."""
import os
import shutil
import subprocess
import uuid


def loopback_namespace(prefix: str = "seatforce") -> str | None:
    """The name of a new namespace with only loopback up and multicast routed on it;
    None where this process may not make one (not root, or no ``ip``)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return None
    name = f"{prefix}-{uuid.uuid4().hex[:8]}"
    cmds = [["ip", "netns", "add", name], ["ip", "netns", "exec", name, "ip", "link", "set", "lo", "up"],
            ["ip", "netns", "exec", name, "ip", "link", "set", "lo", "multicast", "on"],
            ["ip", "netns", "exec", name, "ip", "route", "add", "224.0.0.0/4", "dev", "lo"]]
    for c in cmds:
        if subprocess.run(c, capture_output=True).returncode != 0:
            subprocess.run(["ip", "netns", "del", name], capture_output=True)
            return None
    return name
