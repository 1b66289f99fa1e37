"""The run directories' reports: tables (``tables``, light) and figures (``figures``, matplotlib).

The figures are imported from ``services.report.figures`` where drawn, so that writing a table
never loads matplotlib."""
from services.report.pairs import paired_differences, pairs_markdown
from services.report.tables import (METRICS, PAPER_TABLE_III, aggregate, mean_ci95, paper_row, plain, results_markdown,
                                    table_markdown)

__all__ = ["METRICS", "PAPER_TABLE_III", "aggregate", "mean_ci95", "paired_differences", "pairs_markdown", "paper_row", "plain",
           "results_markdown", "table_markdown"]
