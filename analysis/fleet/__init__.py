"""A fleet's analysis (``analysis fleet DIR``): distributions over the seeds, sensitivity to each ``--vary`` key,
coverage of the model's flutter speed by the predicted intervals; figures and a Markdown page. Reads
``fleet.json`` only.

From Python::

    from analysis.fleet import analyse_fleet, write_fleet_report
    data, summary = analyse_fleet("fleet-dir")          # summary["distributions"], ["sensitivity"], ["coverage"]
    write_fleet_report("fleet-dir", "fleet-dir/report")  # fleet.md, fleet_analysis.json, figures
"""

from analysis.fleet.document import FleetData, Prediction, ResultRow, fleet_from_document, load_fleet
from analysis.fleet.page import analyse_fleet, write_fleet_report
from analysis.fleet.statistics import coverage, distributions, sensitivity, summarise, wilson_interval

__all__ = ["FleetData", "Prediction", "ResultRow", "analyse_fleet", "coverage", "distributions",
           "fleet_from_document", "load_fleet", "sensitivity", "summarise", "wilson_interval", "write_fleet_report"]
