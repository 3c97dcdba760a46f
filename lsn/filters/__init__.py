"""Lidar filters of the feedback loop; each built-in is imported here, explicitly.

Pictures of what a filter did (the paper's Fig. 7) are drawn by :mod:`lsn.viz`.
"""

from lsn.filters.base import FilterOutput
from lsn.filters.feedback import FeedbackFilter, feedback_filter
from lsn.filters.robust_only import RobustOnly, robust_only_filter

__all__ = ["FeedbackFilter", "FilterOutput", "RobustOnly", "feedback_filter", "robust_only_filter"]
