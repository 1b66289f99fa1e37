"""MCAP recordings of bus traffic: writer, time-ordered reader, crash recovery."""
from adapters.recording.reader import Record, expand, iter_contracts, iter_records
from adapters.recording.recover import RecoverReport, recover
from adapters.recording.writer import McapFile, contract_name_of

__all__ = ["Record", "expand", "iter_contracts", "iter_records", "RecoverReport", "recover", "McapFile", "contract_name_of"]
