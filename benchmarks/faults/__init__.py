"""The fault battery's cases, one module per class; ``CLASSES`` maps a class to its cases."""

from .actions import action_cases
from .cli import cli_cases
from .directory import directory_cases
from .episodes_csv import csv_cases
from .orca import orca_cases
from .process import process_cases
from .run import api_cases
from .scenario import scenario_cases
from .sweep import sweep_cases

CLASSES = {
    "cli": cli_cases, "sweep": sweep_cases, "run()": api_cases, "scenario": scenario_cases,
    "actions": action_cases, "orca": orca_cases, "csv": csv_cases, "directory": directory_cases,
    "process": process_cases,
}  # fmt: skip
