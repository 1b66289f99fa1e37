"""Where a run's cells execute: here (``LocalExecutor``) or on a Ray cluster (``adapters.cluster.ray_executor``,
imported only when asked for: Ray is an optional extra)."""
from adapters.cluster.cell import Cell, CellError, Executor, LocalExecutor

__all__ = ["Cell", "CellError", "Executor", "LocalExecutor"]
