"""The merges of lsn.fuse's two estimates, registered in :data:`lsn.MERGES`; each built-in is
imported here: ``"confidence"`` (the hand-written rule, :mod:`lsn.merging.confidence_merge`,
lsn.fuse's default) and ``"learned"`` (:mod:`lsn.merging.learned`, issue 30).

:mod:`lsn.merging.base` holds what they share (:class:`~lsn.merging.base.Merged`, the sources
a pixel takes, the matching cost). :mod:`lsn.merging.evidence` gathers, per pixel, what both
estimates already produce (the two disparities and their gap, the network's confidence, the
matcher's confidence and validity, each one's photometric matching cost, the image gradient,
the local roughness of both maps, the Lidar near the pixel, the scan's first row);
:mod:`lsn.merging.merge_model` is a small per-pixel network (the shipped one an ensemble of
three) that turns that into the
probability that each estimate is within 3 px and into the choice between them, the learned
merge chooses by it (overruling the rule only where it is sure), and the same network gives
the rule's choice its probability. The merges sit below the
pipeline (:mod:`lsn.pipeline` calls them through :data:`lsn.MERGES` and names none), all but
:mod:`lsn.merging.fit`, which trains the learned merge and judges it group by group (each tune
drive, scene and simulated Lidar error model left out in turn) on :func:`lsn.fuse`'s maps (so
it is not imported here).
"""

from lsn.merging import confidence_merge, learned  # noqa: F401  (register "confidence", "learned")
