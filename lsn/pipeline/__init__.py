"""The main job, from a stereo pair and its Lidar to a dense disparity: input checks,
the disparity range, :func:`lsn.predict` (the network alone), :func:`lsn.fuse` (the network
merged with a classical matcher), the per-pixel confidence and the merge.
"""
