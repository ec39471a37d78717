"""The §7 evaluation suite: grouping rules, consistency, fine-grained retrieval, partial structure
matching and generation metrics (``grass eval rules|consistency|retrieval|partial|generation``).

Plain functions and dataclasses, no Qt. The shared, expensive step — inferring every shape's
hierarchy and encoding its nodes — lives in :mod:`.descriptors` (with a per model and data set
cache) so the app's Retrieval tab can call :mod:`.retrieval` from a worker thread.

For the app (all thread-safe to call from a worker; results cached per checkpoint content, data
set content, selection and inference code):

* ``retrieval.retrieval_results(model_path, data_path, indices=None, cache_dir=None, model=None,
  ds=None, progress=None, model_digest=None) -> (ShapeCodes, {"mean" | "root" | "d2":
  RetrievalResult})`` (``progress(done, total, stage)``) — the
  codes of every shape and the PR curves per category (``RetrievalResult.per_category[cat]``:
  ``PRCurve.recall``, ``.precision`` (101,), ``.average_precision``, ``.accuracy``);
  ``retrieval.pr_figure(results) -> matplotlib.figure.Figure`` (no pyplot).
* ``descriptors.shape_codes(...) -> ShapeCodes`` alone; ``ShapeCodes.position(index)`` maps a
  data-set index to a row position, ``.indices[pos]`` back.
* ``retrieval.query_shape(codes, pos, k=10, descriptor="mean", same_category=True) -> Neighbours``
  (``positions``, ``indices``, ``distances``, ``same_subclass``).
* ``partial.row_for_parts(codes, pos, parts) -> row`` (a selection of parts → the inferred node
  that matches it best); ``partial.find_similar_subtrees(codes, row, k=10) -> [SubtreeMatch]``
  (``shape_index``, ``position``, ``row``, ``parts``, ``labels``, ``distance``), or with an (n,)
  code from ``partial.subtree_descriptor(model, node)`` for a node of any hierarchy and
  ``query_shape=pos``; ``partial.similar_to_selection(codes, pos, parts, k=10) -> (row, [SubtreeMatch])``
  does both steps for a selection.
"""
