"""The calibration file (what identification produces and compensation consumes) and the TCP
uncertainty it predicts.
"""

from ofpcomp._lazy import exports

__getattr__, __dir__, __all__ = exports(__name__, {
    "Calibration": "_file",
    "SCHEMA": "_file",
    "RESIDUAL_SCHEMA": "_residual:SCHEMA",
    "Observer": "_observability",
    "ResidualModel": "_residual",
    "Source": "_file",
    "TcpUncertainty": "_uncertainty",
    "Unobservable": "_observability",
    "chain_jacobian": "_uncertainty",
    "chain_uncertainty": "_uncertainty",
    "describe_unobservable": "_observability",
    "dh_covariance": "_uncertainty",
    "dumps": "_file",
    "identified_calibration": "_file",
    "load_calibration": "_file",
    "observer": "_observability",
    "parameter_covariance": "_uncertainty",
    "path_uncertainty": "_uncertainty",
    "residual_from_base": "_residual:from_base",
    "residual_to_base": "_residual:to_base",
    "tcp_uncertainty": "_uncertainty",
    "unobservable": "_observability",
})
