"""From samples to a report: static detection (:mod:`.detector`, :mod:`.segments`), pooling of
windows (:mod:`.pooling`), the live accumulator (:mod:`.streaming` with its types,
:mod:`.streaming_types`, and its stamp and rate checks, :mod:`.rate_tracking`), the live
spectrum (:mod:`.live_spectrum`), the analysis (:mod:`.analysis`, :mod:`.analysis_config`,
:mod:`.window_summary`, :mod:`.long_tau`), the one report assembler (:mod:`.assemble`), the
checks (:mod:`.checks`, :mod:`.clipping`, :mod:`.stationarity`, :mod:`.robust`), health
decisions (:mod:`.health`) and the live analyzer's worker (:mod:`.live_worker`). One path for
the node, the offline tool, the demo and the API.
"""
