"""The merges of lsn.fuse's two estimates, registered in :data:`lsn.MERGES`; each built-in is
imported here: ``"confidence"`` (the hand-written rule, :mod:`lsn.merging.confidence_merge`,
lsn.fuse's default) and ``"learned"`` (:mod:`lsn.merging.learned`, issue 30).

:mod:`lsn.merging.base` holds what they share (:class:`~lsn.merging.base.Merged`, the sources
a pixel takes, the matching cost). :mod:`lsn.merging.evidence` gathers, per pixel, what both
estimates already produce (the two disparities and their gap, the network's confidence, the
matcher's confidence and validity, each one's photometric matching cost, the image gradient,
the local roughness of the network's map, the Lidar near the pixel); the learned merge is a
small per-pixel network that turns that into the probability that each estimate is within
3 px, and the same network gives the rule's choice its probability. The merges sit below the
pipeline (:mod:`lsn.pipeline` calls them through :data:`lsn.MERGES` and names none), all but
:mod:`lsn.merging.fit`, which trains the learned merge and judges it scene by scene, leaving
each out, on :func:`lsn.fuse`'s maps (so it is not imported here).
"""

from lsn.merging import confidence_merge, learned  # noqa: F401  (register "confidence", "learned")
