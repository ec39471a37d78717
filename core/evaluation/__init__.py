"""The §7 evaluation suite: grouping rules, consistency, fine-grained retrieval, partial structure
matching and generation metrics (``grass eval rules|consistency|retrieval|partial|generation``).

Plain functions and dataclasses, no Qt. The shared, expensive step — inferring every shape's
hierarchy and encoding its nodes — lives in :mod:`.descriptors` (with a per model and data set
cache) so the app's Retrieval tab can call :mod:`.retrieval` from a worker thread.
"""
