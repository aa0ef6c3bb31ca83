"""Imported by the worker pools' fork server (``pipelines.workers``) for its side effect: the compiled
scan kernel is loaded there, once, before any worker is forked.

Loading it initialises numba's compiler context and LLVM (about 60 MiB RSS, mostly heap): loaded in
each worker, that memory was private to each; loaded in the fork server, every worker forked from it
shares the same pages (copy-on-write, and never written again), so it counts once in the run's PSS
instead of once per worker. Nothing else imports this module.
"""

from pipelines.ingest.formats import candump_scan

candump_scan.load()
