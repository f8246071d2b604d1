"""Reports: figures and HTML/JSON reports of calibrations, compensations and checks (the only
package that imports matplotlib).
"""

from ofpcomp._lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "LISTED_POINTS": "_compensation",
    "POINT_LISTS": "_compensation",
    "check_summary": "_compensation",
    "cross_validation_summary": "_calibration",
    "write_calibration_report": "_calibration",
    "write_check_report": "_compensation",
    "write_compensation_report": "_compensation",
    "write_point_lists": "_compensation",
})
