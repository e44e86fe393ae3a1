"""The analysis's inputs: the recording types (:mod:`.recording`) and their reading from a DAQ file (:mod:`.daq_input`)."""

__all__: list[str] = []
