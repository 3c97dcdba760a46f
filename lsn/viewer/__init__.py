"""Seeing a run's frames in 3D: :mod:`lsn.viewer.rerun_log` logs them to Rerun (``rerun-sdk``,
``pip install 'lsn[view]'``, imported only when a frame is logged); ``lsn view`` reads an
``lsn infer`` output folder into it."""

from lsn.viewer.rerun_log import ENTITIES, ViewFrame, lidar_logs, log_frames

__all__ = ["ENTITIES", "ViewFrame", "lidar_logs", "log_frames"]
