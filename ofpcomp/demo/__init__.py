"""The demo: a simulated cell calibrated, a blade path compensated, the result proven on the true robot.
"""

from ofpcomp._lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "ChainRun": "_chain",
    "TOOL_NESTS_MM": "_chain",
    "demo_path_file": "_demo",
    "edge_strip": "_demo",
    "read_back": "_chain",
    "run_chain": "_chain",
    "true_deviation": "_chain",
    "run_demo": "_demo",
})
