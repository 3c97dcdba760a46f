"""The registries of lsn, one per component kind, and their entry-point groups."""

from lsn.config.registry import Registry

ENCODERS = Registry("encoder", "lsn.encoders")
"""Image and Lidar feature encoders: ``(B, C_in, H, W) -> (B, C, H/4, W/4)``."""

MATCHING = Registry("matching head", "lsn.matching")
"""Matching heads: left/right features -> disparity maps."""

LOSSES = Registry("loss", "lsn.losses")
"""Loss terms and loss sets."""

FILTERS = Registry("Lidar filter", "lsn.filters")
"""Lidar filters of the feedback loop: Verify disparities + Lidar -> cleaned Lidar."""

CLASSICAL = Registry("classical matcher", "lsn.classical")
"""Classical stereo matchers (OpenCV SGBM): a NumPy pair -> ``lsn.classical.ClassicalDisparity``."""

DATASETS = Registry("dataset", "lsn.datasets", specs=False)
"""Datasets of sample dicts (:mod:`lsn.data`), by the name run specs and ``lsn eval`` use;
their arguments come from the run spec's ``data.args``."""

COMPLETION = Registry("depth completion network", "lsn.completion")
"""Depth-completion baselines (:mod:`lsn.completion`): ``(image, sparse disparity) -> dense``."""

MERGES = Registry("merge", "lsn.merges")
"""Merges of :func:`lsn.fuse`: the network's disparity and the classical matcher's -> one map.
A merge is called ``merge(network, classical, left, right, *, fill_holes, network_confidence,
lidar)`` (``lidar``: the Lidar that guided the matcher, or None) and returns a
:class:`lsn.merging.base.Merged` (see :class:`lsn.merging.confidence_merge.ConfidenceMerge`,
the built-in rule). A merge whose ``takes_score`` is True (the rule's) also takes ``score=``:
:func:`lsn.fuse` passes ``score=True`` with ``return_details=True``, asking for
``Merged.confidence``; a merge without it is called as above, its ``confidence`` (None: the
pipeline's blend) taken as it is."""

ALL = {"encoders": ENCODERS, "matching": MATCHING, "losses": LOSSES, "filters": FILTERS,
       "classical": CLASSICAL, "datasets": DATASETS, "completion": COMPLETION, "merges": MERGES}
"""Every registry, by the last part of its entry-point group."""
