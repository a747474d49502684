"""The fault battery's cases, one module per class; ``CLASSES`` maps a class to its cases."""

from .actions import action_cases
from .api import api_surface_cases
from .calibrate_run import calibrate_run_cases
from .calibration import calibration_cases
from .cli import cli_cases
from .directory import directory_cases
from .episodes_csv import csv_cases
from .limits import limit_cases
from .lock import lock_cases
from .orca import orca_cases
from .process import process_cases
from .records import records_cases
from .rest import rest_cases
from .run import api_cases
from .scenario import scenario_cases
from .sweep import sweep_cases
from .versions import version_cases

CLASSES = {
    "cli": cli_cases, "sweep": sweep_cases, "run()": api_cases, "scenario": scenario_cases,
    "actions": action_cases, "orca": orca_cases, "csv": csv_cases, "directory": directory_cases,
    "process": process_cases, "records": records_cases, "api": api_surface_cases,
    "lock": lock_cases, "calibrate-run": calibrate_run_cases, "limits": limit_cases,
    "calibration": calibration_cases, "versions": version_cases, "rest": rest_cases,
}  # fmt: skip
