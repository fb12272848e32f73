"""CAN boundary of the ground robot: a DBC-driven driver (cantools + python-can) and a simulated rover.

Library modules (no Zenoh): ``dbc`` (loading, J1939 lookup), ``integrity`` (rolling counter and
CRC), ``mapping`` (the YAML that maps DBC signals to message fields), ``translate`` (frames <->
messages), ``bus`` (bus opening with back-off), ``sim_rover`` (the rover's CAN firmware model),
``netns`` (loopback-only network namespaces for hardware-in-the-loop). Nodes: ``node`` (the
driver) and ``sim_rover_node`` (the simulated rover's CAN side).
"""

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
ROVER_DBC = PACKAGE_DIR / "rover.dbc"
ROVER_MAPPING = PACKAGE_DIR / "rover_mapping.yaml"
TRACTOR_MAPPING = PACKAGE_DIR / "tractor_mapping.yaml"
